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
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app import logs, optimize, pipeline
from app.files import json_default, read_json, write_atomic
from app.settings import Settings
from app.study_manifest import TEAM, Job, Manifest, baseplace_version
from app.study_report import write_outputs


def _digest(h, *arrays) -> None:
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())


def job_key(unit: str, settings: dict, patterns: dict, trajectories: dict) -> str:
    """sha256 of everything a job's result depends on: the code version, the unit, the
    settings (α included) and the arrays it is computed from."""
    h = hashlib.sha256()
    h.update(json.dumps({"version": baseplace_version(), "unit": unit, "settings": settings}, sort_keys=True).encode())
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
            train = pipeline.load(op.train, read, place)  # the first placed, the others in its frame
            test = pipeline.load(op.test, read, place, frame_of=train[0])
            settings = pipeline.recorded_settings(settings, train, test)
            arms = [arm for arm in logs.ARMS if any(arm in r.arms for r in train)]
            pats, trajs = pipeline.working_patterns(train, test, arms, settings)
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
    answers = {op: {arm: optimize.answer_arm(arm, by_arm[arm], settings) for arm in arms}
               for op, by_arm in patterns.items()}
    teams, both = pipeline.team(answers, patterns, payload["trajectories"], settings, payload["team"],
                                pair=unit == "pair")
    record = teams[unit].to_dict() if unit != "pair" else ({arm: t.to_dict() for arm, t in teams.items()}
                                                             | {"pair": both.to_dict()})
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
