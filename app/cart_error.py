"""How far off its mark a cart may be placed: the error set a robust placement must hold over.

Importable without the rest: settings, robust, the pair search and the recommendation share it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CartError:
    """The cart-error set: every base within ``radius_m`` of the mark in X, Y and within
    ±``theta_deg`` of its Θ."""

    radius_m: float
    theta_deg: float

    def __post_init__(self):
        for name in ("radius_m", "theta_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"robust: the cart error's {name} must be a number ≥ 0, got {v!r}")
        if self.radius_m > 0.05 or self.theta_deg > 30:
            raise ValueError(f"robust: a cart error of {self.radius_m * 100:g} cm, ±{self.theta_deg:g}° is beyond "
                             "5 cm, ±30°: place the cart more carefully, or widen the range")
        if self.radius_m == 0 and self.theta_deg == 0:
            raise ValueError("robust: the cart error is zero (give a radius or an angle)")

    def offsets(self, ring: int, rings=(1.0,), thetas: int = 3) -> np.ndarray:
        """(K, 3) offsets (dX [m], dY [m], dΘ [rad]) of the set: the centre and ``ring`` points on
        each of ``rings`` (fractions of the radius), at ``thetas`` Θ offsets from −Θ_err to +Θ_err."""
        a = np.linspace(0.0, 2 * np.pi, ring, endpoint=False)
        xy = [np.zeros((1, 2))] + ([] if self.radius_m == 0 else
                                   [f * self.radius_m * np.column_stack([np.cos(a), np.sin(a)]) for f in rings])
        xy = np.vstack(xy)
        th = np.radians(np.linspace(-self.theta_deg, self.theta_deg, thetas if self.theta_deg > 0 else 1))
        return np.column_stack([np.repeat(xy, len(th), axis=0), np.tile(th, len(xy))])

    def to_dict(self) -> dict:
        return {"radius_cm": 100 * self.radius_m, "theta_deg": self.theta_deg}
