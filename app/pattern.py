"""Working-pattern analysis (paper §III-A; docs/api.md: "app.pattern").

Voxelise the workspace box, count visits per voxel, and cluster the tool orientations of
each visited voxel with mean-shift (bandwidth by silhouette score). Each cluster's mean
rotation at its voxel centre is one representative pose; unvisited voxels get the arm's
global representative orientations. The flattened ``rep_*`` arrays feed
:func:`app.scoring.score_bases`.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from app import _pattern_kernels
from app.validation import validate_poses
from app.workspace import MAX_VOXELS, WEIGHTINGS, Workspace  # noqa: F401 (app.pattern.Workspace, as before)

DEFAULT_BANDWIDTHS = (0.2, 0.35, 0.6)  # rad, in the local rotation-vector chart
MIN_SILHOUETTE = 0.25  # below this, several clusters are not better than one
MIN_CLUSTER_FRACTION = 0.05  # smaller clusters are folded into their nearest neighbour
MAX_CLUSTER_SAMPLES = 120  # per voxel; the rest are assigned to the nearest cluster
MAX_GLOBAL_SAMPLES = 600
MIN_BIN_FREQ = 3  # a mean-shift seed bin needs this many samples: lone samples seed nothing


@dataclass
class VoxelClusters:
    """Orientation clusters of one visited voxel: rotations (k, 3, 3), sizes (k,)."""

    voxel: int
    rotations: np.ndarray
    sizes: np.ndarray
    bandwidth: float | None  # None: one cluster by default (too few samples or no structure)


@dataclass
class WorkingPattern:
    workspace: Workspace
    voxel_centers: np.ndarray  # (V, 3)
    visit_counts: np.ndarray  # (V,)
    n_samples: int
    n_outside: int
    clusters: list[VoxelClusters]  # one per visited voxel, in voxel order
    global_rotations: np.ndarray  # (G, 3, 3)
    global_sizes: np.ndarray  # (G,)
    rep_positions: np.ndarray  # (N, 3)
    rep_rotations: np.ndarray  # (N, 3, 3)
    rep_visited: np.ndarray  # (N,) bool
    rep_voxel: np.ndarray  # (N,) int
    rep_count: np.ndarray  # (N,) int, samples in the cluster; 0 for unvisited voxels
    rep_time: np.ndarray  # (N,) [s] recording time in the cluster's voxel, shared by cluster size; 0 unvisited
    # What the clusters were computed from (the samples, the bandwidths, the seed, the voxel size):
    # analyze(reuse=) takes them from a pattern with the same.
    clusters_of: str = ""

    def weights(self, weighting: str = "voxel") -> np.ndarray:
        """(N,) weight of each representative pose in its part of the score.

        "voxel" (the paper): every pose counts 1. "time": a visited pose counts its share of
        the recording's time (:attr:`rep_time`), scaled so that the visited poses' weights
        still sum to their number, which keeps S_visited on the paper's scale and α's
        meaning; unvisited poses count 1 either way (they hold no time).
        """
        w = np.ones(len(self.rep_visited))
        if weighting == "time":
            total = self.rep_time[self.rep_visited].sum()
            if total > 0:
                w[self.rep_visited] = self.rep_visited.sum() * self.rep_time[self.rep_visited] / total
        elif weighting != "voxel":
            raise ValueError(f"weighting must be one of {', '.join(WEIGHTINGS)}, got {weighting!r}")
        return w

    @property
    def visited_voxels(self) -> np.ndarray:
        return np.flatnonzero(self.visit_counts)

    def top_voxels(self, k: int = 5) -> list[tuple[int, int]]:
        order = np.argsort(-self.visit_counts, kind="stable")[:k]
        return [(int(i), int(self.visit_counts[i])) for i in order if self.visit_counts[i] > 0]

    def summary(self) -> str:
        n_vis = len(self.visited_voxels)
        n_clusters = sum(len(c.sizes) for c in self.clusters)
        lines = [
            f"samples: {self.n_samples}, in box: {self.n_samples - self.n_outside}, outside: {self.n_outside}",
            f"voxels: {self.workspace.n_voxels} ({'×'.join(map(str, self.workspace.shape))} of "
            f"{self.workspace.voxel * 100:.1f} cm, the box centred at "
            f"({', '.join(f'{v * 100:.1f}' for v in self.workspace.box_center)}) cm), visited: {n_vis}",
            f"orientation clusters in visited voxels: {n_clusters}; global orientations: {len(self.global_sizes)}",
            f"representative poses: {len(self.rep_visited)} ({int(self.rep_visited.sum())} visited)",
            "top voxels by visits: " + ", ".join(f"#{i}: {n}" for i, n in self.top_voxels()),
        ]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        def rv(R):
            return Rotation.from_matrix(R).as_rotvec().round(6).tolist()

        voxel_time = np.bincount(self.rep_voxel, weights=self.rep_time, minlength=len(self.visit_counts))
        return {
            "workspace": self.workspace.to_dict(),
            "n_samples": self.n_samples,
            "n_outside": self.n_outside,
            "visit_counts": self.visit_counts.tolist(),
            "voxels": [
                {
                    "id": c.voxel,
                    "center": self.voxel_centers[c.voxel].round(6).tolist(),
                    "visits": int(self.visit_counts[c.voxel]),
                    "time_s": round(float(voxel_time[c.voxel]), 6),
                    "bandwidth": c.bandwidth,
                    "clusters": [{"rotvec": r, "size": int(n)} for r, n in zip(rv(c.rotations), c.sizes)],
                }
                for c in self.clusters
            ],
            "global_orientations": [
                {"rotvec": r, "size": int(n)} for r, n in zip(rv(self.global_rotations), self.global_sizes)
            ],
        }


def cluster_orientations(
    rotations: np.ndarray,
    bandwidths=DEFAULT_BANDWIDTHS,
    max_samples: int = MAX_CLUSTER_SAMPLES,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, float | None]:
    """Mean-shift clusters of rotations (n, 3, 3), or a scipy Rotation of n, → (means (k, 3, 3),
    sizes (k,), bandwidth).

    Rotation vectors wrap at |ω| = π, so the rotations are first expressed relative to
    their mean (a chart where the data sits near the origin). The bandwidth with the best
    silhouette score wins; with fewer than 3 samples, or no candidate reaching
    ``MIN_SILHOUETTE``, the result is one cluster. Cluster means are proper rotation
    means (scipy's quaternion mean), not averaged vectors. Deterministic for a given seed.
    """
    rots = rotations if isinstance(rotations, Rotation) else Rotation.from_matrix(rotations)
    n = len(rots)
    center = rots.mean()
    if n < 3:
        return center.as_matrix()[None], np.array([n]), None
    local = (center.inv() * rots).as_rotvec()
    rng = np.random.default_rng(seed)
    fit_idx = np.sort(rng.choice(n, max_samples, replace=False)) if n > max_samples else np.arange(n)
    X = local[fit_idx]
    D = distances(X)  # one distance matrix serves every bandwidth's silhouette
    best = None
    for bw in bandwidths:
        labels = mean_shift(X, bw)
        if labels is None:  # no seed bin reached MIN_BIN_FREQ: no structure at this bandwidth
            continue
        k = len(np.unique(labels))
        if k < 2 or k >= len(X):
            continue
        score = silhouette(D, labels)
        if score >= MIN_SILHOUETTE and (best is None or score > best[0]):
            best = (score, bw, labels)
    if best is None:
        return center.as_matrix()[None], np.array([n]), None
    _, bw, labels = best
    centroids = np.stack([X[labels == k].mean(axis=0) for k in np.unique(labels)])
    # Fold small clusters into their nearest neighbour, then assign every sample.
    sizes = np.bincount(_nearest(X, centroids), minlength=len(centroids))
    big = sizes >= max(2, MIN_CLUSTER_FRACTION * len(X))
    if big.sum() < 2:
        return center.as_matrix()[None], np.array([n]), None
    centroids = centroids[big]
    assign = _nearest(local, centroids)
    means, counts = [], []
    for k in range(len(centroids)):
        members = rots[np.flatnonzero(assign == k)]
        if len(members):
            means.append(members.mean().as_matrix())
            counts.append(len(members))
    order = np.argsort(-np.array(counts), kind="stable")
    return np.stack(means)[order], np.array(counts)[order], float(bw)


def mean_shift(X: np.ndarray, bandwidth: float, min_bin_freq: int = MIN_BIN_FREQ, max_iter: int = 300):
    """Flat-kernel mean-shift labels (n,) of the points X (n, d), or None without seeds.

    The algorithm of scikit-learn's ``MeanShift(bandwidth, bin_seeding=True,
    min_bin_freq, cluster_all=True)``, step for step (seeds at the centres of bins holding
    at least ``min_bin_freq`` points, each climbed until it moves less than 1e-3 of the
    bandwidth, near-duplicate centres dropped in order of how many points they hold, each
    point labelled with its nearest centre), compiled (:mod:`app._pattern_kernels`) instead of
    a neighbour-tree query per seed and step: the same clusters, hundreds of times faster on a
    voxel's ≤ 120 samples. ``tests/test_pattern.py`` compares both.
    """
    X = np.ascontiguousarray(X, dtype=np.float64)
    labels = np.zeros(len(X), dtype=np.int64)
    if not _pattern_kernels.mean_shift(X, float(bandwidth), int(min_bin_freq), int(max_iter), labels):
        return None
    return labels


def warm_up() -> None:
    """Compile (or load from numba's cache) the mean-shift kernel ahead of the first analysis, on
    input of the types :func:`mean_shift` passes (the dashboard starts it beside reading the logs)."""
    mean_shift(np.zeros((3, 3)), DEFAULT_BANDWIDTHS[0])


def distances(X: np.ndarray) -> np.ndarray:
    """(n, n) Euclidean distances between the rows of X (n, d): differences, not the
    |x|² + |y|² − 2x·y expansion, so a point's distance to itself is exactly 0."""
    return np.sqrt(((X[:, None, :] - X[None]) ** 2).sum(axis=2))


def silhouette(D: np.ndarray, labels: np.ndarray) -> float:
    """Mean silhouette coefficient from a distance matrix D (n, n) (scikit-learn's
    ``silhouette_score`` on the points D came from): (b − a) / max(a, b) per sample, 0 for
    a sample alone in its cluster."""
    labels = np.asarray(labels)
    k = int(labels.max()) + 1
    onehot = np.zeros((len(labels), k))
    onehot[np.arange(len(labels)), labels] = 1.0
    sizes = onehot.sum(axis=0)
    sums = D @ onehot  # (n, k): distance of each sample to all of each cluster
    own = sizes[labels]
    a = sums[np.arange(len(labels)), labels] / np.maximum(own - 1, 1)
    mean_to = sums / sizes
    mean_to[np.arange(len(labels)), labels] = np.inf
    b = mean_to.min(axis=1)
    s = np.where(own > 1, (b - a) / np.maximum(a, b), 0.0)
    return float(np.mean(np.nan_to_num(s)))


def _nearest(X: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    return np.argmin(((X[:, None, :] - centroids[None]) ** 2).sum(axis=2), axis=1)


def analyze(
    positions,
    rotations,
    workspace: Workspace | None = None,
    *,
    durations=None,
    bandwidths=DEFAULT_BANDWIDTHS,
    seed: int = 0,
    reuse: WorkingPattern | None = None,
) -> WorkingPattern:
    """Working pattern of one arm's tool poses: positions (n, 3) [m], rotations (n, 3, 3).

    durations (n,) [s]: the time each sample stands for (``Trajectory.durations()``), which
    gives ``rep_time``; without it every sample counts one second.
    reuse: an earlier pattern, in any box: where it was analysed from the same samples,
    bandwidths, seed and voxel size (``clusters_of``), the clusters of the voxels it shares with
    this box, and the global orientations, are its own (a voxel's clusters depend on its samples
    and its lattice seed alone: :meth:`Workspace.voxel_seeds`); only the other voxels are clustered.
    """
    workspace = workspace or Workspace()
    positions, rotations = validate_poses(positions, rotations, name="recorded poses")
    if len(positions) == 0:
        raise ValueError("recorded poses: no samples to analyse")
    if durations is None:
        durations = np.ones(len(positions))
    durations = np.asarray(durations, dtype=float)
    if durations.shape != (len(positions),) or not np.all(np.isfinite(durations)) or np.any(durations < 0):
        raise ValueError(f"recorded poses: durations must be {len(positions)} finite times ≥ 0 [s]")
    ids = workspace.voxel_ids(positions)
    inside = ids >= 0
    counts = np.bincount(ids[inside], minlength=workspace.n_voxels)
    voxel_time = np.bincount(ids[inside], weights=durations[inside], minlength=workspace.n_voxels)
    centers = workspace.voxel_centers()
    clusters_of = _clusters_of(positions, rotations, bandwidths, seed, workspace.voxel)
    if reuse is not None and reuse.clusters_of != clusters_of:
        reuse = None
    with warnings.catch_warnings():  # scipy warns on nearly antipodal quaternion means only
        warnings.simplefilter("ignore", UserWarning)
        if reuse is not None:
            g_rot, g_sizes = reuse.global_rotations, reuse.global_sizes
        else:
            g_rot, g_sizes = _global_orientations(rotations, bandwidths, seed)
        clusters = _voxel_clusters(workspace, ids, rotations, bandwidths, seed, reuse)

    # Representatives voxel by voxel (x fastest): a visited voxel's clusters, else the global
    # orientations; built as whole arrays, the loop only over the visited voxels.
    per_voxel = np.full(workspace.n_voxels, len(g_rot))
    per_voxel[[c.voxel for c in clusters]] = [len(c.sizes) for c in clusters]
    starts = np.cumsum(per_voxel) - per_voxel
    rep_voxel = np.repeat(np.arange(workspace.n_voxels), per_voxel)
    rep_visited = counts[rep_voxel] > 0
    rank = np.arange(len(rep_voxel)) - starts[rep_voxel]  # the pose's place in its voxel
    rep_rotations = np.empty((len(rep_voxel), 3, 3))
    rep_rotations[~rep_visited] = g_rot[rank[~rep_visited]]
    rep_count = np.zeros(len(rep_voxel), dtype=int)
    rep_time = np.zeros(len(rep_voxel))
    for c in clusters:
        at = slice(starts[c.voxel], starts[c.voxel] + len(c.sizes))
        rep_rotations[at], rep_count[at] = c.rotations, c.sizes
        rep_time[at] = voxel_time[c.voxel] * c.sizes / c.sizes.sum()
    return WorkingPattern(
        workspace=workspace,
        voxel_centers=centers,
        visit_counts=counts,
        n_samples=len(positions),
        n_outside=int((~inside).sum()),
        clusters=clusters,
        global_rotations=g_rot,
        global_sizes=g_sizes,
        rep_positions=centers[rep_voxel],
        rep_rotations=rep_rotations,
        rep_visited=rep_visited,
        rep_voxel=rep_voxel,
        rep_count=rep_count,
        rep_time=rep_time,
        clusters_of=clusters_of,
    )


def _voxel_clusters(workspace: Workspace, ids, rotations, bandwidths, seed: int, reuse: WorkingPattern | None):
    """The clusters of each visited voxel, in voxel order: ``reuse``'s where it has the voxel
    (the same lattice cell), else computed from the voxel's samples (``ids``: each sample's voxel)."""
    known = {}  # lattice index → the reused pattern's clusters there
    if reuse is not None:
        at = reuse.workspace.lattice_index()
        known = {tuple(at[c.voxel]): c for c in reuse.clusters}
    lattice, seeds = workspace.lattice_index(), workspace.voxel_seeds(seed)
    inside = ids >= 0
    order = np.argsort(ids[inside], kind="stable")  # a voxel's samples in recording order, in any box
    sorted_ids = ids[inside][order]
    sorted_rots = Rotation.from_matrix(rotations[inside][order])  # once: a voxel's are a slice of it
    bounds = np.searchsorted(sorted_ids, np.arange(workspace.n_voxels + 1))
    clusters = []
    for v in np.flatnonzero(np.diff(bounds)):
        c = known.get(tuple(lattice[v]))
        if c is None:
            R_v = sorted_rots[bounds[v] : bounds[v + 1]]
            c = VoxelClusters(int(v), *cluster_orientations(R_v, bandwidths, MAX_CLUSTER_SAMPLES, int(seeds[v])))
        elif c.voxel != v:  # the same cell under this box's id
            c = VoxelClusters(int(v), c.rotations, c.sizes, c.bandwidth)
        clusters.append(c)
    return clusters


def _global_orientations(rotations: np.ndarray, bandwidths, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The arm's representative orientations over all its samples (the unvisited voxels' poses)."""
    g_idx = np.arange(len(rotations))
    if len(g_idx) > MAX_GLOBAL_SAMPLES * 4:
        g_idx = np.sort(np.random.default_rng(seed).choice(len(g_idx), MAX_GLOBAL_SAMPLES * 4, replace=False))
    g_rot, g_sizes, _ = cluster_orientations(rotations[g_idx], bandwidths, MAX_GLOBAL_SAMPLES, seed)
    return g_rot, g_sizes


def _clusters_of(positions, rotations, bandwidths, seed: int, voxel: float) -> str:
    """A digest of what a pattern's clusters are computed from (WorkingPattern.clusters_of)."""
    h = hashlib.blake2b(digest_size=16)
    for a in (positions, rotations, np.asarray(bandwidths, dtype=float)):
        h.update(np.ascontiguousarray(a, dtype=np.float64).data)
    h.update(f"{seed}|{float(voxel)!r}|{MAX_CLUSTER_SAMPLES}|{MAX_GLOBAL_SAMPLES}".encode())
    return h.hexdigest()
