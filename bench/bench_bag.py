"""Reading a dVRK ROS bag: a 10-minute two-arm recording at 100 Hz with every topic the reader
uses (measured_cp, local/measured_cp, measured_js and the set-up joints' RCM, per arm).

The motion is the sample operator_a's training motion, laid end to end to 10 minutes and
replayed at 100 Hz from a fixed set-up. Writing is not timed; reading (logs.load: the bag
read, the frame fixed, the recording placed) is. Prints

    bag: N messages in T s (R messages/s)

Run: python bench/bench_bag.py [--storage mcap|sqlite3] [--minutes 10]
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from app import logs
from app.logs import bagwrite
from app.logs.recording import Trajectory
from app.resources import SAMPLE_LOGS

RATE_HZ = 100.0
PLACEMENTS = {"left": (-0.02, 0.03, np.radians(-30.0), 0.13), "right": (-0.02, -0.03, np.radians(210.0), 0.13)}


def motion(minutes: float) -> dict:
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    n = int(minutes * 60 * RATE_HZ)
    out = {}
    for arm, t in rec.arms.items():
        idx = np.arange(n) % len(t)
        out[arm] = Trajectory(np.arange(n) / RATE_HZ, t.positions[idx], t.rotations[idx])
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    ap.add_argument("--minutes", type=float, default=10.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bag"
        t0 = time.perf_counter()
        written = bagwrite.write(path, motion(args.minutes), PLACEMENTS, storage=args.storage)
        n = 4 * sum(len(t) for _, t in written.values())
        size = sum(f.stat().st_size for f in path.iterdir()) / 2**20
        print(f"written: {n} messages, {size:.0f} MB, in {time.perf_counter() - t0:.1f} s ({args.storage})")
        t0 = time.perf_counter()
        rec = logs.load(path)
        dt = time.perf_counter() - t0
        assert rec.frame == "exact" and sum(len(a) for a in rec.arms.values()) * 4 == n
        print(f"bag: {n} messages in {dt:.1f} s ({n / dt:,.0f} messages/s)")


if __name__ == "__main__":
    main()
