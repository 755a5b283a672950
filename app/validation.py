"""Checks of what the scorers take, at their boundary: poses, bases and a mount's tilt.

Plain numpy, without the kernels: the pattern, settings and logs check their inputs without
loading numba.
"""

from __future__ import annotations

import numpy as np

from app.frames import check_rotation

ROTATION_TOLERANCE = 1e-6  # max |RᵀR - I| of a representative pose's rotation


def validate_poses(positions, rotations, name: str = "poses") -> tuple[np.ndarray, np.ndarray]:
    """Check representative poses; returns float64 arrays (N, 3), (N, 3, 3)."""
    positions = np.asarray(positions, dtype=np.float64)
    rotations = np.asarray(rotations, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"{name}: positions must have shape (N, 3), got {positions.shape}")
    n = positions.shape[0]
    if rotations.shape != (n, 3, 3):
        raise ValueError(f"{name}: rotations must have shape ({n}, 3, 3), got {rotations.shape}")
    bad = ~np.all(np.isfinite(positions), axis=1)
    if bad.any():
        raise ValueError(f"{name}: position {int(np.argmax(bad))} is not finite")
    bad = ~np.all(np.isfinite(rotations), axis=(1, 2))
    if bad.any():
        raise ValueError(f"{name}: rotation {int(np.argmax(bad))} is not finite")
    err = np.abs(rotations.transpose(0, 2, 1) @ rotations - np.eye(3)).max(axis=(1, 2), initial=0.0)
    if n and err.max() > ROTATION_TOLERANCE:
        i = int(np.argmax(err))
        raise ValueError(f"{name}: rotation {i} is not orthonormal (|RᵀR - I| = {err[i]:.2e})")
    if n:
        det = np.linalg.det(rotations)
        if det.min() < 0:
            raise ValueError(f"{name}: rotation {int(np.argmin(det))} is a reflection (det = -1)")
    return positions, rotations


def validate_bases(bases) -> np.ndarray:
    bases = np.asarray(bases, dtype=np.float64)
    if bases.ndim == 1 and bases.shape == (3,):
        bases = bases[None]
    if bases.ndim != 2 or bases.shape[1] != 3:
        raise ValueError(f"bases must have shape (M, 3) = (X [m], Y [m], Θ [rad]), got {bases.shape}")
    bad = ~np.all(np.isfinite(bases), axis=1)
    if bad.any():
        raise ValueError(f"bases: row {int(np.argmax(bad))} is not finite")
    return np.ascontiguousarray(bases)  # one memory layout: the kernel compiles once


def validate_tilt(tilt) -> np.ndarray:
    """A mount's R_tilt (3, 3) as the kernels take it, (9,) row-major; None: upright (the identity)."""
    if tilt is None:
        return np.eye(3).ravel()
    return np.ascontiguousarray(check_rotation(tilt, "tilt").ravel())
