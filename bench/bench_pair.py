"""Pair search speed: both arms of one sample operator placed together under the default
constraints (1 cm clearance over the whole recording, ports 8 cm apart, the base ranges as
port regions), after the two single-arm optimisations at the default settings (80³ grid).

Run: python bench/bench_pair.py [operator]   (default operator_a; the arms take ~40 s first)
"""

import sys
import time

from app import logs, optimize, pair, pattern
from app.resources import SAMPLE_LOGS
from app.settings import Settings


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "operator_a"
    s = Settings()
    rec = logs.load(SAMPLE_LOGS / name / "train")
    trajs = {arm: rec.arm(arm) for arm in ("left", "right")}
    pats = {arm: pattern.analyze(t.positions, t.rotations, s.workspace) for arm, t in trajs.items()}
    t0 = time.perf_counter()
    results = optimize.optimize_arms({arm: (p, None) for arm, p in pats.items()}, s)
    arms_s = time.perf_counter() - t0
    pair.optimize_pair(results, pats, trajs, s.replace(clearance=None, port_separation=0.0))  # load the kernels
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        res = pair.optimize_pair(results, pats, trajs, s)
        runs.append(time.perf_counter() - t0)
    d = res.to_dict()
    print(f"pair: {name}, both arms, default grid: {min(runs):.2f} s (best of 3; the two single-arm "
          f"optimisations before it {arms_s:.1f} s)")
    print(
        f"  stages: {', '.join(f'{k} {v:.2f} s' for k, v in res.timings_s.items())}; {res.pairs_checked} pairs checked"
    )
    print(f"  {d['message']}")
    c = d["clearance"]
    print(
        f"  ports {d['port_separation_m'] * 100:.1f} cm apart, minimum clearance {c['min_clearance_m'] * 100:.2f} cm, "
        f"score given up {d['score_lost']:.2f} ({d['score_lost_pct']:.2f} %)"
    )


if __name__ == "__main__":
    main()
