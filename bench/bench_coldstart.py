"""First run after install: ``baseplace score`` and the numba kernels with empty caches, then warm.

Each measurement runs in a child process with ``NUMBA_CACHE_DIR`` and ``BASEPLACE_CACHE_DIR``
(the working patterns, app.pattern_cache) set to new empty folders, as on a fresh install.
Prints:

    baseplace score, cold: N s   (a fresh install's first run on the sample logs, wall clock:
                                  every import, compile and analysis it does)
    baseplace score, warm: N s, N s (the second and third runs, the caches the first one wrote)
    cold first score: N s        (import + the first score_bases call, compile included)
    cold all kernels: N s        (every kernel of app._score_kernels and app._clearance_kernels compiled, one call each)
    warm score_bases: N M evaluations/s

Run: python bench/bench_coldstart.py
"""

import os
import subprocess
import sys
import tempfile
import time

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
scoring.wait_for_kernels(kernels=scoring.KERNEL_SETS)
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


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCORE = [sys.executable, "-m", "app.cli", "score", "--x", "-0.02", "--y", "0.03", "--theta-deg", "-30"]


def run_child() -> dict[str, str]:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True,
                             cwd=ROOT)
    lines = dict(line.split(": ", 1) for line in out.stdout.splitlines() if ": " in line)
    return lines


def score_runs(n: int = 3) -> list[float]:
    """Wall seconds of n ``baseplace score`` runs in a row from empty caches, from outside the checkout."""
    times = []
    with tempfile.TemporaryDirectory() as numba_cache, tempfile.TemporaryDirectory() as cache, \
            tempfile.TemporaryDirectory() as cwd:
        env = dict(os.environ, NUMBA_CACHE_DIR=numba_cache, BASEPLACE_CACHE_DIR=cache,
                   PYTHONPATH=os.pathsep.join(filter(None, [ROOT, os.environ.get("PYTHONPATH")])))
        for _ in range(n):
            t0 = time.perf_counter()
            subprocess.run(SCORE, env=env, cwd=cwd, capture_output=True, check=True)
            times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    cold, *warm = score_runs()
    print(f"baseplace score, cold: {cold:.2f} s")
    print(f"baseplace score, warm: {', '.join(f'{t:.2f} s' for t in warm)}")
    lines = run_child()
    first = lines["first score_bases"]
    print(f"cold first score: {first.split(' s')[0]} s  ({first})")
    print(f"cold all kernels: {lines['all kernels']}")
    print(f"warm score_bases: {lines['warm']}")


if __name__ == "__main__":
    main()
