"""Scoring throughput: the numba kernel against the batched numpy reference, same process.

One evaluation = IK + Jacobian + both scores for one pose at one base.
Run: python bench/bench_scoring.py [--poses 300] [--grid-bases 512000]
"""

import argparse
import resource
import time
import tracemalloc

import numpy as np

from app import kinematics as kin
from app import scoring
from app.arm_model import ArmModel

CLASSIC = ArmModel.classic()


def scene(n_poses: int, n_bases: int, seed: int = 0):
    """Poses a nominal base reaches (about 60 % reachable across the bases), bases around it."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(CLASSIC.q_min, CLASSIC.q_max, size=(n_poses, 6))
    q[:, 2] = rng.uniform(0.07, 0.2, n_poses)
    T_world_base = np.eye(4)
    T_world_base[:3, 3] = [0.0, 0.0, 0.15]
    T = T_world_base @ kin.fk(q)
    bases = np.column_stack([
        rng.uniform(-0.08, 0.08, n_bases), rng.uniform(-0.08, 0.08, n_bases), rng.uniform(-0.5, 0.5, n_bases)
    ])
    return bases, T[:, :3, 3], T[:, :3, :3], rng.random(n_poses) < 0.6


def rate(backend: str, bases, p, R, v, dtype=np.float64) -> tuple[float, np.ndarray]:
    t0 = time.perf_counter()
    s = scoring.score_bases(bases, p, R, v, 0.5, 0.15, backend=backend, dtype=dtype)
    return len(bases) * len(p) / (time.perf_counter() - t0), s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=300)
    ap.add_argument("--grid-bases", type=int, default=512_000)
    args = ap.parse_args()

    bases, p, R, v = scene(args.poses, 100_000)
    print(f"scene: {args.poses} poses, backend numba available: {scoring.HAVE_NUMBA}")
    scoring.score_bases(bases[:8], p, R, v, 0.5, 0.15)  # compile / load the kernel cache
    fast, s_fast = rate("auto", bases, p, R, v)
    slow, s_slow = rate("numpy", bases[:4_000], p, R, v)
    reach = scoring.score_poses(bases[0], p, R, 0.15).reachable.mean()
    print(f"reachable at the first base: {reach:.0%}")
    print(f"score_bases: {fast / 1e6:.1f} M evaluations/s")
    print(f"numpy reference (4x4 DH products, np.linalg eigenvalues): {slow / 1e6:.2f} M evaluations/s")
    print(f"ratio: {fast / slow:.1f}x")
    print(f"max |difference| on shared bases: {np.abs(s_fast[:4_000] - s_slow).max():.2e}")
    scoring.score_bases(bases[:8], p, R, v, 0.5, 0.15, dtype=np.float32)
    screen, s_screen = max((rate("auto", bases, p, R, v, np.float32) for _ in range(2)), key=lambda r: r[0])
    fast = max(fast, rate("auto", bases, p, R, v)[0])  # the same process, alternated
    print(f"score_bases in float32 (the screens): {screen / 1e6:.1f} M evaluations/s ({screen / fast:.2f}x float64's "
          f"{fast / 1e6:.1f} M/s), max |difference| {np.abs(s_screen - s_fast).max():.2e}")

    grid, p, R, v = scene(args.poses, args.grid_bases, seed=1)
    tracemalloc.start()
    t0 = time.perf_counter()
    scoring.score_bases(grid, p, R, v, 0.5, 0.15)
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    print(f"{args.grid_bases} bases x {args.poses} poses: {dt:.2f} s wall, peak traced memory {peak / 2**20:.0f} MiB, "
          f"process peak RSS so far {rss:.0f} MiB")

    tracemalloc.start()
    scoring.score_bases(grid[:20_000], *scene(500, 1, seed=2)[1:], 0.5, 0.15, backend="numpy")
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    print(
        f"numpy backend, 20000 bases x 500 poses: peak traced memory {peak / 2**20:.0f} MiB (chunked, independent of M)"
    )


if __name__ == "__main__":
    main()
