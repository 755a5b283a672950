"""First run after install: compiling the numba kernels with an empty cache, then warm speed.

Each measurement runs in a child process with ``NUMBA_CACHE_DIR`` set to a new empty folder,
as on a fresh install. Prints:

    cold first score: N s        (import + the first score_bases call, compile included)
    cold all kernels: N s        (every kernel of app._score_kernels and app._clearance_kernels compiled, one call each)
    warm score_bases: N M evaluations/s

Run: python bench/bench_coldstart.py
"""

import os
import subprocess
import sys
import tempfile

CHILD = r"""
import time
t0 = time.perf_counter()
import numpy as np
from app import scoring, _score_kernels
from app.kinematics import fk
import sys
sys.path.insert(0, "bench")
from bench_scoring import scene
bases, p, R, v = scene(300, 8)
t1 = time.perf_counter()
scoring.score_bases(bases, p, R, v, 0.5, 0.15)
t2 = time.perf_counter()
print(f"first score_bases: {t2 - t0:.2f} s (of which compiling/loading the kernel {t2 - t1:.2f} s)")
scoring.score_poses(bases[0], p, R, 0.15)
t3 = time.perf_counter()
print(f"first score_poses after it: {t3 - t2:.2f} s")
scoring.wait_for_kernels()
t4 = time.perf_counter()
print(f"all kernels: {t4 - t0:.2f} s")
bases, p, R, v = scene(300, 100_000)
best = 0.0
for _ in range(3):
    t = time.perf_counter()
    scoring.score_bases(bases, p, R, v, 0.5, 0.15)
    best = max(best, len(bases) * len(p) / (time.perf_counter() - t))
print(f"warm: {best / 1e6:.1f} M evaluations/s")
"""


def run_child() -> dict[str, str]:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True,
                             cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    lines = dict(line.split(": ", 1) for line in out.stdout.splitlines() if ": " in line)
    return lines


def main() -> None:
    lines = run_child()
    first = lines["first score_bases"]
    print(f"cold first score: {first.split(' s')[0]} s  ({first})")
    print(f"cold all kernels: {lines['all kernels']}")
    print(f"warm score_bases: {lines['warm']}")


if __name__ == "__main__":
    main()
