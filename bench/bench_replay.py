"""Replay speed: a 10-minute recording at 30 Hz (18,000 samples) replayed at one base.

Run: python bench/bench_replay.py
"""

import time

import numpy as np

from app import logs, replay
from app.resources import SAMPLE_LOGS
from app.settings import Settings


def main() -> None:
    traj = logs.load(SAMPLE_LOGS / "operator_a" / "train").arm("left")
    n = 18_000
    traj = logs.Trajectory(traj.t[:n], traj.positions[:n], traj.rotations[:n], traj.breaks[traj.breaks < n])
    base = Settings().ranges["left"].center
    replay.replay(traj, base, 0.13)  # load the compiled kernel
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        r = replay.replay(traj, base, 0.13)
        summary = r.summary()
        runs.append(time.perf_counter() - t0)
    print(
        f"replay: {len(r.t)} samples in {min(runs):.3f} s (replay and summary, best of 5; "
        f"median {np.median(runs):.3f} s)"
    )
    print(
        f"  near a limit {summary['near_limit_share']:.1%} of the time, unreachable {summary['unreachable_share']:.1%}"
    )


if __name__ == "__main__":
    main()
