"""replay: the recorded motion on the PSM at a base, and at a result's recommendation."""

from __future__ import annotations

import numpy as np

from app import move, pipeline, recommendation, replay
from app.cli.loading import load_logs, recorded_setup, setup_groups, trajectory_of
from app.cli.options import CliError, arms_of, frame_options, models_from_args
from app.cli.progress import wait_for_kernels
from app.files import read_json
from app.resources import SAMPLE_LOGS
from app.settings import Settings


def cmd_replay(args) -> None:

    result = None
    if args.result:
        result = read_json(args.result, "the result")
        if not isinstance(result, dict) or "arms" not in result:
            raise CliError(f"{args.result}: not a baseplace result.json (no 'arms')")
    settings = Settings.load(args.result) if args.result else Settings()
    if args.base_z is not None:
        settings = settings.replace(base_z=args.base_z)
    if models_from_args(args):  # the command line wins, arm by arm
        settings = settings.replace(arm_models={**settings.arm_models, **models_from_args(args)})
    options = frame_options(args)
    if not any(options[k] is not None for k in ("frame", "rotate", "transform")):
        options.update({k: v for k, v in settings.frame_options().items() if k != "tool_point"})
    groups = setup_groups(load_logs(args.logs or [SAMPLE_LOGS / "operator_a" / "train"], args, options,
                                      models=settings.arm_models), args)
    recommended = recommendation.from_result(result) if result is not None else {}
    wait_for_kernels(args)
    for recs in groups:
        if len(groups) > 1:
            print(f"== {recs[0].source}")
        _replay_group(recs, args, settings, recommended)


def _replay_group(recs, args, settings, recommended) -> None:
    """replay's lines for one group of recordings (app.cli.loading.setup_groups)."""
    recorded = recorded_setup(recs)
    settings = pipeline.recorded_settings(settings, recs)
    given = (args.x, args.y, args.theta_deg)
    by_default = given == (None, None, None)
    for arm in arms_of(args):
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
    moves = move.setup_moves(recorded, {a: b for a, b in recommended.items() if a in arms_of(args)},
                             settings.base_z) if by_default else {}
    if moves:
        print("your recorded set-up → the recommendation:")
        for line in move.move_lines(moves):
            print(f"  {line}")


def _replay(recs, arm, settings, base):
    return replay.replay(trajectory_of(recs, arm), base, settings.base_z,
                         min_shaft_distance=settings.min_shaft_distance, tilt=settings.tilt(arm),
                         model=settings.arm_model(arm))
