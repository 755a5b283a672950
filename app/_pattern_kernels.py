"""The compiled mean-shift of :func:`app.pattern.mean_shift` (numba): a voxel's ≤ 120 samples in
microseconds where the array version spent most of its half millisecond in numpy's per-call
overhead, and without the GIL, so that the two arms' analyses (app.side_by_side) use both cores.

Step for step the algorithm of scikit-learn's ``MeanShift(bandwidth, bin_seeding=True,
min_bin_freq, cluster_all=True)`` as :func:`app.pattern.mean_shift` documents it; no fastmath,
so every sum is taken in the order written (tests/test_pattern.py compares the labels with
scikit-learn's).
"""

from __future__ import annotations

import numba
import numpy as np

_OPTS = dict(cache=True, nogil=True)


@numba.njit(inline="always", **_OPTS)
def _later(c1, p1, c2, p2) -> bool:
    """Whether centre p1 with c1 points sorts after p2 with c2: by points, then coordinates,
    all descending (scikit-learn's order)."""
    if c1 != c2:
        return c1 < c2
    for d in range(p1.shape[0]):
        if p1[d] != p2[d]:
            return p1[d] < p2[d]
    return False


@numba.njit(**_OPTS)
def _seeds(X, bandwidth, min_bin_freq):
    """scikit-learn's bin seeds: the float32 centres of the bins (coordinates rounded in units
    of the bandwidth) holding at least min_bin_freq points, in the order the bins first occur."""
    n, dim = X.shape
    bins = np.empty((n, dim))
    counts = np.zeros(n, dtype=np.int64)
    cell = np.empty(dim)
    n_bins = 0
    for i in range(n):
        for d in range(dim):
            cell[d] = np.round(X[i, d] / bandwidth)
        found = n_bins
        for b in range(n_bins):
            same = True
            for d in range(dim):
                same = same and bins[b, d] == cell[d]
            if same:
                found = b
                break
        if found == n_bins:
            for d in range(dim):
                bins[n_bins, d] = cell[d]
            n_bins += 1
        counts[found] += 1
    bw32 = np.float32(bandwidth)
    seeds = np.empty((n_bins, dim))
    n_seeds = 0
    for b in range(n_bins):
        if counts[b] >= min_bin_freq:
            for d in range(dim):
                seeds[n_seeds, d] = np.float64(np.float32(bins[b, d]) * bw32)
            n_seeds += 1
    return seeds[:n_seeds]


@numba.njit(inline="always", **_OPTS)
def _sq_dist(a, b) -> float:
    out = 0.0
    for d in range(a.shape[0]):
        diff = a[d] - b[d]
        out += diff * diff
    return out


@numba.njit(**_OPTS)
def _climb(X, seeds, bandwidth, max_iter):
    """Each seed (row of seeds, moved in place) climbed to the mean of the points within the
    bandwidth until it moves at most 1e-3 of it; returns each one's intensity (the points
    around it before its last step; 0: none, where it stays)."""
    n, dim = X.shape
    r2, stop = bandwidth * bandwidth, 1e-3 * bandwidth
    intensity = np.zeros(len(seeds), dtype=np.int64)
    new = np.empty(dim)
    for s in range(len(seeds)):
        mean = seeds[s]
        for it in range(max_iter + 1):
            n_in = 0
            for d in range(dim):
                new[d] = 0.0
            for i in range(n):
                if _sq_dist(mean, X[i]) <= r2:
                    n_in += 1
                    for d in range(dim):
                        new[d] += X[i, d]
            intensity[s] = n_in
            if n_in == 0:
                break
            for d in range(dim):
                new[d] /= n_in
            moved = np.sqrt(_sq_dist(new, mean))
            for d in range(dim):
                mean[d] = new[d]
            if moved <= stop or it == max_iter:
                break
    return intensity


@numba.njit(**_OPTS)
def _centres(seeds, intensity, bandwidth):
    """Indices of the climbed seeds kept as centres: those with points, by intensity then
    coordinates (descending; an insertion sort, stable as Python's sorted), each dropped where
    a stronger one lies within the bandwidth (so a centre reached twice counts once)."""
    r2 = bandwidth * bandwidth
    order = np.empty(len(seeds), dtype=np.int64)
    m = 0
    for s in range(len(seeds)):
        if intensity[s] == 0:
            continue
        j = m
        while j > 0 and _later(intensity[order[j - 1]], seeds[order[j - 1]], intensity[s], seeds[s]):
            order[j] = order[j - 1]
            j -= 1
        order[j] = s
        m += 1
    kept = np.empty(m, dtype=np.int64)
    k = 0
    for a in range(m):
        unique = True
        for b in range(k):
            if _sq_dist(seeds[kept[b]], seeds[order[a]]) <= r2:
                unique = False
                break
        if unique:
            kept[k] = order[a]
            k += 1
    return kept[:k]


@numba.njit(**_OPTS)
def mean_shift(X, bandwidth, min_bin_freq, max_iter, labels) -> bool:
    """Labels (n,) of the points X (n, d) into ``labels`` (each point's nearest centre); False
    (labels untouched) where no seed bin holds min_bin_freq points."""
    seeds = _seeds(X, bandwidth, min_bin_freq)
    if len(seeds) == 0:
        return False
    intensity = _climb(X, seeds, bandwidth, max_iter)
    kept = _centres(seeds, intensity, bandwidth)
    for i in range(X.shape[0]):
        best, best_d = 0, np.inf
        for b in range(len(kept)):
            dist = _sq_dist(X[i], seeds[kept[b]])
            if dist < best_d:
                best, best_d = b, dist
        labels[i] = best
    return True
