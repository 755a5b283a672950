"""The whole two-arm optimisation of one sample operator with default settings: time per
stage, accuracy, and a check of the exact search against the whole exact grid.

The arms run at the same time (optimize.optimize_arms), so per-arm stage times overlap; the
total is the wall time of both. Run: python bench/bench_optimize.py [operator_a]
"""

import sys
import time

import numpy as np

from app import logs, optimize, pattern
from app.resources import SAMPLE_LOGS
from app.settings import Settings


def main() -> None:
    op = sys.argv[1] if len(sys.argv) > 1 else "operator_a"
    settings = Settings()
    t_all = time.perf_counter()
    t0 = time.perf_counter()
    train = logs.load(SAMPLE_LOGS / op / "train")
    test = logs.load(SAMPLE_LOGS / op / "test", frame_of=train)
    print(f"load logs: {time.perf_counter() - t0:.2f} s")
    patterns = {}
    for arm in ("left", "right"):
        t0 = time.perf_counter()
        tr, te = train.arm(arm), test.arm(arm)
        patterns[arm] = (pattern.analyze(tr.positions, tr.rotations, settings.workspace),
                         pattern.analyze(te.positions, te.rotations, settings.workspace))
        print(f"{arm}: working patterns (train + test): {time.perf_counter() - t0:.2f} s, "
              f"{len(patterns[arm][0].rep_visited)} representative poses")
    t0 = time.perf_counter()
    results = optimize.optimize_arms(patterns, settings)
    print(f"optimize_arms, both arms at once: {time.perf_counter() - t0:.1f} s")
    total = time.perf_counter() - t_all
    for arm, r in results.items():
        for stage, dt in r.timings_s.items():
            print(f"{arm}: {stage}: {dt:.2f} s")
        table = ", ".join(f"{k} {v['rmse']:.2f}" for k, v in r.regressors.items())
        print(f"{arm}: held-out RMSE {table}; surrogate optimum exact {r.optimum['exact']:.2f}, "
              f"refined {r.refined['exact']:.2f}, exact grid best {r.grid_exact_best['exact']:.2f} "
              f"({r.grid_exact_best['checked']} bases scored exactly); test: optimum {r.random['optimum_exact']:.1f} "
              f"vs random {r.random['mean']:.1f} ± {r.random['sd']:.1f} ({r.random['improvement_pct']:+.1f} %)")
    print(f"total, two arms: {total:.1f} s")
    # Not timed: the whole exact grid, to check that the candidates held its optimum at every α.
    for arm, r in results.items():
        grid = optimize.grid_bases(settings.ranges[arm], settings.grid)
        full = optimize.Scorer(patterns[arm][0], settings).parts(grid)
        gaps = [full[:, 0].__add__(a * full[:, 1]).max() - r.grid_optimum(a)["exact"] for a in (0.0, 0.25, 0.5, 0.75, 1.0)]
        print(f"check {arm}: whole exact grid ({len(grid)} bases) best minus the candidates' best at "
              f"α = 0, 0.25, 0.5, 0.75, 1: {', '.join(f'{g:.3f}' for g in gaps)}; refined minus whole-grid best "
              f"at α = {settings.alpha}: {r.refined['exact'] - (full[:, 0] + settings.alpha * full[:, 1]).max():+.3f}")
    np.set_printoptions()


if __name__ == "__main__":
    main()
