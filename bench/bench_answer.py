"""The answer (optimize.answer_arm: an exact coarse grid, refined exactly) against the whole
exact grid³ of the default settings (80³ = 512,000 bases), on every sample operator and arm,
at α = 0, 0.25, 0.5, 0.75, 1.

For each α: the answer computed at that α, and the exact optimum the answer computed at the
default α holds for that α (``grid_optimum``: what the dashboard's ghosts show when the α
slider moves). Prints the gaps (whole grid best minus the answer; ≤ 0.1 passes, negative:
the refinement beat the grid) and the answer's time per arm.

Run: python bench/bench_answer.py [operator_a ...]
"""

import sys
import time

import numpy as np

from app import logs, optimize, pattern
from app.grid import grid_bases
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import Settings
from app.simulate import SAMPLE_OPERATORS

ALPHAS = (0.0, 0.25, 0.5, 0.75, 1.0)
TOLERANCE = 0.1


def main() -> None:
    ops = sys.argv[1:] or [op.name for op in SAMPLE_OPERATORS]
    settings = Settings()
    worst, seconds = -np.inf, []
    for op in ops:
        train = logs.load(SAMPLE_LOGS / op / "train")
        for arm in ("left", "right"):
            tr = train.arm(arm)
            wp = pattern.analyze(tr.positions, tr.rotations, settings.workspace)
            grid = grid_bases(settings.ranges[arm], settings.grid)
            full = Scorer(wp, settings).parts(grid)
            t0 = time.perf_counter()
            default = optimize.answer_arm(arm, wp, settings)
            seconds.append(time.perf_counter() - t0)
            gaps, followed = [], []
            for a in ALPHAS:
                best = float((full[:, 0] + a * full[:, 1]).max())
                at = default if a == settings.alpha else optimize.answer_arm(arm, wp, settings.replace(alpha=a))
                gaps.append(best - at.refined.exact)
                followed.append(best - default.grid_optimum(a).exact)
            worst = max(worst, *gaps, *followed)
            print(f"{op} {arm}: {len(wp.rep_positions)} poses, answer {seconds[-1]:.2f} s; whole grid best minus "
                  f"the answer at α = {', '.join(map(str, ALPHAS))}: {', '.join(f'{g:+.3f}' for g in gaps)}; "
                  f"minus the default answer's optimum at that α: {', '.join(f'{g:+.3f}' for g in followed)}")
    print(f"answer per arm: {np.mean(seconds):.2f} s mean, {max(seconds):.2f} s max")
    print(f"largest gap: {worst:+.3f} ({'within' if worst <= TOLERANCE else 'NOT within'} {TOLERANCE} of score)")


if __name__ == "__main__":
    main()
