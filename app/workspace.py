"""The workspace box and its voxels (paper §III-A), apart from the analysis of a recording in it
(:mod:`app.pattern`) so that settings and the CLI's options load no clustering or kernels."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MAX_VOXELS = 100_000
WEIGHTINGS = ("voxel", "time")  # how a visited representative pose counts (WorkingPattern.weights)
#: The voxel lattice's corner [m], world frame: the default box's (centre 0, 0.2 × 0.1 × 0.1 m).
#: Every box's voxels are cells of this lattice at its voxel size, so that moving or resizing a box
#: by whole voxels keeps each voxel's samples (app.pattern reuses their clusters), and the default
#: box, like any box whose faces lie on the lattice, keeps the voxels it always had.
LATTICE_ANCHOR = (-0.1, -0.05, -0.05)
#: The default box's voxel counts per unit voxel edge (x, y): a voxel's seed is its id in the
#: default box's numbering (x fastest) carried over the whole lattice (:meth:`Workspace.voxel_seeds`).
_SEED_STRIDES_M = (0.2, 0.1)


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box in the world frame, divided into cubic voxels.

    center (3,) [m], size (3,) [m], voxel edge [m]. Voxel ids run x fastest, then y, then z.
    The voxels are cells of the world lattice at LATTICE_ANCHOR: ``shape`` of them per axis
    (the size in voxels, rounded up), the box centred on ``center`` and then moved to the
    nearest lattice cells (by less than half a voxel; :attr:`box_center` is where it is).
    """

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: tuple[float, float, float] = (0.2, 0.1, 0.1)
    voxel: float = 0.02

    def __post_init__(self):
        c = np.asarray(self.center, dtype=float)
        s = np.asarray(self.size, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"workspace centre must be 3 finite numbers [m], got {self.center}")
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ValueError(f"workspace size must be 3 positive numbers [m], got {self.size}")
        if not math.isfinite(self.voxel) or self.voxel <= 0:
            raise ValueError(f"voxel size must be a positive number [m], got {self.voxel}")
        size_text = " × ".join(f"{v:g}" for v in s)
        if np.any(s < self.voxel * (1 - 1e-9)):
            raise ValueError(f"voxel size {self.voxel:g} m is larger than the workspace ({size_text} m): no voxel fits")
        n = self._counts(s)
        if int(np.prod(n)) > MAX_VOXELS:
            raise ValueError(
                f"workspace {size_text} m with {self.voxel:g} m voxels has {int(np.prod(n))} voxels; "
                f"the maximum is {MAX_VOXELS}: use larger voxels or a smaller box"
            )
        object.__setattr__(self, "center", tuple(float(v) for v in c))
        object.__setattr__(self, "size", tuple(float(v) for v in s))
        object.__setattr__(self, "voxel", float(self.voxel))

    def _counts(self, size) -> np.ndarray:
        ratio = np.asarray(size) / self.voxel
        # 0.1 / 0.02 is 5.000000000000001 in floating point: round near-integers.
        return np.where(np.abs(ratio - np.round(ratio)) < 1e-6, np.round(ratio), np.ceil(ratio)).astype(int)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(v) for v in self._counts(self.size))

    @property
    def n_voxels(self) -> int:
        return int(np.prod(self.shape))

    @property
    def origin_index(self) -> np.ndarray:
        """(3,) int: the lattice index of the box's first voxel (the lattice's cell at LATTICE_ANCHOR is 0)."""
        centred = np.asarray(self.center) - 0.5 * self.voxel * np.asarray(self.shape)
        return np.floor((centred - LATTICE_ANCHOR) / self.voxel + 0.5 + 1e-6).astype(np.int64)

    @property
    def lower(self) -> np.ndarray:
        """Corner of the voxel grid [m], on the lattice."""
        return LATTICE_ANCHOR + self.origin_index * self.voxel

    @property
    def box_center(self) -> np.ndarray:
        """(3,) [m] the centre of the voxels analysed: ``center`` moved onto the lattice."""
        return self.lower + 0.5 * self.voxel * np.asarray(self.shape)

    @property
    def box_size(self) -> np.ndarray:
        """(3,) [m] the size of the voxels analysed: ``size`` rounded up to whole voxels."""
        return self.voxel * np.asarray(self.shape, dtype=float)

    def lattice_index(self) -> np.ndarray:
        """(V, 3) int: each voxel's lattice index, in voxel id order (the same voxel of the world
        has the same index in every box of this voxel size)."""
        nx, ny, nz = self.shape
        iz, iy, ix = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
        return np.column_stack([ix.ravel(), iy.ravel(), iz.ravel()]) + self.origin_index

    def voxel_centers(self) -> np.ndarray:
        """(V, 3) [m]; computed from the lattice index, so equal in every box that holds the voxel."""
        return LATTICE_ANCHOR + (self.lattice_index() + 0.5) * self.voxel

    def voxel_seeds(self, seed: int) -> np.ndarray:
        """(V,) int: each voxel's random seed, ``seed`` plus its id in the default box's numbering
        carried over the lattice; independent of the box, so a voxel's clusters are too."""
        strides = [int(v) for v in self._counts(_SEED_STRIDES_M)]
        i, j, k = self.lattice_index().T
        return (seed + i + strides[0] * (j + strides[1] * k)) % 2**32

    def voxel_ids(self, points: np.ndarray) -> np.ndarray:
        """Voxel id of each point (n,), -1 outside the box."""
        ijk = np.floor((np.asarray(points) - LATTICE_ANCHOR) / self.voxel).astype(np.int64) - self.origin_index
        shape = np.array(self.shape)
        inside = np.all((ijk >= 0) & (ijk < shape), axis=1)
        ids = ijk[:, 0] + shape[0] * (ijk[:, 1] + shape[1] * ijk[:, 2])
        return np.where(inside, ids, -1)

    def to_dict(self) -> dict:
        return {"center": list(self.center), "size": list(self.size), "voxel": self.voxel}

    def first_hit(self, origin, direction, voxel_ids) -> int | None:
        """The first of ``voxel_ids`` that the ray origin + t·direction (t ≥ 0) enters, or None."""
        ids = np.asarray(voxel_ids, dtype=int)
        if ids.size == 0:
            return None
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(d != 0.0, 1.0 / d, np.inf)
        c = self.voxel_centers()[ids]
        lo = (c - 0.5 * self.voxel - origin) * inv
        hi = (c + 0.5 * self.voxel - origin) * inv
        t_in = np.nanmax(np.minimum(lo, hi), axis=1)
        t_out = np.nanmin(np.maximum(lo, hi), axis=1)
        hit = (t_out >= np.maximum(t_in, 0.0))
        if not hit.any():
            return None
        return int(ids[hit][np.argmin(t_in[hit])])
