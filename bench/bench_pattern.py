"""Working-pattern analysis time for one sample operator (about 19,000 poses per arm): the default
box, then the box grown by a voxel and moved by one, from scratch and reusing the default box's
clusters (``pattern.analyze(reuse=)``: only the voxels that entered are clustered), then 5 mm voxels.

Run: python bench/bench_pattern.py
"""

import time

from app import logs, pattern
from app.pattern import Workspace
from app.resources import SAMPLE_LOGS


def main() -> None:
    t0 = time.perf_counter()
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    print(f"load: {time.perf_counter() - t0:.2f} s ({rec.rows_read} rows)")
    pattern.warm_up()  # the mean-shift kernel compiled or loaded before timing
    for arm in ("left", "right"):
        tr = rec.arm(arm)
        t0 = time.perf_counter()
        wp = pattern.analyze(tr.positions, tr.rotations)
        dt = time.perf_counter() - t0
        print(f"analyze {arm}: {len(tr)} poses in {dt:.2f} s, {len(wp.visited_voxels)} visited voxels, "
              f"{len(wp.rep_visited)} representative poses")
        for label, ws in (("grown by a voxel", Workspace(size=(0.22, 0.1, 0.1))),
                          ("moved by a voxel", Workspace(center=(0.0, 0.02, 0.0)))):
            t0 = time.perf_counter()
            pattern.analyze(tr.positions, tr.rotations, ws)
            t1 = time.perf_counter()
            pattern.analyze(tr.positions, tr.rotations, ws, reuse=wp)
            t2 = time.perf_counter()
            print(f"  box {label}: {t1 - t0:.3f} s from scratch, {t2 - t1:.3f} s reusing the default box's clusters")
        t0 = time.perf_counter()
        fine = pattern.analyze(tr.positions, tr.rotations, Workspace(voxel=0.005))
        print(f"  5 mm voxels: {time.perf_counter() - t0:.2f} s, {len(fine.visited_voxels)} visited voxels")


if __name__ == "__main__":
    main()
