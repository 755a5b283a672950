"""Working patterns kept on disk between runs, so that a second ``score``, ``optimize`` or
dashboard start on the same recording skips the mean-shift (a second or more per arm).

An entry is keyed by the trajectory's content (:meth:`app.logs.Trajectory.digest`, the digest
the dashboard's session caches by), the workspace, and what the analysis is: the source of
:mod:`app.pattern`, its kernel and :mod:`app.workspace`, and the numpy and scipy versions. A
change to any of them is a miss, never a stale pattern. Entries are ``.npz`` files written
atomically under the user's cache folder
(``$BASEPLACE_CACHE_DIR``, else ``$XDG_CACHE_HOME/baseplace``, else ``~/.cache/baseplace``);
the oldest go beyond :data:`MAX_ENTRIES`. A folder that cannot be written, or an entry that
cannot be read, only costs the analysis: the pattern is computed as without a cache.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from functools import lru_cache
from pathlib import Path

import numpy as np
import scipy

from app import _pattern_kernels, pattern, workspace
from app.files import write_atomic
from app.logs import Trajectory

MAX_ENTRIES = 256  # about 40-400 kB each
_ARRAYS = ("voxel_centers", "visit_counts", "global_rotations", "global_sizes", "rep_positions", "rep_rotations",
           "rep_visited", "rep_voxel", "rep_count", "rep_time")


def cache_dir() -> Path:
    """Where the patterns are kept (the module's docstring says how it is chosen)."""
    root = os.environ.get("BASEPLACE_CACHE_DIR") or Path(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "baseplace"
    return Path(root) / "patterns"


@lru_cache(maxsize=1)
def _analysis_version() -> str:
    h = hashlib.sha256(f"{np.__version__}|{scipy.__version__}".encode())
    for module in (pattern, _pattern_kernels, workspace):  # the analysis, its kernel and its voxels
        h.update(Path(module.__file__).read_bytes())
    return h.hexdigest()


def key(trajectory: Trajectory, workspace: pattern.Workspace) -> str:
    """The entry's name: the trajectory's digest, the workspace and the analysis' version."""
    text = json.dumps([trajectory.digest(), workspace.to_dict(), _analysis_version()])
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def analyze(trajectory: Trajectory, workspace: pattern.Workspace,
            reuse: pattern.WorkingPattern | None = None) -> pattern.WorkingPattern:
    """:func:`app.pattern.analyze` of the trajectory (its durations included), from the disk
    cache where an entry exists, else computed (reusing ``reuse``'s clusters as it can) and stored."""
    path = cache_dir() / f"{key(trajectory, workspace)}.npz"
    try:
        return _read(path, workspace)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):  # no entry, or a damaged one
        pass
    wp = pattern.analyze(trajectory.positions, trajectory.rotations, workspace, durations=trajectory.durations(),
                         reuse=reuse)
    try:
        _write(path, wp)
        _prune(path.parent)
    except OSError:  # a read-only or full cache folder: the pattern is computed every time
        pass
    return wp


def _write(path: Path, wp: pattern.WorkingPattern) -> None:
    c = wp.clusters
    buf = io.BytesIO()
    np.savez(buf, **{name: getattr(wp, name) for name in _ARRAYS},
             counts=np.array([wp.n_samples, wp.n_outside]), clusters_of=np.array(wp.clusters_of),
             cluster_voxel=np.array([x.voxel for x in c], dtype=np.int64),
             cluster_k=np.array([len(x.sizes) for x in c], dtype=np.int64),
             cluster_bandwidth=np.array([np.nan if x.bandwidth is None else x.bandwidth for x in c]),
             cluster_rotations=np.concatenate([x.rotations for x in c]) if c else np.zeros((0, 3, 3)),
             cluster_sizes=np.concatenate([x.sizes for x in c]) if c else np.zeros(0, dtype=np.int64))
    write_atomic(path, buf.getvalue())


def _read(path: Path, workspace: pattern.Workspace) -> pattern.WorkingPattern:
    with np.load(path, allow_pickle=False) as f:
        a = {name: f[name] for name in f.files}
    ends = np.cumsum(a["cluster_k"])
    clusters = [pattern.VoxelClusters(int(v), R, n, None if np.isnan(bw) else float(bw))
                for v, R, n, bw in zip(a["cluster_voxel"], np.split(a["cluster_rotations"], ends[:-1]),
                                       np.split(a["cluster_sizes"], ends[:-1]), a["cluster_bandwidth"])]
    if len(a["voxel_centers"]) != workspace.n_voxels or int(a["cluster_k"].sum()) != len(a["cluster_sizes"]):
        raise ValueError(f"{path}: not this workspace's pattern")
    os.utime(path)  # recently used: pruned last
    return pattern.WorkingPattern(workspace=workspace, n_samples=int(a["counts"][0]), n_outside=int(a["counts"][1]),
                                  clusters=clusters, clusters_of=str(a["clusters_of"]),
                                  **{name: a[name] for name in _ARRAYS})


def _prune(folder: Path) -> None:
    entries = sorted(folder.glob("*.npz"), key=lambda p: p.stat().st_mtime)
    for old in entries[:-MAX_ENTRIES]:
        old.unlink(missing_ok=True)
