"""Where an arm stands: a base pose (X, Y, Θ), one type wherever a base travels.

The PSM's base frame has its origin at the remote centre of motion (the port): a base pose
puts it at (X, Y) [m] in the world's horizontal plane, at the settings' height ``base_z``,
turned by Θ about world z, i.e. ``T_world_base = Trans(X, Y, base_z) · Rz(Θ)``; a tilted mount
(a recorded set-up's, app.settings.Settings.base_tilt) adds its fixed rotation after Θ,
``Trans(X, Y, base_z) · Rz(Θ) · R_tilt``. In arrays a
base is (X [m], Y [m], Θ [rad]); in JSON and on screen ``{"x": m, "y": m, "theta_deg": °}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BasePose:
    x: float  # m
    y: float  # m
    theta: float  # rad

    @classmethod
    def from_array(cls, b) -> BasePose:
        """From (X [m], Y [m], Θ [rad])."""
        x, y, theta = (float(v) for v in np.asarray(b, dtype=float).reshape(3))
        return cls(x, y, theta)

    @classmethod
    def from_dict(cls, d: dict) -> BasePose:
        """From ``{"x", "y", "theta_deg", …}`` (other keys, such as the score, are ignored)."""
        return cls(float(d["x"]), float(d["y"]), float(np.radians(d["theta_deg"])))

    @property
    def theta_deg(self) -> float:
        return float(np.degrees(self.theta))

    def to_array(self) -> np.ndarray:
        """(3,): X [m], Y [m], Θ [rad]."""
        return np.array([self.x, self.y, self.theta])

    def to_dict(self, **extra) -> dict:
        """``{"x", "y", "theta_deg"}`` and ``extra`` (e.g. ``exact=`` the score there)."""
        return {"x": self.x, "y": self.y, "theta_deg": self.theta_deg, **extra}

    def T_world_base(self, base_z: float, tilt=None) -> np.ndarray:
        """(4, 4) at height base_z [m], tilted by ``tilt`` (3, 3) where given."""
        return base_transform(self.to_array(), base_z, tilt)

    def body_direction(self) -> np.ndarray:
        """(2,) unit X–Y direction in which the arm's body extends from its port (:func:`body_direction`)."""
        return body_direction(self.theta)


@dataclass(frozen=True)
class ScoredBase:
    """A base as a result carries it: the pose, its exact score at the result's α, and what
    else is known of it. Its JSON is flat: ``{"x", "y", "theta_deg", "exact", …}``."""

    base: BasePose
    exact: float
    predicted: float | None = None  # a surrogate optimum: the model's prediction there
    start: str | None = None  # a refined base: where its refinement started
    alpha: float | None = None  # scored at this α (an optimum at another α than the result's)
    checked: int | None = None  # a grid's best: how many bases the grid scored

    @property
    def x(self) -> float:
        return self.base.x

    @property
    def y(self) -> float:
        return self.base.y

    @property
    def theta_deg(self) -> float:
        return self.base.theta_deg

    def to_array(self) -> np.ndarray:
        return self.base.to_array()

    _EXTRA = ("predicted", "start", "alpha", "checked")

    def to_dict(self) -> dict:
        extra = {k: getattr(self, k) for k in self._EXTRA if getattr(self, k) is not None}
        return self.base.to_dict(exact=self.exact, **extra)

    @classmethod
    def from_dict(cls, d: dict) -> ScoredBase:
        return cls(BasePose.from_dict(d), float(d["exact"]), **{k: d[k] for k in cls._EXTRA if d.get(k) is not None})


def body_direction(theta) -> np.ndarray:
    """(2,) (or (…, 2)) unit X–Y direction of the arm's body from its port at Θ [rad]: the base
    frame's +y axis in the world, (−sin Θ, cos Θ) (at Θ = 0 the left arm's body points along +y)."""
    theta = np.asarray(theta, dtype=float)
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def base_transform(base, base_z: float, tilt=None) -> np.ndarray:
    """``T_world_base`` for bases as arrays (X [m], Y [m], Θ [rad]) at height base_z [m], with the
    mount's R_tilt (3, 3) after Rz(Θ) where given: (4, 4) for one base (3,), (n, 4, 4) for bases (n, 3)."""
    b = np.asarray(base, dtype=float)
    flat = b.reshape(-1, 3)
    T = np.zeros((len(flat), 4, 4))
    c, s = np.cos(flat[:, 2]), np.sin(flat[:, 2])
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, 2, 2] = T[:, 3, 3] = 1.0
    T[:, :3, 3] = np.column_stack([flat[:, :2], np.full(len(flat), float(base_z))])
    if tilt is not None:
        T[:, :3, :3] = T[:, :3, :3] @ np.asarray(tilt, dtype=float)
    return T[0] if b.ndim == 1 else T
