"""Where the ports may go: the allowed port region of each arm, the ports' separation and the default
minimum clearance between the arms. Pure geometry, importable by settings without the kinematics.
"""

from __future__ import annotations

import numpy as np

#: Default minimum clearance between the two arms' capsules over the recording [m].
CLEARANCE = 0.01
#: Default minimum distance between the two ports (RCMs) [m]: Intuitive Surgical's port
#: placement guidance for the da Vinci S / Si puts robotic ports 8–10 cm apart (a hand's
#: breadth) to avoid external arm collisions; we take the lower end. See README "Two arms".
PORT_SEPARATION = 0.08


def port_separation(base_left, base_right) -> float:
    """Distance between the two ports [m] (both at the base height, so in the X–Y plane)."""
    bl, br = np.asarray(base_left, dtype=float), np.asarray(base_right, dtype=float)
    return float(np.hypot(bl[0] - br[0], bl[1] - br[1]))


class PortRegion:
    """An allowed port region: a simple polygon (k ≥ 3 vertices, X–Y [m]) at base height."""

    def __init__(self, vertices):
        v = np.asarray(vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.all(np.isfinite(v)):
            raise ValueError(f"a port region needs at least 3 finite (x, y) vertices, got {np.shape(vertices)}")
        area = 0.5 * np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
        if abs(area) < 1e-8:
            raise ValueError("a port region must enclose an area (its vertices are collinear)")
        self.vertices = v

    @classmethod
    def from_range(cls, rng_) -> PortRegion:
        """The X–Y rectangle of a base range (app.settings.BaseRange)."""
        (x0, x1), (y0, y1) = rng_.x, rng_.y
        return cls([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])

    def contains(self, xy, tol: float = 1e-9) -> np.ndarray:
        """(n,) bool: points (n, 2) inside or on the boundary (within ``tol`` m)."""
        from matplotlib.path import Path as MplPath

        xy = np.atleast_2d(np.asarray(xy, dtype=float))[:, :2]
        inside = MplPath(self.vertices, closed=False).contains_points(xy)
        # On an edge counts as inside: matplotlib leaves boundary points to rounding. Only the
        # points it puts outside are measured (most are inside: the pair search asks of many).
        out = np.flatnonzero(~inside)
        a = self.vertices
        d = np.roll(a, -1, axis=0) - a  # (k, 2) edges
        rel = xy[out, None] - a[None]  # (n_out, k, 2)
        t = np.clip(np.einsum("nki,ki->nk", rel, d) / np.einsum("ki,ki->k", d, d), 0.0, 1.0)
        edge = np.linalg.norm(rel - t[..., None] * d, axis=-1).min(axis=1)
        inside[out] = edge <= tol
        return inside

    def to_list(self) -> list[list[float]]:
        return self.vertices.tolist()
