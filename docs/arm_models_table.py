"""The README's table of the sample operators on three arm/instrument models: each arm's exact
optimum (app.optimize.answer_arm: the exact grid, refined exactly; default settings, each arm
alone, no cart error) for the Classic PSM with the Classic large needle driver 400006, the Classic
PSM with the S/Si large needle driver 420006 and the Si PSM with 420006; how far it moves from
the Classic + 400006 optimum, and what that optimum scores on the model (what scoring every lab
as Classic + 400006 gives up).

    python docs/arm_models_table.py [--operators operator_a,operator_b]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from app import logs, optimize, pattern
from app.arm_model import ArmModel
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import Settings

MODELS = (ArmModel.classic(), ArmModel.classic("420006"), ArmModel.si())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--operators", default="operator_a,operator_b,operator_c,operator_d")
    args = ap.parse_args()
    t0 = time.perf_counter()
    print("| operator / arm | model | optimum X, Y [cm], Θ [°] | exact score | moves (from Classic + 400006) | "
          "Classic + 400006's optimum scores |")
    print("|---|---|---|---|---|---|")
    for op in args.operators.split(","):
        rec = logs.load(SAMPLE_LOGS / op / "train")
        for arm in ("left", "right"):
            traj = rec.arm(arm)
            base = Settings(pair=False, robust_radius=0.0, robust_theta_deg=0.0)
            wp = pattern.analyze(traj.positions, traj.rotations, base.workspace, durations=traj.durations())
            first = None
            for m in MODELS:
                s = base.replace(arm_models={arm: m})
                r = optimize.answer_arm(arm, wp, s).refined
                if first is None:
                    first = r
                    moved, lost = "—", "—"
                else:
                    d = np.hypot(r.x - first.x, r.y - first.y) * 100
                    moved = f"{d:.1f} cm, {abs(r.theta_deg - first.theta_deg):.0f}°"
                    at_first = float(Scorer(wp, s, arm)(first.base.to_array()[None])[0])
                    lost = f"{at_first:.1f} ({(at_first - r.exact) / r.exact:+.1%})"
                print(f"| {op.removeprefix('operator_')} {arm} | {m.arm} + {m.instrument} | {r.x * 100:.1f}, "
                      f"{r.y * 100:.1f}, {r.theta_deg:.1f} | {r.exact:.1f} | {moved} | {lost} |", flush=True)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
