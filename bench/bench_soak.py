"""The dashboard's state under a long session: memory after many view changes and optimisations.

In-process, no browser: a Session of the four sample operators, 200 live views (α, bases,
Θ slices, workspace and voxel changes, the recording switched every 25), the clearance of
each view, and 8 optimisations ("quick" budget) over the recordings in turn. The resident set
size (RSS) is read from /proc/self/status. Prints

    rss: start N MB, after M MB, growth over the last half K MB (peak P MB)

then what the session's caches hold against their budget (BASEPLACE_CACHE_MB), and whether
the peak stays under the README's ceiling and the late growth within 50 MB.

Run: python bench/bench_soak.py [--views 200] [--optimisations 8]
"""

import argparse
import dataclasses
import gc

import numpy as np

from app.dashboard import cache, state, views

CEILING_MB = 1536  # README "Memory"
GROWTH_MB = 50


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status (Linux only)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--views", type=int, default=200)
    ap.add_argument("--optimisations", type=int, default=8)
    args = ap.parse_args()
    session = state.Session()
    names = session.names()
    rng = np.random.default_rng(0)
    start = rss_mb()
    peak, half = start, None
    every = max(1, args.views // max(1, args.optimisations))
    quick = next(iter(views.BUDGETS))
    n_opt = 0
    for k in range(args.views):
        view = state.default_view(session, names[(k // 25) % len(names)])
        bases = {arm: (x + rng.uniform(-0.02, 0.02), y + rng.uniform(-0.02, 0.02), t)
                 for arm, (x, y, t) in view.bases.items()}
        view = dataclasses.replace(view, alpha=float(rng.choice([0.1, 0.3, 0.5, 0.7, 0.9])), bases=bases,
                                   workspace_size=(0.2, 0.1, 0.1) if k % 7 else (0.24, 0.12, 0.1),
                                   voxel=0.01 if k % 11 else 0.0075)
        res = session.compute_view(view, lambda: False, lambda s, f: None)
        session.compute_pair((res, None), lambda: False, lambda s, f: None)
        if k % every == every - 1 and n_opt < args.optimisations:
            session.compute_optimum((view, quick), lambda: False, lambda label, f: None)
            n_opt += 1
        gc.collect()
        now = rss_mb()
        peak = max(peak, now)
        if k == args.views // 2:
            half = now
        if k % 25 == 24:
            print(f"  after {k + 1} views, {n_opt} optimisations: {now:.0f} MB", flush=True)
    after = rss_mb()
    print(f"rss: start {start:.0f} MB, after {after:.0f} MB, growth over the last half {after - half:.0f} MB "
          f"(peak {peak:.0f} MB)")
    held = session.cache_bytes()
    print(f"caches: {sum(held.values()) / 2**20:.0f} MB of {cache.CACHE_BYTES / 2**20:.0f} MB ("
          + ", ".join(f"{k} {v / 2**20:.1f}" for k, v in held.items()) + ")")
    print(f"ceiling {CEILING_MB} MB: peak {'under' if peak < CEILING_MB else 'OVER'} it; growth over the last half "
          f"{'within' if after - half <= GROWTH_MB else 'OVER'} {GROWTH_MB} MB")


if __name__ == "__main__":
    main()
