"""Studies: many operators × arms × α on Dask distributed (no dashboard).

A study is a manifest (TOML) of operators, the arms (``left``, ``right``, or ``pair``: both
arms and the pair search), α values and settings overrides; its jobs are their product, one
per (operator, arm or pair, α). The working patterns (and, for pairs, the trajectories) are
computed where the recordings are and shipped to the workers as arrays, so workers never
read a recording. Each finished job is written atomically to ``DIR/jobs/<key>.json``, where
the key hashes everything the job's result depends on; a re-run skips the finished jobs. A
job that fails is recorded with its error and the others go on; a worker lost mid-job has its
job run again by the scheduler. The default cluster is a ``dask.distributed.LocalCluster`` of
one-thread worker processes; ``scheduler="tcp://host:8786"`` uses an existing one.

Manifest::

    name = "cohort"                  # optional
    arms = ["left", "right"]         # or ["pair"]; default ["left", "right"]
    alphas = [0.25, 0.75]            # default: the settings' α
    team = true                      # optional: also one base per arm for all operators ("worst",
                                     # the default, or "mean"; app.team), a job per arm and α;
                                     # with "pair", one job per α placing both arms for the team
    [settings]                       # any app.settings.Settings field
    samples = 20000
    [settings.arm_models.left]       # optional: an arm's arm and instrument (default Classic + 400006;
    arm = "si"                       # a bag's tool_type and motion tell it otherwise)
    instrument = "420006"
    [[operators]]
    name = "operator_a"
    train = ["sample_logs/operator_a/train"]   # files or folders, relative to the manifest
    test = ["sample_logs/operator_a/test"]     # optional
    frame = "world"                  # optional: frame, rotate, transform, tool_point

Outputs: ``DIR/study.parquet`` (one row per job), ``DIR/study.html`` (tables per operator and
α, every operator's optimum in the base plane, the distances between operators' optima) and
``DIR/manifest.json`` (the manifest with absolute paths, for ``baseplace serve --study DIR``).
"""

from __future__ import annotations

import hashlib
import html
import json
import os
import time
import tomllib
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from app import logs, move, optimize, pattern, pipeline, team
from app.base_pose import body_direction
from app.files import json_default, read_json, write_atomic
from app.optimize import ArmResult
from app.pair import PairResult
from app.report import table_html
from app.resources import STATIC
from app.settings import Settings
from app.team import OBJECTIVES

UNITS = ("left", "right", "pair")
FRAME_KEYS = ("frame", "rotate", "transform", "tool_point")
TEAM = "team"  # the operator name of a team job: one base per arm for every operator (app.team)


@dataclass(frozen=True)
class Operator:
    name: str
    train: tuple[Path, ...]
    test: tuple[Path, ...] = ()
    frame: dict = field(default_factory=dict)  # Settings frame fields (frame, rotate, transform, tool_point)


@dataclass(frozen=True)
class Manifest:
    name: str
    operators: tuple[Operator, ...]
    units: tuple[str, ...]
    alphas: tuple[float, ...]
    settings: Settings  # the overrides applied to the defaults (α per job)
    team: str | None = None  # the team objective ("worst", "mean"): a team job per arm and α; None: none

    @classmethod
    def load(cls, path) -> Manifest:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: cannot read the manifest ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML ({exc})") from None
        return cls.from_dict(data, path.parent, str(path))

    @classmethod
    def from_dict(cls, data: dict, root: Path, where: str = "manifest") -> Manifest:
        unknown = sorted(set(data) - {"name", "arms", "alphas", "settings", "operators", "team"})
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)}")
        try:
            settings = Settings.from_dict(dict(data.get("settings", {})))
        except ValueError as exc:
            raise ValueError(f"{where}: [settings]: {exc}") from None
        units = tuple(data.get("arms", ["left", "right"]))
        if not units or any(u not in UNITS for u in units):
            raise ValueError(f"{where}: arms must be some of {', '.join(UNITS)}, got {list(units)}")
        alphas = tuple(float(a) for a in data.get("alphas", [settings.alpha]))
        if not alphas or any(not 0.0 <= a <= 1.0 for a in alphas):
            raise ValueError(f"{where}: alphas must be numbers in [0, 1], got {list(alphas)}")
        ops = []
        for k, op in enumerate(data.get("operators", [])):
            name = str(op.get("name", f"operator {k + 1}"))
            bad = sorted(set(op) - {"name", "train", "test", *FRAME_KEYS})
            if bad:
                raise ValueError(f"{where}: operator {name!r}: unknown key(s) {', '.join(bad)}")
            paths = lambda v: tuple((root / p).resolve() for p in ([v] if isinstance(v, str) else v))
            if "train" not in op:
                raise ValueError(f"{where}: operator {name!r} has no train recordings")
            frame = {k: op[k] for k in FRAME_KEYS if k in op}
            try:
                settings.replace(**frame)  # the frame options are valid settings
            except ValueError as exc:
                raise ValueError(f"{where}: operator {name!r}: {exc}") from None
            ops.append(Operator(name, paths(op["train"]), paths(op.get("test", [])), frame))
        if not ops:
            raise ValueError(f"{where}: no [[operators]]")
        if len({o.name for o in ops}) != len(ops):
            raise ValueError(f"{where}: operator names must be unique")
        team = data.get("team", False)
        if team is True:
            team = "worst"
        if team is not False and team not in OBJECTIVES:
            raise ValueError(f"{where}: team must be true, false or one of {', '.join(OBJECTIVES)}, got {team!r}")
        if team and any(o.name == TEAM for o in ops):
            raise ValueError(f"{where}: with team set, no operator may be named {TEAM!r} (the team's jobs are)")
        return cls(str(data.get("name", "study")), tuple(ops), units, alphas, settings, team or None)

    def to_dict(self) -> dict:
        defaults = Settings().to_dict()
        return {"name": self.name, "arms": list(self.units), "alphas": list(self.alphas),
                **({"team": self.team} if self.team else {}),
                "settings": {k: v for k, v in self.settings.to_dict().items() if v != defaults[k]},
                "operators": [{"name": o.name, "train": [str(p) for p in o.train], "test": [str(p) for p in o.test],
                               **o.frame} for o in self.operators]}


@dataclass
class Job:
    """One (operator, unit, α): its key, and what a worker needs (arrays, no paths)."""

    operator: str
    unit: str  # left, right, pair
    alpha: float
    key: str
    payload: dict | None  # settings dict, patterns, trajectories; None when the inputs failed to load
    error: str | None = None


def _version() -> str:
    try:
        return version("baseplace")
    except PackageNotFoundError:
        return "dev"


def _digest(h, *arrays) -> None:
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())


def job_key(unit: str, settings: dict, patterns: dict, trajectories: dict) -> str:
    """sha256 of everything a job's result depends on: the code version, the unit, the
    settings (α included) and the arrays it is computed from."""
    h = hashlib.sha256()
    h.update(json.dumps({"version": _version(), "unit": unit, "settings": settings}, sort_keys=True).encode())
    for arm in sorted(patterns):
        for wp in patterns[arm]:
            if wp is not None:
                _digest(h, wp.rep_positions, wp.rep_rotations, wp.rep_visited, wp.rep_time)
    for arm in sorted(trajectories):
        t = trajectories[arm]
        _digest(h, t.t, t.positions, t.rotations)
    return h.hexdigest()[:24]


def make_jobs(manifest: Manifest) -> list[Job]:
    """The study's jobs, with patterns computed here, where the recordings are. An operator
    whose recordings fail to load gives failed jobs carrying the error; the others go on."""
    jobs, team_inputs = [], {}
    for op in manifest.operators:
        settings = manifest.settings.replace(**op.frame)
        try:
            opts = settings.frame_options()
            read = {"tool_point": opts["tool_point"], "arm_models": settings.arm_models}
            place = {k: opts[k] for k in ("frame", "rotate", "transform")}
            train = [logs.load(p, **read, **place) for p in op.train]
            test = [logs.load(p, **read, frame_of=train[0]) for p in op.test]
            if len(train) == 1 and train[0].rcm:  # a recorded set-up: its tilted mounts are scored as recorded
                settings = move.with_recorded_tilts(settings, train[0].placements)
            settings = move.with_recorded_models(settings, train + test)
            trajs = {arm: logs.concatenate([r.arm(arm) for r in train if arm in r.arms]) for arm in logs.ARMS
                     if any(arm in r.arms for r in train)}
            pats = {}
            for arm, traj in trajs.items():
                wp = pattern.analyze(traj.positions, traj.rotations, settings.workspace, durations=traj.durations())
                wpt = None
                if test and any(arm in r.arms for r in test):
                    tt = logs.concatenate([r.arm(arm) for r in test if arm in r.arms])
                    wpt = pattern.analyze(tt.positions, tt.rotations, settings.workspace, durations=tt.durations())
                pats[arm] = (wp, wpt)
            error = None
            team_inputs[op.name] = (pats, trajs, settings.base_tilt, settings.arm_models)
        except (logs.LogFormatError, ValueError, OSError) as exc:
            trajs, pats, error = {}, {}, f"{type(exc).__name__}: {exc}"
        for unit in manifest.units:
            arms = ("left", "right") if unit == "pair" else (unit,)
            for alpha in manifest.alphas:
                # Only the unit's own arms' models: a left job's key does not follow the right arm's.
                s = settings.replace(alpha=alpha, pair=unit == "pair",
                                     arm_models={a: m for a, m in settings.arm_models.items() if a in arms}).to_dict()
                if error is None and not all(a in pats for a in arms):
                    missing = [a for a in arms if a not in pats]
                    jobs.append(Job(op.name, unit, alpha, _failed_key(op.name, unit, alpha), None,
                                    f"ValueError: {op.name} has no {' or '.join(missing)} arm"))
                    continue
                if error is not None:
                    jobs.append(Job(op.name, unit, alpha, _failed_key(op.name, unit, alpha), None, error))
                    continue
                p = {a: pats[a] for a in arms}
                t = {a: trajs[a] for a in arms} if unit == "pair" else {}
                jobs.append(Job(op.name, unit, alpha, job_key(unit, s, p, t),
                                {"operator": op.name, "unit": unit, "settings": s, "patterns": p, "trajectories": t}))
    return jobs + _team_jobs(manifest, team_inputs)


def _team_jobs(manifest: Manifest, inputs: dict) -> list[Job]:
    """With ``manifest.team``: per arm of the study and α, one job placing that arm for every
    operator whose recordings loaded and have it, and with "pair" one job per α placing both arms
    (the team pair, its clearance over every operator's recording). inputs: operator →
    (arm → (train, test) patterns, arm → training trajectory, the mounts' base_tilt, the arms'
    models). One placement serves one mount and one arm model: operators on differently tilted
    mounts, or whose arms or instruments differ, give a failed job."""
    if not manifest.team:
        return []
    jobs = []
    for unit in [u for u in ("left", "right", "pair") if u in manifest.units]:
        arms = ("left", "right") if unit == "pair" else (unit,)
        have = {op: (pats, trajs) for op, (pats, trajs, _, _) in inputs.items() if all(a in pats for a in arms)}
        mounts = {repr(sorted(tilt.items())): tilt for op, (_, _, tilt, _) in inputs.items() if op in have}
        models = {tuple(sorted((a, m) for a, m in ms.items() if a in arms)): {a: m for a, m in ms.items() if a in arms}
                  for op, (_, _, _, ms) in inputs.items() if op in have}
        for alpha in manifest.alphas:
            key_unit = f"{TEAM}:{unit}:{manifest.team}"
            if not have or len(mounts) > 1 or len(models) > 1:
                if not have:
                    why = "no operator's recordings have " + ("both arms" if unit == "pair" else f"a {unit} arm")
                elif len(mounts) > 1:
                    why = ("the operators' recordings stand on differently tilted mounts: one team placement needs "
                           "one mount")
                else:
                    said = ["; ".join(f"{a} {m.label}" for a, m in ms.items()) or "the default"
                            for ms in models.values()]
                    why = (f"the operators' arms or instruments differ ({' / '.join(sorted(said))}): one team "
                           "placement is for one arm model")
                jobs.append(Job(TEAM, unit, alpha, _failed_key(TEAM, key_unit, alpha), None, f"ValueError: {why}"))
                continue
            s = manifest.settings.replace(alpha=alpha, pair=unit == "pair", base_tilt=next(iter(mounts.values())),
                                          arm_models=next(iter(models.values()))).to_dict()
            patterns = {op: {a: pats[a][0] for a in arms} for op, (pats, _) in have.items()}
            trajs = {op: {a: t[a] for a in arms} for op, (_, t) in have.items()} if unit == "pair" else {}
            key_patterns = {f"{op}:{a}": (wp,) for op, by_arm in patterns.items() for a, wp in by_arm.items()}
            key_trajs = {f"{op}:{a}": t for op, by_arm in trajs.items() for a, t in by_arm.items()}
            jobs.append(Job(TEAM, unit, alpha, job_key(key_unit, s, key_patterns, key_trajs),
                            {"operator": TEAM, "unit": unit, "settings": s, "team": manifest.team,
                             "patterns": patterns, "trajectories": trajs}))
    return jobs


def _failed_key(name: str, unit: str, alpha: float) -> str:
    return "failed-" + hashlib.sha256(f"{name}|{unit}|{alpha!r}".encode()).hexdigest()[:16]


def run_job(payload: dict) -> dict:
    """One job, where it runs (a Dask worker or this process): the arm's optimisation, or
    both arms' and the pair search. Returns the JSON-able record of its results."""
    import numba
    import torch


    numba.set_num_threads(1)  # one core per worker process: the cluster spreads the jobs
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    settings = Settings.from_dict(payload["settings"])
    if payload.get("team"):
        return _run_team_job(payload, settings, t0)
    placement = pipeline.optimize(payload["patterns"], payload["trajectories"], settings, workers=1)
    results = placement.arms
    record = {"status": "done", "operator": payload["operator"], "unit": payload["unit"],
              "alpha": settings.alpha, "settings": payload["settings"],
              "arms": {arm: {**r.to_dict(), "timings_s": r.timings_s,
                             "contour": {k: (np.asarray(v).tolist() if v is not None else None)
                                         for k, v in r.contour.items()}}
                       for arm, r in results.items()}}
    if placement.pair is not None:
        record["pair"] = placement.pair.to_dict()
    record["seconds"] = time.perf_counter() - t0
    record["worker"] = {"host": os.uname().nodename, "pid": os.getpid()}
    return record


def _run_team_job(payload: dict, settings: Settings, t0: float) -> dict:
    """A team job: each operator's exact answer for the arm (or both), then the team's base per
    arm (app.team), and for "pair" the team pair; record["team"] is the arm's TeamResult JSON, or
    for "pair" {"left": …, "right": …, "pair": the TeamPair JSON}."""
    unit, patterns = payload["unit"], payload["patterns"]
    arms = ("left", "right") if unit == "pair" else (unit,)
    teams = {}
    for arm in arms:
        answers = {op: optimize.answer_arm(arm, by_arm[arm], settings) for op, by_arm in patterns.items()}
        teams[arm] = team.from_answers(arm, answers, {op: by_arm[arm] for op, by_arm in patterns.items()}, settings,
                                       payload["team"])
    if unit == "pair":
        both = team.team_pair(teams, patterns, payload["trajectories"], settings)
        record = {arm: t.to_dict() for arm, t in teams.items()} | {"pair": both.to_dict()}
    else:
        record = teams[unit].to_dict()
    return {"status": "done", "operator": TEAM, "unit": unit, "alpha": settings.alpha, "settings": payload["settings"],
            "team": record, "seconds": time.perf_counter() - t0,
            "worker": {"host": os.uname().nodename, "pid": os.getpid()}}


@dataclass
class StudyRun:
    """What a run did: jobs run, skipped (finished before), failed; the table; the paths."""

    ran: int
    skipped: int
    failed: int
    table: object  # pandas.DataFrame, one row per job
    paths: dict
    seconds: float
    dashboard: str | None = None


def run_study(manifest: Manifest, out_dir, *, scheduler: str | None = None, workers: int = 2,
              serial: bool = False, progress=None, on_event=None, on_start=None) -> StudyRun:
    """Run (or resume) a study into out_dir.

    scheduler: address of an existing Dask scheduler; default a LocalCluster of ``workers``
    one-thread processes; serial: one after another on one worker thread of this process
    (the baseline of bench_study), through the same futures. progress(done, failed, running, total) after each change;
    on_event(kind, job) with kind "start" (submitted) or "done"/"failed" (recorded);
    on_start(dashboard_link) once the cluster is up.
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    jobs_dir = out / "jobs"
    jobs_dir.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "manifest.json", json.dumps(manifest.to_dict(), indent=1))
    jobs = make_jobs(manifest)
    finished = {j.key for j in jobs if _is_done(jobs_dir / f"{j.key}.json")}
    todo = [j for j in jobs if j.key not in finished]
    counts = {"done": 0, "failed": 0, "running": 0}

    def tell():
        if progress is not None:
            progress(counts["done"] + len(finished), counts["failed"], counts["running"], len(jobs))

    def record(job: Job, result: dict | None, error: str | None) -> None:
        if error is not None:
            result = {"status": "failed", "operator": job.operator, "unit": job.unit, "alpha": job.alpha,
                      "error": error}
        write_atomic(jobs_dir / f"{job.key}.json", json.dumps(result, indent=1, default=json_default))
        counts["done" if error is None else "failed"] += 1
        if on_event is not None:
            on_event("done" if error is None else "failed", job)

    runnable = [j for j in todo if j.payload is not None]
    for j in todo:
        if j.payload is None:
            record(j, None, j.error)
    tell()
    dashboard = None
    if runnable:
        dashboard = _run(runnable, scheduler, workers, serial, record, counts, tell, on_event, on_start)
    table = write_outputs(manifest, jobs, out)
    return StudyRun(counts["done"], len(finished), counts["failed"], table["table"], table["paths"],
                    time.perf_counter() - t_start, dashboard)


def _run(jobs, scheduler, workers, serial, record, counts, tell, on_event, on_start) -> str | None:
    """The jobs as futures of a Dask client, recorded as they complete: on the scheduler given,
    else a LocalCluster of ``workers`` one-thread processes, or with ``serial`` one worker
    thread in this process (no dashboard). Returns the dashboard's link, if any."""
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=1 if serial else workers, threads_per_worker=1, processes=not serial,
                               dashboard_address=None if serial else ":0", silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        link = None if serial and scheduler is None else client.dashboard_link
        if link is not None and on_start is not None:
            on_start(link)
        futures = {}
        for j in jobs:
            f = client.submit(run_job, j.payload, key=f"baseplace-{j.key}", pure=False, retries=1)
            futures[f] = j
            if on_event is not None:
                on_event("start", j)
        counts["running"] = len(futures)
        tell()
        for f in as_completed(futures):
            j = futures[f]
            counts["running"] -= 1
            try:
                record(j, f.result(), None)
            except Exception as exc:  # noqa: BLE001 (the job's own error, or the cluster's: it died too often)
                record(j, None, f"{type(exc).__name__}: {exc}")
            tell()
        return link
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _is_done(path: Path) -> bool:
    if not path.exists():
        return False
    try:
        return read_json(path, "job").get("status") == "done"
    except ValueError:  # a damaged file: run the job again
        return False


# --------------------------------------------------------------------------- outputs


def rows(jobs: list[Job], out: Path) -> list[dict]:
    """One row per job, from its file (jobs not run yet are left out)."""
    out_rows = []
    for j in jobs:
        path = out / "jobs" / f"{j.key}.json"
        if not path.exists():
            continue
        r = read_json(path, "job")
        row = {"operator": j.operator, "unit": j.unit, "alpha": j.alpha, "status": r["status"],
               "error": r.get("error", ""), "key": j.key, "seconds": r.get("seconds", float("nan"))}
        if r["status"] == "done" and "team" in r and j.unit == "pair":
            p = r["team"]["pair"]
            for arm in ("left", "right"):
                b = p["bases"][arm]
                row.update({f"{arm}_x": b["x"], f"{arm}_y": b["y"], f"{arm}_theta_deg": b["theta_deg"],
                            f"{arm}_exact": b["exact"]})
            values = np.array([p["bases"][arm]["exact"] for arm in ("left", "right")])
            row.update(exact=float(values.min() if p["objective"] == "worst" else values.mean()),
                       team_objective=p["objective"], feasible=p["feasible"], separation_m=p["port_separation_m"],
                       clearance_m=p["clearance"]["min_clearance_m"], score_lost_pct=p["score_lost_pct"],
                       worst_loss_pct=max(o["loss_pct"] for ops in p["operators"].values() for o in ops.values()),
                       warnings="\n".join(p.get("warnings", [])))
        elif r["status"] == "done" and "team" in r:
            t = r["team"]
            row.update(x=t["base"]["x"], y=t["base"]["y"], theta_deg=t["base"]["theta_deg"], exact=t["value"],
                       team_objective=t["objective"],
                       worst_loss_pct=max(o["loss_pct"] for o in t["operators"].values()), warnings="")
        elif r["status"] == "done":
            warnings = [w for a in r["arms"].values() for w in a.get("warnings", [])]
            if j.unit == "pair":
                p = r["pair"]
                warnings += p.get("warnings", [])
                for arm in ("left", "right"):
                    b = p["bases"][arm]
                    row.update({f"{arm}_x": b["x"], f"{arm}_y": b["y"], f"{arm}_theta_deg": b["theta_deg"],
                                f"{arm}_exact": b["exact"]})
                row.update(exact=p["total"], feasible=p["feasible"], separation_m=p["port_separation_m"],
                           clearance_m=p["clearance"]["min_clearance_m"], score_lost_pct=p["score_lost_pct"])
            else:
                a = r["arms"][j.unit]
                f = a["refined"]
                row.update(x=f["x"], y=f["y"], theta_deg=f["theta_deg"], exact=f["exact"],
                           reachability=a["reachability"], best_model=a["best_model"])
                if "random" in a:
                    q = a["random"]
                    row.update(test_exact=q["optimum_exact"], random_mean=q["mean"], random_sd=q["sd"],
                               improvement_pct=q["improvement_pct"], test_reachability=q["reachability"])
            row["warnings"] = "\n".join(warnings)
        out_rows.append(row)
    return out_rows


def write_outputs(manifest: Manifest, jobs: list[Job], out: Path) -> dict:
    """study.parquet and study.html from the job files; returns {"table", "paths"}."""
    import io

    import pandas as pd

    table = pd.DataFrame(rows(jobs, out))
    buf = io.BytesIO()
    table.to_parquet(buf, index=False)
    paths = {"parquet": write_atomic(out / "study.parquet", buf.getvalue())}
    paths["html"] = write_atomic(out / "study.html", study_html(manifest, table))
    return {"table": table, "paths": paths}


OPERATOR_COLOURS = ("#336bbf", "#d9822b", "#3a9a5b", "#8b5bb8", "#c23b3b", "#2a9d9d", "#a6761d", "#666666")


def optima_figure(table, settings: Settings | None = None):
    """Every operator's optimum in the base plane: one panel per arm, a colour per operator,
    a marker per α; the study's base ranges dashed."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    done = table[table["status"] == "done"] if len(table) else table
    fig = Figure(figsize=(9.0, 4.2), dpi=100)
    axes = fig.subplots(1, 2)
    markers = "os^Dv<>p"
    alphas = sorted(done["alpha"].unique()) if len(done) else []
    operators = list(dict.fromkeys(table["operator"])) if len(table) else []
    s = settings or Settings()
    for ax, arm in zip(axes, ("left", "right")):
        r = s.ranges[arm]
        ax.add_patch(Rectangle((r.x[0], r.y[0]), r.x[1] - r.x[0], r.y[1] - r.y[0], fill=False, ls="--", color="#999"))
        for k, op in enumerate(operators):
            for m, a in enumerate(alphas):
                sel = done[(done["operator"] == op) & (done["alpha"] == a)]
                for _, row in sel.iterrows():
                    x, y, t = ((row.get("x"), row.get("y"), row.get("theta_deg")) if row["unit"] == arm else
                               (row.get(f"{arm}_x"), row.get(f"{arm}_y"), row.get(f"{arm}_theta_deg")))
                    if x is None or not np.isfinite(x):
                        continue
                    c = OPERATOR_COLOURS[k % len(OPERATOR_COLOURS)]
                    ax.plot(x, y, markers[m % len(markers)], color=c, markersize=8, markeredgecolor="black",
                            label=f"{op}, α = {a:g}")
                    tip = np.array([x, y]) + 0.012 * body_direction(np.radians(t))
                    ax.annotate("", xy=tuple(tip), xytext=(x, y), arrowprops=dict(arrowstyle="->", color=c, lw=1))
        ax.set_title(f"{arm} arm: optimum port and body direction", fontsize=9)
        ax.set_xlabel("X [m]", fontsize=8)
        ax.set_ylabel("Y [m]", fontsize=8)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
    handles, labels = axes[0].get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    if uniq:
        fig.legend(uniq.values(), uniq.keys(), fontsize=7, loc="lower center", ncol=min(4, len(uniq)))
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    return fig


def distances(table) -> list[list[str]]:
    """Per arm and α, the distance between every two operators' optima: ΔXY [cm] and ΔΘ [°]."""
    out = []
    done = table[table["status"] == "done"] if len(table) else table
    for arm in ("left", "right"):
        for a in sorted(done["alpha"].unique()) if len(done) else []:
            pts = {}
            for _, row in done[done["alpha"] == a].iterrows():
                if row["unit"] == arm:
                    pts[row["operator"]] = (row["x"], row["y"], row["theta_deg"])
                elif row["unit"] == "pair":
                    pts[f"{row['operator']} (pair)"] = (row[f"{arm}_x"], row[f"{arm}_y"], row[f"{arm}_theta_deg"])
            names = sorted(pts)
            for i, p in enumerate(names):
                for q in names[i + 1:]:
                    (x1, y1, t1), (x2, y2, t2) = pts[p], pts[q]
                    out.append([arm, f"{a:g}", p, q, f"{np.hypot(x1 - x2, y1 - y2) * 100:.1f}",
                                f"{abs((t1 - t2 + 180) % 360 - 180):.1f}"])
    return out


def study_html(manifest: Manifest, table) -> str:
    import base64
    import io


    parts = [f"<h1>Study: {html.escape(manifest.name)}</h1>",
             (f"<p class='note'>{len(manifest.operators)} operators × {len(manifest.units)} arm(s) × "
              f"{len(manifest.alphas)} α = {len(table)} jobs recorded; generated by baseplace {_version()}.</p>")]
    failed = table[table["status"] == "failed"] if len(table) else table
    if len(failed):
        parts.append("<div class='warnings'><h2>Failed jobs</h2><ul>" + "".join(
            f"<li>{html.escape(r['operator'])}, {r['unit']}, α = {r['alpha']:g}: {html.escape(r['error'])}</li>"
            for _, r in failed.iterrows()) + "</ul></div>")
    fig = optima_figure(table, manifest.settings)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    parts.append("<h2>Every operator's optimum</h2><img class='wide' alt='optima' src='data:image/png;base64,"
                 f"{base64.b64encode(buf.getvalue()).decode()}'>")
    for op in dict.fromkeys(table["operator"]) if len(table) else []:
        sub = table[(table["operator"] == op) & (table["status"] == "done")]
        rows_ = []
        for _, r in sub.sort_values(["alpha", "unit"]).iterrows():
            if r["unit"] == "pair":
                where = (f"L {r['left_x'] * 100:.1f}, {r['left_y'] * 100:.1f}, {r['left_theta_deg']:.1f}; "
                         f"R {r['right_x'] * 100:.1f}, {r['right_y'] * 100:.1f}, {r['right_theta_deg']:.1f}")
                extra = (f"separation {r['separation_m'] * 100:.1f} cm, clearance {r['clearance_m'] * 100:.2f} cm, "
                         f"given up {r['score_lost_pct']:.2f} %" + ("" if r["feasible"] else ", NO FEASIBLE PAIR"))
            else:
                where = f"{r['x'] * 100:.1f}, {r['y'] * 100:.1f}, {r['theta_deg']:.1f}"
                extra = (f"test {r['test_exact']:.1f} vs random {r['random_mean']:.1f} ({r['improvement_pct']:+.1f} %)"
                         if "test_exact" in r and np.isfinite(r.get("test_exact", np.nan)) else "")
            exact = f"{r['exact']:.1f}"
            if op == TEAM:  # the objective: a share of each operator's own optimum
                exact = f"{r['team_objective']} {100 * r['exact']:.1f} % of the own optima"
                extra = f"the largest loss {r['worst_loss_pct']:.2f} %" + (f"; {extra}" if r["unit"] == "pair" else "")
            rows_.append([r["unit"], f"{r['alpha']:g}", where, exact, extra,
                          f"{r['seconds']:.1f}", "⚠" if r.get("warnings") else ""])
        parts.append(f"<h2>{html.escape(op)}</h2>" + table_html(rows_, ["arm", "α", "X, Y [cm], Θ [°]", "exact score",
                                                                      "", "seconds", "warnings"]))
    dist = distances(table)
    if dist:
        parts.append("<h2>How far apart the operators' optima are</h2><p class='note'>The paper's point: "
                     "placements are operator-specific.</p>"
                     + table_html(dist, ["arm", "α", "operator", "operator", "ΔXY [cm]", "ΔΘ [°]"]))

    css = (STATIC / "report.css").read_text()
    return (
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>baseplace study: "
        f"{html.escape(manifest.name)}</title><style>{css}</style></head><body>" + "".join(parts) + "</body></html>"
    )


# --------------------------------------------------------------------------- reading a study back


@dataclass
class StudyResults:
    """A study folder read back: its manifest and each finished job's record, keyed by
    (operator, unit, α)."""

    manifest: Manifest
    records: dict

    def alphas(self) -> list[float]:
        return sorted({a for (_, _, a) in self.records})

    def team(self, alpha: float) -> dict:
        """arm → (its Settings, the team's placement of the arm at α: app.team.TeamResult.to_dict()),
        from the arm's team job or the team pair job; empty without a team job."""
        out = {}
        for (op, unit, a), r in sorted(self.records.items(), key=lambda kv: kv[0][1] == "pair"):
            if op == TEAM and a == alpha:
                by_arm = {arm: r["team"][arm] for arm in ("left", "right")} if unit == "pair" else {unit: r["team"]}
                for arm, t in by_arm.items():
                    out.setdefault(arm, (Settings.from_dict(r["settings"]), t))
        return out

    def team_pair(self, alpha: float):
        """(its Settings, the team pair at α: app.team.TeamPair.to_dict()), or None without a team pair job."""
        r = self.records.get((TEAM, "pair", alpha))
        return None if r is None else (Settings.from_dict(r["settings"]), r["team"]["pair"])

    def optimum(self, operator: str, alpha: float):
        """(settings, {arm: ArmResult}, PairResult or None) of an operator at α: the pair job's
        arms and pair if there is one, else the single-arm jobs; None if nothing finished."""

        pair = self.records.get((operator, "pair", alpha))
        if pair is not None:
            arms = {arm: ArmResult.from_dict(arm, a, alpha) for arm, a in pair["arms"].items()}
            return Settings.from_dict(pair["settings"]), arms, PairResult.from_dict(pair["pair"])
        single = {unit: r for (op, unit, a), r in self.records.items() if op == operator and a == alpha}
        if not single:
            return None
        arms = {arm: ArmResult.from_dict(arm, r["arms"][arm], alpha) for arm, r in sorted(single.items())}
        return Settings.from_dict(next(iter(single.values()))["settings"]).replace(pair=False), arms, None


def load_results(out_dir) -> StudyResults:
    """Read a study folder written by run_study (manifest.json, jobs/*.json)."""
    out = Path(out_dir)
    if not (out / "manifest.json").is_file():
        raise ValueError(f"{out}: not a study folder (no manifest.json; run baseplace study first)")
    data = read_json(out / "manifest.json", "study manifest")
    manifest = Manifest.from_dict(data, out, str(out / "manifest.json"))
    records = {}
    for path in sorted((out / "jobs").glob("*.json")):
        r = read_json(path, "job")
        if r.get("status") == "done":
            records[(r["operator"], r["unit"], float(r["alpha"]))] = r
    return StudyResults(manifest, records)
