"""Command line: ``baseplace <command>``. Errors print one line and exit non-zero."""

from __future__ import annotations

import argparse
import shutil
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from app import recommendation
from app.base_pose import BasePose
from app.files import write_atomic
from app.progress import Progress


class CliError(Exception):
    """A user-facing failure: printed as one line, exit status 2."""


def _cmd_urdf(args) -> None:
    from app import robot

    path = robot.write_urdf(args.out) if args.out else robot.write_urdf()
    print(f"wrote {path}")


def _cmd_instruments(args) -> None:
    from app import arm_model

    arms, tools = arm_model.catalogue()
    print("arms (--arm-type):")
    for key, a in arms.items():
        print(f"  {key:<8} {a.description}: insertion offset {a.insertion_offset} m, yaw {a.yaw[0]:g} … "
              f"{a.yaw[1]:g} rad, pitch {a.pitch[0]:g} … {a.pitch[1]:g} rad, insertion {a.insertion[0]:g} … "
              f"{a.insertion[1]:g} m; takes {' and '.join(map(arm_model.family, a.fits))} instruments")
    print("instruments (--instrument, by model number or name):")
    for t in tools:
        if t.refusal():
            print(f"  {t.model}  {t.names[0]:<32} not modelled: {t.refusal().split(': ', 1)[-1]}")
        else:
            print(f"  {t.model}  {t.names[0]:<32} {t.family:<7} roll D {t.roll_d:.4f} m, "
                  f"wrist {t.wrist_a * 1000:.1f} mm, pitch ±{t.pitch[1]:g}, yaw ±{t.yaw[1]:g} rad")


def _cmd_score(args) -> None:
    from app.resources import SAMPLE_LOGS
    from app.settings import Settings

    settings = Settings(alpha=args.alpha, weighting=args.weighting, arm_models=_models_from_args(args),
                        **({} if args.base_z is None else {"base_z": args.base_z}))
    groups = _setup_groups(_load_logs(args.logs or [SAMPLE_LOGS / "operator_a" / "train"], args,
                                      _frame_options(args)), args)
    for recs in groups:
        if len(groups) > 1:
            print(f"== {recs[0].source}")
        _score(recs, args, settings)


def _score(recs, args, settings) -> None:
    """score's lines for one group of recordings (app.cli._setup_groups)."""
    from app import move, pattern, scoring

    recorded = _recorded_setup(recs)
    settings = move.with_recorded_models(move.with_recorded_tilts(settings, recorded), recs)
    for arm in _arms(args):
        rng_ = settings.ranges[arm]
        # The recorded set-up where the recording has one (a ROS bag), else each arm's own range
        # centre: one Θ does not suit both arms' ranges.
        height = settings.base_z
        if arm in recorded and all(v is None for v in (args.x, args.y, args.theta_deg)):
            r = recorded[arm]
            centre = (r["x"], r["y"], rng_.turned_in(r["theta_deg"]))
            height = r["height_m"] if args.base_z is None else args.base_z
            print(f"[{arm} arm] the recorded set-up ({move.tilt_note(arm, r, settings)})")
        else:
            centre = (rng_.center[0], rng_.center[1], float(np.degrees(rng_.center[2])))
        x, y, theta_deg = (c if v is None else v for v, c in zip((args.x, args.y, args.theta_deg), centre))
        for name, v, (lo, hi), unit in (("X", x, rng_.x, "m"), ("Y", y, rng_.y, "m"),
                                        ("Θ", theta_deg, rng_.theta_deg, "°")):
            if not lo <= v <= hi:
                _warn(args, f"{arm} arm: base {name} = {v:g} {unit} is outside the arm's range {lo:g} … {hi:g} {unit}")
        base = np.array([x, y, np.radians(theta_deg)])
        traj = _trajectory(recs, arm)
        wp = pattern.analyze(traj.positions, traj.rotations, _workspace(args), durations=traj.durations())
        _wait_for_kernels(args)
        parts = scoring.score_poses(base, wp.rep_positions, wp.rep_rotations, height, tilt=settings.tilt(arm),
                                    model=settings.arm_model(arm))
        total = parts.final(wp.rep_visited, settings.alpha, wp.weights(settings.weighting))
        r = parts.reachable
        print(f"[{arm} arm] {settings.arm_model(arm).label}: {len(r)} representative poses "
              f"({int(wp.rep_visited.sum())} in visited voxels)")
        print(f"  base X = {x:.3f} m, Y = {y:.3f} m, Θ = {theta_deg:.1f}°, height {height:.3f} m")
        print(f"  reachable: {r.sum()} / {len(r)} ({r.mean():.0%})")
        if r.any():
            print(f"  mean over reachable poses: joint margin {parts.joint_margin[r].mean():.3f}, "
                  f"LM {parts.lm[r].mean():.3f}, AM {parts.am[r].mean():.3f}")
        weighted = "" if settings.weighting == "voxel" else f", weighted by {settings.weighting}"
        print(f"  score (α = {settings.alpha}{weighted}): {total:.3f}")


def _recorded_setup(recs) -> dict:
    """arm → Recording.placements entry, where one recording says where its arms were (a ROS
    bag); else empty (several recordings may come from several set-ups)."""
    return recs[0].placements if len(recs) == 1 and recs[0].rcm else {}


def _workspace(args):
    from app.pattern import Workspace

    return Workspace(tuple(args.workspace_center), tuple(args.workspace_size), args.voxel)


def _add_log_options(p) -> None:
    p.add_argument("--units", choices=("m", "mm"), default="m", help="position units of the logs")
    p.add_argument("--format", choices=("baseplace", "dvrk", "jigsaws", "rosbag"), default=None,
                   help="skip detection")
    p.add_argument("--drop-bad-rows", action="store_true", help="drop rows with bad values instead of failing")
    p.add_argument("--arm-map", action="append", default=[], metavar="PREFIX=ARM",
                   help="dVRK column prefix or ROS bag namespace to arm, e.g. PSM1=right (repeatable; bags default "
                        "to the dVRK's usual PSM1=right, PSM2=left)")
    p.add_argument("--allow-masters", action="store_true",
                   help="accept master console (MTM) column groups as arms (they are the surgeon's hands, not PSMs)")
    p.add_argument("--split-at-setup-change", action="store_true",
                   help="read a recording whose set-up joints moved or whose instrument changed (a ROS bag) as "
                        "segments, one per set-up; score and replay then take each at its own recorded set-up")
    g = p.add_argument_group("recording frame (give at most one; default: world for files marked "
                             "'# frame: world', exact for ROS bags that fix it, else auto)")
    g.add_argument("--frame", choices=("world", "camera", "auto", "exact"), default=None,
                   help="world: as logged; camera: endoscope frame (up = -z); auto: estimated from the tool axes; "
                        "exact: from a ROS bag's set-up joints, local poses or joint values")
    g.add_argument("--rotate", default=None, metavar="AXIS=DEG,...",
                   help="rotations about world axes in the order written, e.g. x=-90,z=90")
    g.add_argument("--transform", type=_path, default=None, metavar="FILE",
                   help="JSON file with a 4x4 log-to-world matrix (translations in metres)")
    p.add_argument("--tool-point", default=None, metavar="dvrk|jaw-tip|OFFSET",
                   help="the logged point: dvrk (measured_cp, default), jaw-tip, or an offset [m] along tool z")
    g = p.add_argument_group("arm and instrument (default: the Classic PSM with the Classic large needle driver "
                             "400006, or what a ROS bag's tool_type and motion tell; `baseplace instruments` lists "
                             "them)")
    g.add_argument("--arm-type", default=None, metavar="[ARM=]classic|si",
                   help="the PSM generation, for both arms or per arm, e.g. si or left=si,right=classic")
    g.add_argument("--instrument", default=None, metavar="[ARM=]MODEL",
                   help="the instrument by model number or name, for both arms or per arm, e.g. 420006 or "
                        "left=420006,right=420172")
    g.add_argument("--dvrk-config", nargs="+", action="append", default=[], metavar="FILE",
                   help="[left|right] ARM.json TOOL.json: the lab's own dVRK kinematic and tool files (both arms "
                        "when no arm is named; repeatable)")


def _per_arm_values(text: str | None, option: str) -> dict:
    """{arm: value} of "VALUE" (both arms) or "left=V,right=W"."""
    from app.logs import ARMS

    if text is None:
        return {}
    out = {}
    for item in text.split(","):
        arm, sep, value = item.strip().rpartition("=")
        if not sep:
            out.update({a: value for a in ARMS})
        elif arm in ARMS and value:
            out[arm] = value
        else:
            raise CliError(f"{option} expects VALUE or left=VALUE,right=VALUE, got {item!r}")
    return out


def _models_from_args(args) -> dict:
    """arm → app.arm_model.ArmModel of the arms the command line sets (--arm-type, --instrument,
    --dvrk-config); empty when it sets none."""
    from app.arm_model import ArmModel
    from app.logs import ARMS

    types = _per_arm_values(getattr(args, "arm_type", None), "--arm-type")
    tools = _per_arm_values(getattr(args, "instrument", None), "--instrument")
    files = {}
    for item in getattr(args, "dvrk_config", None) or []:
        arms, paths = (item[:1], item[1:]) if item[0] in ARMS else (ARMS, item)
        if len(paths) != 2:
            raise CliError(f"--dvrk-config expects [left|right] ARM.json TOOL.json, got {' '.join(item)}")
        for arm in arms:
            files[arm] = paths
    out = {}
    for arm in ARMS:
        if arm in files:
            if arm in types or arm in tools:
                raise CliError(f"{arm} arm: give --dvrk-config or --arm-type/--instrument, not both")
            out[arm] = ArmModel.from_dvrk(*map(Path, files[arm]))
        elif arm in types or arm in tools:
            out[arm] = ArmModel.of(types.get(arm, "classic"), tools.get(arm))
    return out


def _frame_options(args) -> dict:
    """logs.load keyword arguments of the frame options on the command line."""
    from app import frames

    given = [f"--{k}" for k in ("frame", "rotate", "transform") if getattr(args, k) is not None]
    if len(given) > 1:
        raise CliError(f"give one of --frame, --rotate, --transform, not {' and '.join(given)}")
    return {"frame": args.frame, "rotate": args.rotate,
            "transform": frames.read_transform(args.transform) if args.transform else None,
            "tool_point": _tool_point(args.tool_point) if args.tool_point is not None else "dvrk"}


def _tool_point(text: str):
    try:
        return float(text)
    except ValueError:
        return text  # a convention name, checked by the reader


def _warn(args, text: str) -> None:
    print(f"baseplace {args.command}: warning: {text}", file=sys.stderr, flush=True)


# Commands that score: they start compiling the kernels at once, beside reading the logs.
_SCORING_COMMANDS = ("score", "optimize", "compare", "replay")


def _wait_for_kernels(args) -> None:
    """Before the first score. On a first run after install (numba compiling, not loading
    its cache) stderr says what the wait is for, and how long it took."""
    from app import scoring

    t0 = time.perf_counter()
    said = []

    def note(text: str, waited: float) -> None:
        if not said:
            tqdm.write(f"baseplace {args.command}: {text} …", file=sys.stderr)
            said.append(True)

    scoring.wait_for_kernels(note)
    if said:
        tqdm.write(f"baseplace {args.command}: compiled in {time.perf_counter() - t0:.1f} s", file=sys.stderr)


def _add_workspace_options(p) -> None:
    p.add_argument("--workspace-center", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "Z"))
    p.add_argument("--workspace-size", type=float, nargs=3, default=(0.2, 0.1, 0.1), metavar=("SX", "SY", "SZ"))
    p.add_argument("--voxel", type=float, default=0.02, help="voxel edge [m]")


def _read_options(args, tool_point) -> dict:
    """logs.read keyword arguments of the reading options on the command line."""
    from app import logs

    arm_map = None
    if args.arm_map:
        arm_map = {}
        for item in args.arm_map:
            prefix, _, arm = item.partition("=")
            if not prefix or arm not in logs.ARMS:
                raise CliError(f"--arm-map expects PREFIX=left or PREFIX=right, got {item!r}")
            arm_map[prefix] = arm
    return {"format": args.format, "units": args.units, "tool_point": tool_point, "arm_map": arm_map,
            "on_bad_row": "drop" if args.drop_bad_rows else "error", "allow_masters": args.allow_masters,
            "arm_models": _models_from_args(args)}


def _load_logs(paths, args, options: dict, frame_of=None, models=None):
    """Recordings of all paths in one world frame: the first one placed by ``options`` (or
    into ``frame_of``'s frame), the others into the first one's; a bag read with ``models`` (arm →
    ArmModel, e.g. a --settings file's with the command line's; default: the command line's).
    Warnings go to stderr."""
    from app import logs

    read = _read_options(args, options["tool_point"])
    if models is not None:
        read["arm_models"] = dict(models)
    recs = []
    for path in paths:
        place = {"frame_of": frame_of} if frame_of is not None else {k: options[k] for k in ("frame", "rotate",
                                                                                            "transform")}
        rec = logs.load(path, **read, **place)
        parts = logs.split(rec) if getattr(args, "split_at_setup_change", False) else [rec]
        if len(parts) > 1:
            print(f"{rec.source}: {len(parts)} set-ups, read as " + ", ".join(r.source for r in parts),
                  file=sys.stderr)
        if rec.drop_reasons:  # said, however few: nothing is dropped without a word
            print(f"{rec.source}: dropped " + "; ".join(f"{n} {why}" for why, n in rec.drop_reasons.items()),
                  file=sys.stderr)
        for r in parts:
            for w in r.warnings:
                _warn(args, w)
        frame_of = frame_of or rec
        recs += parts
    return recs


def _setup_groups(recs, args) -> list[list]:
    """The recordings to take one at a time: each segment of a split recording on its own
    (each at its own recorded set-up), else all together."""
    if getattr(args, "split_at_setup_change", False) and len(recs) > 1:
        return [[r] for r in recs]
    return [recs]


def _arms(args) -> tuple[str, ...]:
    return ("left", "right") if args.arm == "both" else (args.arm,)


def _cmd_analyze(args) -> None:
    import json

    from app import pattern

    ws = _workspace(args)
    recs = _load_logs(args.logs, args, _frame_options(args))
    for r in recs:
        print(r.summary())
    out = {}
    for arm in _arms(args):
        traj = _trajectory(recs, arm)
        wp = pattern.analyze(traj.positions, traj.rotations, ws, durations=traj.durations())
        print(f"\n[{arm} arm]\n{wp.summary()}")
        out[arm] = wp.to_dict()
    if args.json:
        write_atomic(args.json, json.dumps({"sources": [r.source for r in recs], "arms": out}, indent=1))
        print(f"\nwrote {args.json}")


def _cmd_simulate(args) -> None:
    from app import simulate

    ops = simulate.SAMPLE_OPERATORS if not args.operator else [simulate.operator_by_name(n) for n in args.operator]
    for op in ops:
        paths = simulate.write_operator(op, args.out, duration_s=args.duration)
        size = sum(p.stat().st_size for p in paths) / 1e6
        print(f"{op.name}: {len(paths)} recordings, {size:.2f} MB in {args.out / op.name}")
    if not args.operator:
        path = simulate.write_camera_example(args.out / "camera_frame" / "dvrk_export.csv.gz")
        print(f"camera-frame dVRK example: {path}")
        path = simulate.write_bag_example(args.out / "rosbag" / "pick_place_setup")
        print(f"ROS bag example: {path}")


class _Progress:
    """Progress of the pipeline's stages on stderr: called with :class:`app.progress.Progress` events.

    Tasks (e.g. the two arms, which run at the same time) each get their own line. On a
    terminal, a live tqdm bar per task whose stage, rate and ETA follow the work; otherwise
    (a log file, a pipe, CI) one line per stage with its time, written when the stage reaches
    100 % (or the next stage starts), so logs get no ``\\r`` frames. A stage ``done`` ends the
    task's current one and shows nothing itself. Thread-safe.
    """

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.live = bool(getattr(self.stream, "isatty", lambda: False)())
        self._tasks: dict[str, list] = {}  # task → [stage, fraction, t0, bar, line written]
        self._lock = threading.Lock()

    def __call__(self, event: Progress) -> None:
        task, stage, fraction, label = event.task, event.stage, event.fraction, event.label
        with self._lock:
            cur = self._tasks.get(task)
            if cur is None or cur[0] != stage:
                if cur is not None:
                    self._finish(task, cur)
                if stage == "done":
                    if cur is not None and cur[3] is not None:
                        cur[3].close()
                    self._tasks.pop(task, None)
                    return
                bar = cur[3] if cur is not None else None
                if self.live and bar is None:
                    # tqdm asks the terminal for its size and hides every bar when a pty reports
                    # 0 rows; shutil falls back to 80 × 24 there.
                    size = shutil.get_terminal_size()
                    bar = tqdm(total=100, file=self.stream, mininterval=0.2, leave=True, ncols=size.columns,
                               nrows=size.lines, position=len(self._tasks), unit="%",
                               bar_format="{desc} {percentage:3.0f}%|{bar:20}| {elapsed}<{remaining} {rate_fmt}")
                if bar is not None:
                    bar.reset(total=100)
                    bar.set_description_str(f"{label:<32}", refresh=False)
                cur = self._tasks[task] = [stage, 0.0, time.perf_counter(), bar, False]
            cur[1] = min(max(float(fraction), 0.0), 1.0)
            if cur[3] is not None:
                cur[3].update(round(100 * cur[1]) - cur[3].n)
            elif cur[1] >= 1.0:
                self._finish(task, cur)

    def _finish(self, task: str, cur: list) -> None:
        if cur[3] is None and not cur[4]:
            cur[4] = True
            prefix = f"{task}: " if task else ""
            self.stream.write(f"{prefix}{cur[0]}: {cur[1]:.0%} in {time.perf_counter() - cur[2]:.1f} s\n")
            self.stream.flush()

    def close(self) -> None:
        with self._lock:
            for task, cur in self._tasks.items():
                self._finish(task, cur)
                if cur[3] is not None:
                    cur[3].close()
            self._tasks.clear()


def _settings_from_args(args):
    from app.settings import Settings

    base = Settings.load(args.settings) if args.settings else Settings()
    changes = {}
    for key in ("alpha", "samples", "grid", "seed", "base_z", "voxel"):
        v = getattr(args, key, None)
        if v is not None:
            changes[key] = v
    if args.epochs is not None:
        changes["mlp_epochs"] = args.epochs
    if getattr(args, "pair", None) is not None:
        changes["pair"] = args.pair
    if getattr(args, "clearance", None) is not None:
        changes["clearance"] = None if args.clearance == "off" else args.clearance
    if getattr(args, "port_separation", None) is not None:
        changes["port_separation"] = args.port_separation
    if getattr(args, "tolerance", None) is not None:
        changes["tolerance_levels"] = args.tolerance
    if getattr(args, "robust", None) is not None:
        changes["robust_radius"], changes["robust_theta_deg"] = args.robust[0] / 100, args.robust[1]
    if getattr(args, "weighting", None) is not None:
        changes["weighting"] = args.weighting
    if args.workspace_center is not None:
        changes["workspace_center"] = args.workspace_center
    if args.workspace_size is not None:
        changes["workspace_size"] = args.workspace_size
    frame = _frame_options(args)
    if any(frame[k] is not None for k in ("frame", "rotate", "transform")):  # the command line wins
        changes.update(frame=frame["frame"], rotate=frame["rotate"],
                       transform=None if frame["transform"] is None else frame["transform"].tolist())
    if args.tool_point is not None:
        changes["tool_point"] = frame["tool_point"]
    models = _models_from_args(args)
    if models:  # the command line wins, arm by arm
        changes["arm_models"] = {**base.arm_models, **models}
    return base.replace(**changes) if changes else base


def run_optimization(train_paths, test_paths, arms, settings, args, progress=None, cancel=None, on_answer=None):
    """Patterns from the logs, then app.pipeline.optimize (the answer, passed to on_answer
    (Placement) at once, then the surrogates unless ``args.answer_only``). Returns a :class:`_Run`
    of (results, provenance, replays, pair, patterns, trajectories, settings): provenance holds
    the sources, each recording's frame and the recordings' warnings; replays maps each arm to the
    training motion replayed at the middle of its range and at the recommended placement (the
    pair's when both arms were placed together, else the arm's optimum) (app.replay.Replay,
    Replay); pair is the
    app.pair.PairResult, or None; patterns maps each arm to its (training, test or None)
    WorkingPattern, trajectories to its training app.logs.Trajectory; settings are those used: the
    given ones, with a recorded set-up's tilted mounts (app.move.with_recorded_tilts)."""
    from app import move, pattern, pipeline

    recs = _load_logs(train_paths, args, settings.frame_options(), models=settings.arm_models)
    settings = move.with_recorded_models(move.with_recorded_tilts(settings, _recorded_setup(recs)), recs)
    test_recs = (_load_logs(test_paths, args, settings.frame_options(), frame_of=recs[0], models=settings.arm_models)
                 if test_paths else [])
    patterns, trajs = {}, {}
    for arm in arms:
        if progress is not None:
            progress(Progress(arm, "working pattern", 0.0))
        traj = trajs[arm] = _trajectory(recs, arm)
        wp = pattern.analyze(traj.positions, traj.rotations, settings.workspace, durations=traj.durations())
        wpt = None
        if test_recs:
            tt = _trajectory(test_recs, arm)
            wpt = pattern.analyze(tt.positions, tt.rotations, settings.workspace, durations=tt.durations())
        if progress is not None:
            progress(Progress(arm, "working pattern", 1.0))
        patterns[arm] = (wp, wpt)
    _wait_for_kernels(args)
    placement = pipeline.optimize(patterns, trajs, settings,
                                  progress=progress, cancel=cancel, on_answer=on_answer,
                                  surrogates=not getattr(args, "answer_only", False))
    results, both = placement.arms, placement.pair
    provenance = {
        "sources": {"train": [r.source for r in recs], "test": [r.source for r in test_recs]},
        "frames": {"train": [r.frame_info() for r in recs], "test": [r.frame_info() for r in test_recs]},
        "warnings": [w for r in recs + test_recs for w in r.warnings],
    }
    # The replay compares the middle of the range with the placement recommended.
    rec = recommendation.recommend(results, both, settings)
    chosen = {arm: tuple(b) for arm, b in rec.arrays.items()}
    replays = {arm: (_replay(recs, arm, settings, settings.ranges[arm].center),
                     _replay(recs, arm, settings, chosen[arm])) for arm in results}
    if _recorded_setup(recs):  # the recording says where the arms were: how to get from there
        recorded = recs[0].placements
        trajectories = {arm: _trajectory(recs, arm) for arm in rec.bases if arm in recorded}
        provenance["move"] = move.recommended_moves(recorded, rec.bases, rec.scores,
                                                    {arm: p[0] for arm, p in patterns.items()}, trajectories, settings)
    return _Run(results, provenance, replays, both, patterns, trajs, settings)


@dataclass
class _Run:
    """What :func:`run_optimization` gives."""

    results: dict
    provenance: dict
    replays: dict
    pair: object
    patterns: dict
    trajectories: dict
    settings: object


def _trajectory(recs, arm):
    """One arm's trajectory over several recordings, laid end to end in time."""
    from app import logs

    have = [r.arm(arm) for r in recs if arm in r.arms]
    if not have:
        raise CliError(f"no recording has a {arm} arm (use --arm to pick another)")
    return logs.concatenate(have)


def _replay(recs, arm, settings, base):
    from app import replay

    return replay.replay(_trajectory(recs, arm), base, settings.base_z, min_shaft_distance=settings.min_shaft_distance,
                         tilt=settings.tilt(arm), model=settings.arm_model(arm))


def _print_result(arm, r) -> None:
    f, g = r.refined, r.grid_exact_best
    if r.surrogates:
        o = r.optimum
        print(f"[{arm} arm] best model: {r.best_model}; " + ", ".join(
            f"{k} RMSE {v['rmse']:.2f}" for k, v in r.regressors.items()))
        print(f"  surrogate optimum X {o.x * 100:.1f} cm, Y {o.y * 100:.1f} cm, Θ {o.theta_deg:.1f}°: "
              f"predicted {o.predicted:.2f}, exact {o.exact:.2f}")
    else:
        print(f"[{arm} arm] exact answer (surrogates not run)")
    print(
        f"  refined           X {f.x * 100:.1f} cm, Y {f.y * 100:.1f} cm, Θ {f.theta_deg:.1f}°: "
        f"exact {f.exact:.2f} (from the {f.start}; reachability {r.reachability:.0%})"
    )
    print(
        f"  best exact on grid X {g.x * 100:.1f} cm, Y {g.y * 100:.1f} cm, Θ {g.theta_deg:.1f}°: "
        f"exact {g.exact:.2f}"
    )
    for t in r.tolerance:
        print(f"  tolerance {t.level:.0%}: {t.sentence(arm)}")
    if r.robust is not None:
        print(f"  {r.robust.sentence(arm)}")
    if r.random:
        q = r.random
        print(f"  test tasks: optimum {q['optimum_exact']:.2f} vs random {q['mean']:.2f} ± {q['sd']:.2f} "
              f"(n = {q['n']}), percentile {q['optimum_percentile']:.1f}, improvement {q['improvement_pct']:+.1f} %; "
              f"reachability at the optimum {q['reachability']:.0%}")


def _answer_lines(placement, settings) -> list[str]:
    """The answer, as soon as it is known (before the surrogates); then the recommendation once
    the pair robust to the cart error is placed."""
    if placement.pair is not None and placement.pair.robust is not None:
        rec = recommendation.recommend(placement.arms, placement.pair, settings)
        t = placement.timings_s["answer"] + placement.timings_s.get("robust_pair", 0.0)
        return [f"recommendation ({t:.1f} s; the surrogates follow): {rec.headline()}"] + [
            f"  {rec.arm_line(arm)}" for arm in rec.bases]
    t = placement.timings_s["answer"]
    lines = [f"answer (exact, {t:.1f} s{'' if placement.complete else '; the surrogates follow'}):"]
    for arm, r in placement.arms.items():
        f = r.refined
        lines.append(f"  {arm:<5} X {f.x * 100:.1f} cm, Y {f.y * 100:.1f} cm, Θ {f.theta_deg:.1f}°: "
                     f"exact {f.exact:.2f}")
    if placement.pair is not None:
        lines.append(f"  both arms: {placement.pair.message}")
        for arm, b in placement.pair.bases.items():
            lines.append(f"  {arm:<5} X {b[0] * 100:.1f} cm, Y {b[1] * 100:.1f} cm, Θ {np.degrees(b[2]):.1f}°: "
                         f"exact {placement.pair.scores[arm]:.2f}")
    return lines


def _print_pair(both) -> None:
    from app import clearance

    d = both.to_dict()
    print(f"[both arms] {d['message']}")
    for arm, b in d["bases"].items():
        print(
            f"  {arm:<5} X {b['x'] * 100:.1f} cm, Y {b['y'] * 100:.1f} cm, Θ {b['theta_deg']:.1f}°: "
            f"exact {b['exact']:.2f}"
        )
    c = d["clearance"]
    print(f"  summed {d['total']:.2f} (alone {d['unconstrained']['total']:.2f}, given up {d['score_lost']:.2f}, "
          f"{d['score_lost_pct']:.2f} %); ports {d['port_separation_m'] * 100:.1f} cm apart; "
          f"minimum clearance: {clearance.closest_words(c)}; closer than {c['threshold_m'] * 100:.1f} cm "
          f"{100 * c['below_threshold_share']:.1f} % of the time")
    for arm, ts in both.tolerance.items():
        for t in ts:
            print(f"  tolerance {t.level:.0%}: {t.sentence(arm)}")
    r = both.robust
    if r is not None:
        print(f"  {r.sentence()}")
        for arm, b in (r.pair.bases.items() if r.pair.feasible else ()):
            pose = BasePose.from_array(b)
            print(f"    {arm:<5} X {pose.x * 100:.1f} cm, Y {pose.y * 100:.1f} cm, Θ {pose.theta_deg:.1f}°: exact "
                  f"{r.exact[arm]:.2f}, worst {r.worst[arm]:.2f} (the nominal pair: {r.nominal_exact[arm]:.2f}, worst "
                  f"{r.nominal_worst[arm]:.2f})")


def _cmd_optimize(args) -> None:
    from app import report

    settings = _settings_from_args(args)
    bar = _Progress()
    try:
        run = run_optimization(
            args.logs, args.test, _arms(args), settings, args, progress=bar,
            on_answer=lambda placement: [tqdm.write(line, file=sys.stdout)
                                         for line in _answer_lines(placement, settings)])
    finally:
        bar.close()
    results, provenance, replays, both, settings = run.results, run.provenance, run.replays, run.pair, run.settings
    for arm, r in results.items():
        _print_result(arm, r)
        for w in r.warnings:
            _warn(args, w)
    if both is not None:
        _print_pair(both)
        for w in both.warnings():
            _warn(args, w)
    rec = report.recommendation(settings, results, provenance, both)
    print(f"RECOMMENDATION: {rec.headline()}")
    for line in [rec.models_line()] + [rec.arm_line(arm) for arm in rec.bases] + rec.room_lines() + list(rec.notes):
        print(f"  {line}")
    if rec.moves:
        print("  from your recorded set-up:")
        for line in rec.instructions():
            print(f"    {line}")
    paths = report.write_outputs(args.out, settings, results, title=", ".join(map(str, args.logs)),
                                 provenance=provenance, replays=replays, pair=both)
    print(f"wrote {', '.join(str(p) for p in paths.values())}")


def _cmd_compare(args) -> None:
    import json

    settings = _settings_from_args(args)
    rows, pairs, team_inputs = {}, {}, {}
    bar = _Progress()
    try:
        for d in args.operators:
            train, test = d / "train", d / "test"
            if not train.is_dir():
                raise CliError(f"{d}: expected a train/ folder (and test/) inside")
            run = run_optimization(
                [train],
                [test] if test.is_dir() else [],
                _arms(args),
                settings,
                args,
                progress=lambda p, name=d.name: bar(replace(p, task=f"{name} {p.task}")),
            )
            results, both = run.results, run.pair
            rows[d.name] = {arm: r.to_dict() for arm, r in results.items()}
            team_inputs[d.name] = (results, run.patterns, run.trajectories, run.settings)
            if both is not None:
                pairs[d.name] = both.to_dict()
            for r in results.values():
                for w in r.warnings:
                    _warn(args, f"{d.name}: {w}")
    finally:
        bar.close()
    header = (f"{'operator':<14}{'arm':<7}{'X [cm]':>8}{'Y [cm]':>8}{'Θ [°]':>8}{'exact':>10}{'test opt':>10}"
              f"{'random':>18}{'improv.':>9}")
    lines = [header, "-" * len(header)]
    for op, arms in rows.items():
        for arm, r in arms.items():
            f, q = r["refined"], r.get("random")
            rand = f"{q['mean']:.1f} ± {q['sd']:.1f}" if q else "—"
            test_opt = f"{q['optimum_exact']:.1f}" if q else "—"  # no test recordings, or the answer alone
            improvement = f"{q['improvement_pct']:+.1f}%" if q else "—"
            lines.append(
                f"{op:<14}{arm:<7}{f['x'] * 100:>8.1f}{f['y'] * 100:>8.1f}{f['theta_deg']:>8.1f}{f['exact']:>10.1f}"
                f"{test_opt:>10}{rand:>18}{improvement:>9}"
            )
    if pairs:
        head = (f"{'operator':<14}{'left X, Y, Θ':>20}{'right X, Y, Θ':>22}{'sep [cm]':>10}{'clear [cm]':>12}"
                f"{'given up':>10}")
        lines += ["", "Both arms together (clearance, port separation, regions):", head, "-" * len(head)]
        for op, p in pairs.items():
            b = p["bases"]
            fmt = lambda x: f"{x['x'] * 100:.1f}, {x['y'] * 100:.1f}, {x['theta_deg']:.1f}"
            lines.append(f"{op:<14}{fmt(b['left']):>20}{fmt(b['right']):>22}{p['port_separation_m'] * 100:>10.1f}"
                         f"{p['clearance']['min_clearance_m'] * 100:>12.2f}{p['score_lost_pct']:>9.2f}%"
                         + ("" if p["feasible"] else "  infeasible"))
    team, team_pair = _team(team_inputs, settings, args.team) if args.team else ({}, None)
    if team:
        lines += ["", f"One placement for the team ({args.team} of each operator's score over their own optimum):"]
        for arm, t in team.items():
            b = t.base
            lines.append(f"  {arm:<5} X {b.x * 100:.1f} cm, Y {b.y * 100:.1f} cm, Θ {b.theta_deg:.1f}°: "
                         f"{args.team} {t.value:.1%} of the own optima")
            for op, loss in t.losses().items():
                lines.append(f"    {op:<14} exact {t.scores[op]:.1f} (own optimum {t.own[op]:.1f}): loss {loss:.2%}")
            if t.robust is not None:
                r, e = t.robust, t.robust.error
                lines.append(f"  {arm:<5} robust to {e.radius_m * 100:g} cm and ±{e.theta_deg:g}°: "
                             f"X {r.base.x * 100:.1f} cm, Y {r.base.y * 100:.1f} cm, Θ {r.base.theta_deg:.1f}°: "
                             f"{args.team} {r.worst:.1%} of the own optima in the worst case (the team base: "
                             f"{r.nominal_worst:.1%})")
                for op, loss in t.losses(t.robust_scores).items():
                    lines.append(f"    {op:<14} exact {t.robust_scores[op]:.1f}: loss {loss:.2%}")
    if team_pair is not None:
        p = team_pair.pair
        lines += ["", f"Both arms together for the team (clearance over every operator's recording): {p.message}"]
        losses = team_pair.losses()
        for arm, b in p.bases.items():
            pose = BasePose.from_array(b)
            lines.append(f"  {arm:<5} X {pose.x * 100:.1f} cm, Y {pose.y * 100:.1f} cm, Θ {pose.theta_deg:.1f}°: "
                         f"{args.team} {p.scores[arm]:.1%} of the own optima")
            for op, loss in losses[arm].items():
                lines.append(f"    {op:<14} exact {team_pair.scores[arm][op]:.1f} (own optimum "
                             f"{team_pair.own[arm][op]:.1f}): loss {loss:.2%}")
        for op, c in team_pair.clearance.items():
            lines.append(f"  {op:<14} closest {c['min_clearance_m'] * 100:.2f} cm at {c['min_clearance_at_s']:.1f} s")
        for w in p.warnings():
            _warn(args, f"team pair: {w}")
    team_json = {arm: t.to_dict() for arm, t in team.items()}
    if team_pair is not None:
        team_json["pair"] = team_pair.to_dict()
    table = "\n".join(lines)
    print(table)
    write_atomic(args.out / "compare.txt", table + "\n")
    write_atomic(args.out / "compare.json", json.dumps({"settings": settings.to_dict(), "operators": rows,
                                                        **({"pairs": pairs} if pairs else {}),
                                                        **({"team": team_json} if team else {})}, indent=1))
    print(f"wrote {args.out / 'compare.txt'}, {args.out / 'compare.json'}")


def _team(inputs: dict, settings, objective: str) -> tuple[dict, object]:
    """(arm → app.team.TeamResult over the operators of ``inputs`` (name → (ArmResult by arm,
    patterns by arm, trajectories by arm, the settings used)), for the arms every operator has;
    the team pair (app.team.TeamPair) when those are both arms and the settings place the pair,
    else None). One placement serves one mount and one arm model: operators recorded on differently
    tilted mounts, or whose arms or instruments differ, are refused."""
    from app import team

    mounts = {op: s.base_tilt for op, (_, _, _, s) in inputs.items()}
    if len({repr(sorted(m.items())) for m in mounts.values()}) > 1:
        raise CliError("--team: the operators' recordings stand on differently tilted mounts (" + "; ".join(
            f"{op}: {', '.join(m) or 'upright'}" for op, m in mounts.items()) + "); one team placement needs one mount")
    models = {op: s.models() for op, (_, _, _, s) in inputs.items()}
    if len({tuple(sorted(m.items())) for m in models.values()}) > 1:
        raise CliError("--team: the operators' arms or instruments differ (" + "; ".join(
            f"{op}: " + ", ".join(f"{a} {m.label}" for a, m in ms.items()) for op, ms in models.items())
            + "); one team placement is for one arm model")
    settings = next(iter(inputs.values()))[3]
    arms = set.intersection(*(set(results) for results, _, _, _ in inputs.values()))
    patterns = {op: {arm: p[0] for arm, p in pats.items()} for op, (_, pats, _, _) in inputs.items()}
    teams = {arm: team.from_answers(arm, {op: results[arm] for op, (results, _, _, _) in inputs.items()},
                                    {op: patterns[op][arm] for op in inputs}, settings, objective)
             for arm in ("left", "right") if arm in arms}
    if not (settings.pair and set(teams) == {"left", "right"}):
        return teams, None
    return teams, team.team_pair(teams, patterns, {op: trajs for op, (_, _, trajs, _) in inputs.items()}, settings)


def _add_optimize_options(p) -> None:
    p.add_argument("--arm", choices=("left", "right", "both"), default="both")
    p.add_argument("--alpha", type=float, default=None, help="weight of unvisited voxels (default 0.5)")
    p.add_argument("--samples", type=int, default=None, help="random bases scored for the dataset (default 20000)")
    p.add_argument("--grid", type=int, default=None, help="grid points per axis (default 80: 512,000 bases)")
    p.add_argument("--epochs", type=int, default=None, help="MLP epochs")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--base-z", type=float, default=None, help="RCM height [m]")
    p.add_argument("--voxel", type=float, default=None, help="voxel edge [m]")
    p.add_argument("--workspace-center", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"))
    p.add_argument("--workspace-size", type=float, nargs=3, default=None, metavar=("SX", "SY", "SZ"))
    p.add_argument("--settings", type=_path, default=None, help="settings JSON (or a result.json) to start from")
    p.add_argument("--pair", action=argparse.BooleanOptionalAction, default=None,
                   help="place both arms together under the clearance and port constraints (default: on when "
                        "both arms are optimised)")
    p.add_argument("--clearance", type=_clearance, default=None, metavar="M",
                   help="minimum clearance between the arms outside the patient [m] (default 0.01; 'off')")
    p.add_argument("--port-separation", type=float, default=None, metavar="M",
                   help="minimum distance between the two ports [m] (default 0.08; 0: off)")
    p.add_argument("--tolerance", type=_levels, default=None, metavar="LEVELS",
                   help="report how far off each placement may be with its score within these fractions of the "
                        "best, e.g. '0.01,0.02' or '1%%,2%%' (default 1 %% and 2 %%)")
    p.add_argument("--robust", type=_cart_error, default=None, metavar="R_CM,THETA_DEG",
                   help="the cart error the recommendation is robust to: every constraint holds with the cart up "
                        "to R_CM cm and ±THETA_DEG° off, its worst exact score highest (default '1,5'; '0,0': a "
                        "placement as exact as you can)")
    _add_weighting_option(p, default=None)
    p.add_argument("--answer-only", action="store_true",
                   help="only the exact answer (seconds): skip the paper's surrogates (Table I, surrogate optimum, "
                        "test-task comparison)")
    p.add_argument("--out", type=_path, default=_path("out"))
    _add_log_options(p)


def _add_weighting_option(p, default) -> None:
    p.add_argument("--weighting", choices=("voxel", "time"), default=default,
                   help="how a visited representative pose counts: 'voxel' (the paper: 1 each, the default) or "
                        "'time' (by its share of the recording's time)")


def _levels(text: str) -> list[float]:
    try:
        return [float(v.strip().rstrip("%")) / (100 if v.strip().endswith("%") else 1) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected fractions like 0.01,0.02 or 1%,2%, got {text!r}") from None


def _cart_error(text: str) -> tuple[float, float]:
    try:
        r, t = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected R_CM,THETA_DEG such as 1,5, got {text!r}") from None
    return r, t


def _clearance(text: str):
    if text.strip().lower() in ("off", "none"):
        return "off"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres or 'off', got {text!r}") from None


def _cmd_replay(args) -> None:
    from app.resources import SAMPLE_LOGS
    from app.settings import Settings

    result = None
    if args.result:
        from app.files import read_json

        result = read_json(args.result, "the result")
        if not isinstance(result, dict) or "arms" not in result:
            raise CliError(f"{args.result}: not a baseplace result.json (no 'arms')")
    settings = Settings.load(args.result) if args.result else Settings()
    if args.base_z is not None:
        settings = settings.replace(base_z=args.base_z)
    if _models_from_args(args):  # the command line wins, arm by arm
        settings = settings.replace(arm_models={**settings.arm_models, **_models_from_args(args)})
    options = _frame_options(args)
    if not any(options[k] is not None for k in ("frame", "rotate", "transform")):
        options.update({k: v for k, v in settings.frame_options().items() if k != "tool_point"})
    groups = _setup_groups(_load_logs(args.logs or [SAMPLE_LOGS / "operator_a" / "train"], args, options,
                                      models=settings.arm_models), args)
    recommended = recommendation.from_result(result) if result is not None else {}
    _wait_for_kernels(args)
    for recs in groups:
        if len(groups) > 1:
            print(f"== {recs[0].source}")
        _replay_group(recs, args, settings, recommended)


def _replay_group(recs, args, settings, recommended) -> None:
    """replay's lines for one group of recordings (app.cli._setup_groups)."""
    from app import move, replay

    recorded = _recorded_setup(recs)
    settings = move.with_recorded_models(move.with_recorded_tilts(settings, recorded), recs)
    given = (args.x, args.y, args.theta_deg)
    by_default = given == (None, None, None)
    for arm in _arms(args):
        rng_ = settings.ranges[arm]
        height = settings.base_z
        if arm in recorded and by_default:
            # The lab's own set-up, at its own height, is what the recording was made at.
            name, r = move.REPLAY_NAMES[0], recorded[arm]
            base = (r["x"], r["y"], np.radians(rng_.turned_in(r["theta_deg"])))  # Θ as the range writes it
            height = r["height_m"] if args.base_z is None else args.base_z
        else:
            centre = (rng_.center[0], rng_.center[1], float(np.degrees(rng_.center[2])))
            x, y, t = (c if v is None else v for v, c in zip(given, centre))
            name, base = ("range centre" if by_default else "given base"), (x, y, np.radians(t))
        here = _replay(recs, arm, settings.replace(base_z=height), base)
        if arm in recommended:
            there = _replay(recs, arm, settings, recommended[arm].to_array())
            label = move.REPLAY_NAMES[1] if name == move.REPLAY_NAMES[0] else "optimum"
            comparison = replay.compare_replays(here, there, names=(name, label))
        else:
            comparison = {name: here.summary()}
        rows = replay.comparison_rows(comparison)
        widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
        print(f"[{arm} arm] {settings.arm_model(arm).label}: {here.t[-1] - here.t[0]:.1f} s, {len(here.t)} samples, "
              f"base height {height:.3f} m"
              + (f" (the recommendation's {settings.base_z:.3f} m)"
                 if arm in recommended and abs(height - settings.base_z) >= 5e-4 else ""))
        for r in rows:
            print("  " + "  ".join(c.ljust(w) if k == 0 else c.rjust(w) for k, (c, w) in enumerate(zip(r, widths))))
        for label, s in comparison.items():
            worst = "; ".join(f"{m['t_s']:.1f} s ({m['joint']}, margin {m['min_margin']:.2f}"
                              f"{'' if m['reachable'] else ', unreachable'})" for m in s["worst_moments"])
            print(f"  worst moments at the {label}: {worst}")
    moves = move.setup_moves(recorded, {a: b for a, b in recommended.items() if a in _arms(args)},
                             settings.base_z) if by_default else {}
    if moves:
        print("your recorded set-up → the recommendation:")
        for line in move.move_lines(moves):
            print(f"  {line}")


def _cmd_study(args) -> None:
    from app import study

    try:
        manifest = study.Manifest.load(args.manifest)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    live = sys.stderr.isatty()
    bar = tqdm(total=0, file=sys.stderr, unit="job", disable=not live,
               bar_format="{desc} {n}/{total} jobs|{bar:20}| {elapsed}<{remaining}")
    last = [None]

    def progress(done, failed, running, total):
        text = f"study: {done} done, {failed} failed, {running} running of {total}"
        if live:
            bar.total, bar.n = total, done + failed
            bar.set_description_str(text, refresh=False)
            bar.refresh()
        elif (done, failed) != last[0]:  # a log: one line per finished job
            print(text, file=sys.stderr, flush=True)
            last[0] = (done, failed)

    def on_event(kind, job):
        if kind == "failed":
            _warn(args, f"{job.operator}, {job.unit}, α = {job.alpha:g}: job failed (see study.html)")

    where = args.scheduler or f"a local cluster of {args.workers} worker processes"
    print(f"study {manifest.name}: {len(manifest.operators)} operators × {len(manifest.units)} arm(s) × "
          f"{len(manifest.alphas)} α on {where}", flush=True)
    try:
        run = study.run_study(manifest, args.out, scheduler=args.scheduler, workers=args.workers,
                              progress=progress, on_event=on_event, on_start=lambda link: print(
                                  f"Dask dashboard: {link}", flush=True))
    finally:
        bar.close()
    print(f"ran {run.ran} jobs, skipped {run.skipped} finished before, {run.failed} failed, in {run.seconds:.1f} s")
    print(f"wrote {run.paths['parquet']}, {run.paths['html']}")


def _cmd_serve(args) -> None:
    from app.dashboard.server import main as serve

    if not _is_loopback(args.host):
        print(f"baseplace serve: warning: listening on {args.host}:{args.port}, beyond this machine. The dashboard "
              "has no authentication: anyone who can reach this port can view the recordings, upload files and "
              "start optimisations. On a shared (e.g. hospital) network, keep the default 127.0.0.1 and put an "
              "authenticating reverse proxy in front (README: \"Serving beyond this machine\").",
              file=sys.stderr, flush=True)
    frame = _frame_options(args)
    if args.study is not None and args.logs:
        raise CliError("give recordings or --study, not both")
    serve(
        args.logs,
        args.test,
        host=args.host,
        port=args.port,
        read_options=_read_options(args, frame.pop("tool_point")),
        frame_options=frame,
        study_dir=args.study,
        data_dir=args.data,
        split=args.split_at_setup_change,
    )


def _is_loopback(host: str) -> bool:
    import ipaddress

    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="baseplace", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("urdf", help="regenerate robots/psm.urdf from the kinematics")
    p.add_argument("--out", type=_path, default=None)
    p.set_defaults(func=_cmd_urdf)

    p = sub.add_parser("instruments", help="the dVRK arms and instruments baseplace models, from the dVRK's own list")
    p.set_defaults(func=_cmd_instruments)

    p = sub.add_parser("score", help="exact score and reachability of one base placement")
    p.add_argument("logs", nargs="*", type=_path, help="recordings (default: sample operator_a, training logs)")
    p.add_argument("--arm", choices=("left", "right", "both"), default="both")
    _add_workspace_options(p)
    _add_log_options(p)
    p.add_argument("--x", type=float, default=None, help="base X [m] (default: the middle of each arm's range)")
    p.add_argument("--y", type=float, default=None, help="base Y [m] (default: the middle of each arm's range)")
    p.add_argument("--theta-deg", type=float, default=None,
                   help="base yaw Θ [deg] (default: the middle of each arm's range)")
    p.add_argument("--base-z", type=float, default=None,
                   help="RCM height [m] (default: the recorded one for a bag's set-up, else 0.13)")
    p.add_argument("--alpha", type=float, default=0.5, help="weight of unvisited voxels, 0…1")
    _add_weighting_option(p, default="voxel")
    p.set_defaults(func=_cmd_score)

    p = sub.add_parser("analyze", help="working pattern of recorded logs: voxel visits and orientation clusters")
    p.add_argument("logs", nargs="+", type=_path, help="recording files or folders")
    p.add_argument("--arm", choices=("left", "right", "both"), default="both")
    p.add_argument("--json", type=_path, default=None, help="write the full pattern as JSON")
    _add_workspace_options(p)
    _add_log_options(p)
    p.set_defaults(func=_cmd_analyze)

    p = sub.add_parser("simulate", help="write synthetic operator recordings (the sample logs)")
    p.add_argument("--out", type=_path, default=_path("sample_logs"))
    p.add_argument("--operator", action="append", default=[], help="operator name (repeatable; default all)")
    p.add_argument("--duration", type=float, default=70.0, help="seconds per recording")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("optimize", help="optimal base pose per arm: sampling, regressors, grid optimum, validation")
    p.add_argument("logs", nargs="+", type=_path, help="training recordings (files or folders)")
    p.add_argument("--test", nargs="+", type=_path, default=[], help="held-out test recordings")
    _add_optimize_options(p)
    p.set_defaults(func=_cmd_optimize)

    p = sub.add_parser("compare", help="optimise several operators (folders with train/ and test/) side by side")
    p.add_argument("operators", nargs="+", type=_path)
    p.add_argument("--team", nargs="?", const="worst", default=None, choices=("worst", "mean"),
                   help="also one base per arm for all the operators together: the best worst (default) or mean "
                        "of each operator's score over their own optimum")
    _add_optimize_options(p)
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("replay", help="the recorded motion replayed on the PSM at a base (and at an optimum)")
    p.add_argument("logs", nargs="*", type=_path, help="recordings (default: sample operator_a, training logs)")
    p.add_argument("--arm", choices=("left", "right", "both"), default="both")
    p.add_argument("--x", type=float, default=None,
                   help="base X [m] (default: the recorded set-up where the recording has one, e.g. a ROS bag; "
                        "else the middle of each arm's range)")
    p.add_argument("--y", type=float, default=None, help="base Y [m] (default: as --x)")
    p.add_argument("--theta-deg", type=float, default=None, help="base yaw Θ [deg] (default: as --x)")
    p.add_argument("--base-z", type=float, default=None,
                   help="RCM height [m] (default: the recorded set-up's, else the result's, or 0.13)")
    p.add_argument("--result", type=_path, default=None,
                   help="a result.json: replay at its recommendation too (the pair's bases where both arms were "
                        "placed together), side by side, with its settings and frame; with a recorded set-up, "
                        "also the move from it to the recommendation")
    _add_log_options(p)
    p.set_defaults(func=_cmd_replay)

    p = sub.add_parser("study", help="many operators × arms × α on a Dask cluster (local by default), resumable")
    p.add_argument("manifest", type=_path, help="study manifest (TOML; see app/study.py, sample_logs/study.toml)")
    p.add_argument("--scheduler", default=None, help="address of a running Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster (default 2)")
    p.add_argument("--out", type=_path, default=_path("study"))
    p.set_defaults(func=_cmd_study)

    p = sub.add_parser("serve", help="the dashboard in a browser (default: the bundled sample operators)")
    p.add_argument("logs", nargs="*", type=_path, help="training recordings; each becomes a selectable recording")
    p.add_argument("--test", nargs="*", type=_path, default=[], help="held-out test recordings, one per training one")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default: this machine only; the dashboard has no authentication)")
    p.add_argument("--port", type=int, default=8080)
    p.add_argument("--study", type=_path, default=None,
                   help="a study folder (baseplace study --out DIR): its operators and their optima")
    p.add_argument("--data", type=_path, default=None, metavar="DIR",
                   help="a folder of recordings (bags, CSV, JIGSAWS) the page may open from this machine's disk, "
                        "with no upload limit; nothing outside it is listed or opened")
    _add_log_options(p)
    p.set_defaults(func=_cmd_serve)
    return ap


def _path(text: str) -> Path:
    return Path(text)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command in _SCORING_COMMANDS:
            from app import scoring

            scoring.compile_in_background()
        args.func(args)
    except (CliError, ValueError, OSError) as exc:
        print(f"baseplace {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"baseplace {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
