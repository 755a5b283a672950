"""Commands that look at a model or a recording: urdf, instruments, score, analyze, simulate."""

from __future__ import annotations

import json

import numpy as np

from app import dvrk_catalogue, move, pattern_cache, pipeline, robot, scoring, simulate
from app.cli.loading import load_logs, recorded_setup, setup_groups, trajectory_of
from app.cli.options import (
    arms_of,
    frame_options,
    models_from_args,
    warn,
    workspace_of,
)
from app.files import write_atomic
from app.resources import SAMPLE_LOGS
from app.settings import Settings


def cmd_urdf(args) -> None:
    path = robot.write_urdf(args.out) if args.out else robot.write_urdf()
    print(f"wrote {path}")


def cmd_instruments(args) -> None:
    arms, tools = dvrk_catalogue.catalogue()
    print("arms (--arm-type):")
    for key, a in arms.items():
        print(f"  {key:<8} {a.description}: insertion offset {a.insertion_offset} m, yaw {a.yaw[0]:g} … "
              f"{a.yaw[1]:g} rad, pitch {a.pitch[0]:g} … {a.pitch[1]:g} rad, insertion {a.insertion[0]:g} … "
              f"{a.insertion[1]:g} m; takes {' and '.join(map(dvrk_catalogue.family, a.fits))} instruments")
    print("instruments (--instrument, by model number or name):")
    for t in tools:
        if t.refusal():
            print(f"  {t.model}  {t.names[0]:<32} not modelled: {t.refusal().split(': ', 1)[-1]}")
        else:
            print(f"  {t.model}  {t.names[0]:<32} {t.family:<7} roll D {t.roll_d:.4f} m, "
                  f"wrist {t.wrist_a * 1000:.1f} mm, pitch ±{t.pitch[1]:g}, yaw ±{t.yaw[1]:g} rad")


def cmd_score(args) -> None:

    settings = Settings(alpha=args.alpha, weighting=args.weighting, arm_models=models_from_args(args),
                        **({} if args.base_z is None else {"base_z": args.base_z}))
    groups = setup_groups(load_logs(args.logs or [SAMPLE_LOGS / "operator_a" / "train"], args,
                                      frame_options(args)), args)
    for recs in groups:
        if len(groups) > 1:
            print(f"== {recs[0].source}")
        _score(recs, args, settings)


def _score(recs, args, settings) -> None:
    """score's lines for one group of recordings (app.cli.loading.setup_groups)."""
    recorded = recorded_setup(recs)
    settings = pipeline.recorded_settings(settings, recs)
    for arm in arms_of(args):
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
                warn(args, f"{arm} arm: base {name} = {v:g} {unit} is outside the arm's range {lo:g} … {hi:g} {unit}")
        base = np.array([x, y, np.radians(theta_deg)])
        traj = trajectory_of(recs, arm)
        wp = pattern_cache.analyze(traj, workspace_of(args))
        # One base: numpy's path takes milliseconds where a first run after install would wait
        # seconds for the compiled kernel (the two agree to 1e-13, tests/test_scoring.py).
        parts = scoring.score_poses(base, wp.rep_positions, wp.rep_rotations, height, tilt=settings.tilt(arm),
                                    model=settings.arm_model(arm), backend="numpy")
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


def cmd_analyze(args) -> None:


    ws = workspace_of(args)
    recs = load_logs(args.logs, args, frame_options(args))
    for r in recs:
        print(r.summary())
    out = {}
    for arm in arms_of(args):
        traj = trajectory_of(recs, arm)
        wp = pattern_cache.analyze(traj, ws)
        print(f"\n[{arm} arm]\n{wp.summary()}")
        out[arm] = wp.to_dict()
    if args.json:
        write_atomic(args.json, json.dumps({"sources": [r.source for r in recs], "arms": out}, indent=1))
        print(f"\nwrote {args.json}")


def cmd_simulate(args) -> None:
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
