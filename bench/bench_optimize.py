"""Time per stage of the whole two-arm optimisation of one sample operator, default settings.

Run: python bench/bench_optimize.py [operator_a]
"""

import sys
import time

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
    for arm in ("left", "right"):
        t0 = time.perf_counter()
        tr, te = train.arm(arm), test.arm(arm)
        wp = pattern.analyze(tr.positions, tr.rotations, settings.workspace)
        wpt = pattern.analyze(te.positions, te.rotations, settings.workspace)
        print(f"{arm}: working patterns (train + test): {time.perf_counter() - t0:.2f} s, "
              f"{len(wp.rep_visited)} representative poses")
        r = optimize.optimize_arm(arm, wp, settings, wpt)
        for stage, dt in r.timings_s.items():
            print(f"{arm}: {stage}: {dt:.2f} s")
        table = ", ".join(f"{k} {v['rmse']:.2f}" for k, v in r.regressors.items())
        print(f"{arm}: held-out RMSE {table}; surrogate optimum exact {r.optimum['exact']:.2f}, "
              f"refined {r.refined['exact']:.2f}, exact grid best {r.grid_exact_best['exact']:.2f}; "
              f"test: optimum {r.random['optimum_exact']:.1f} vs random {r.random['mean']:.1f} ± {r.random['sd']:.1f} "
              f"({r.random['improvement_pct']:+.1f} %)")
    print(f"total, two arms: {time.perf_counter() - t_all:.1f} s")


if __name__ == "__main__":
    main()
