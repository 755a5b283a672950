"""Working-pattern analysis time for one sample operator (about 19,000 poses per arm).

Run: python bench/bench_pattern.py
"""

import time

from app import logs, pattern
from app.resources import SAMPLE_LOGS


def main() -> None:
    t0 = time.perf_counter()
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    print(f"load: {time.perf_counter() - t0:.2f} s ({rec.rows_read} rows)")
    for arm in ("left", "right"):
        tr = rec.arm(arm)
        t0 = time.perf_counter()
        wp = pattern.analyze(tr.positions, tr.rotations)
        dt = time.perf_counter() - t0
        print(f"analyze {arm}: {len(tr)} poses in {dt:.2f} s, {len(wp.visited_voxels)} visited voxels, "
              f"{len(wp.rep_visited)} representative poses")


if __name__ == "__main__":
    main()
