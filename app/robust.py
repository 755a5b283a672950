"""A placement that stays good when the cart is off (issue 20): the base whose worst exact score
over the cart-error set — a disk of radius R in X, Y and ±Θ_err in Θ — is highest.

From an exact grid of the arm's range with its scores (the answer's, :func:`app.optimize.answer_arm`):
the worst over the error set is a minimum filter with that footprint (cells of the grid; a base
near the range's edge takes the edge's value for what lies beyond it); its best local maxima and the nominal
optimum are refined exactly (:func:`app.grid.refine`) on the worst over a set of points of the
error (SEARCH_RING); the robust base, and the nominal optimum for comparison, are then scored on a
denser set (REPORT_RINGS).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from app.base_pose import BasePose
from app.cart_error import CartError
from app.grid import local_maxima, refine

STARTS = 2  # local maxima of the filtered grid refined exactly, and the nominal optimum
# 3 rounds end at 1/8 of a grid step (under 0.5 mm and 0.3° on the default ranges). 5 rounds
# cost 60 % more, and their worst case was better by at most 0.04 over the 8 sample arms.
REFINE_ROUNDS = 3
REFINE_POINTS = 5
SEARCH_RING = 12  # the refinement's error set: the centre and 12 points of the disk's edge, × 3 Θ
LEAD_OFFSETS = 4  # of them, scored first against the refinement's best so far (WorstCase)
REPORT_RINGS = (1 / 3, 2 / 3, 1.0)  # the reported worst: the centre and 3 rings of 24 points, × 7 Θ
REPORT_RING = 24
REPORT_THETAS = 7


@dataclass(frozen=True)
class RobustResult:
    """The robust base against the nominal optimum, each with its nominal exact score and its worst
    over the error set (REPORT_OFFSETS)."""

    error: CartError
    base: BasePose
    exact: float
    worst: float
    nominal: BasePose
    nominal_exact: float
    nominal_worst: float

    def to_dict(self) -> dict:
        return {"error": self.error.to_dict(), "base": self.base.to_dict(exact=self.exact, worst=self.worst),
                "nominal": self.nominal.to_dict(exact=self.nominal_exact, worst=self.nominal_worst),
                "gives_up": self.nominal_exact - self.exact, "gains": self.worst - self.nominal_worst}

    @classmethod
    def from_dict(cls, d: dict) -> RobustResult:
        b, n = d["base"], d["nominal"]
        return cls(CartError(d["error"]["radius_cm"] / 100, d["error"]["theta_deg"]), BasePose.from_dict(b),
                   float(b["exact"]), float(b["worst"]), BasePose.from_dict(n), float(n["exact"]), float(n["worst"]))

    def sentence(self, arm: str) -> str:
        e = self.error
        return (f"robust to {e.radius_m * 100:g} cm and ±{e.theta_deg:g}° of cart error: {arm} port at "
                f"X {self.base.x * 100:.1f} cm, Y {self.base.y * 100:.1f} cm, Θ {self.base.theta_deg:.1f}°; worst "
                f"score {self.worst:.1f} against {self.nominal_worst:.1f} at the nominal optimum "
                f"({self.worst - self.nominal_worst:+.1f}), giving up {self.nominal_exact - self.exact:.1f} of the "
                "score on the mark")


def worst(score, bases: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(M,) the smallest exact score over ``bases`` (M, 3) + each of ``offsets`` (K, 3)."""
    return _offset_scores(score, bases, offsets).min(axis=1)


def _offset_scores(score, bases, offsets: np.ndarray) -> np.ndarray:
    """(M, K) the exact score of each of ``bases`` (M, 3) plus each of ``offsets`` (K, 3)."""
    bases = np.asarray(bases, dtype=float).reshape(-1, 3)
    return score((bases[:, None, :] + offsets[None]).reshape(-1, 3)).reshape(len(bases), len(offsets))


class WorstCase:
    """The function (M, 3) bases → (M,) worst exact score over the error's search set (SEARCH_RING)
    that the refinements maximise.

    With a ``floor`` (app.grid.refine's best so far) a base is first scored at the LEAD_OFFSETS
    where the best base so far was worst, and at the others only while it stays at or above the
    floor: a base below it gets a value below it (the lowest seen), never its worst, and nothing
    that maximises above the floor can tell. Near an optimum about 70 % of a refinement's bases
    fall below it within those few offsets.
    """

    def __init__(self, score, error: CartError):
        self.score, self.offsets = score, error.offsets(SEARCH_RING)
        self.lead = np.arange(LEAD_OFFSETS)

    def __call__(self, bases, floor: float = -np.inf) -> np.ndarray:
        bases = np.asarray(bases, dtype=float).reshape(-1, 3)
        if not floor > -np.inf:
            return worst(self.score, bases, self.offsets)
        rest = np.setdiff1d(np.arange(len(self.offsets)), self.lead)
        lead = _offset_scores(self.score, bases, self.offsets[self.lead])
        low = lead.min(axis=1)
        alive = np.flatnonzero(low >= floor)
        if len(alive):
            more = _offset_scores(self.score, bases[alive], self.offsets[rest])
            low[alive] = np.minimum(low[alive], more.min(axis=1))
            k = int(np.argmax(low[alive]))
            if low[alive[k]] >= floor:  # a new best: the next lead is where it is worst
                values = np.concatenate([lead[alive[k]], more[k]])
                self.lead = np.concatenate([self.lead, rest])[np.argsort(values, kind="stable")[:LEAD_OFFSETS]]
        return low


def filtered_worst(values: np.ndarray, shape: tuple, rng_, error: CartError) -> np.ndarray:
    """(n³,) a grid's worst over the error set: its exact ``values`` (n³,) laid out as ``shape``
    (app.grid.grid_bases of the BaseRange rng_) through a minimum filter of that footprint."""
    lo, hi = np.array(rng_.lower), np.array(rng_.upper)
    steps = (hi - lo) / (np.array(shape) - 1)
    return ndimage.minimum_filter(np.asarray(values).reshape(shape), footprint=footprint(error, steps),
                                  mode="nearest").ravel()


def footprint(error: CartError, steps) -> np.ndarray:
    """The error set on a grid of cell sizes ``steps`` (dX [m], dY [m], dΘ [rad]): a boolean
    elliptic cylinder, odd-sized, for :func:`scipy.ndimage.minimum_filter`."""
    hx, hy, ht = (int(math.ceil(v / s - 1e-9)) if s > 0 else 0
                  for v, s in zip((error.radius_m, error.radius_m, math.radians(error.theta_deg)), steps))
    ix, iy, it = np.meshgrid(np.arange(-hx, hx + 1), np.arange(-hy, hy + 1), np.arange(-ht, ht + 1), indexing="ij")
    dx, dy = ix * steps[0], iy * steps[1]
    return (np.hypot(dx, dy) <= error.radius_m + 1e-12) & (np.abs(it * steps[2]) <= math.radians(error.theta_deg)
                                                           + 1e-12)


def robust_optimum(score, grid: np.ndarray, values: np.ndarray, shape: tuple, rng_, error: CartError,
                   nominal) -> RobustResult:
    """The robust base. score: (M, 3) → (M,) exact at the result's α; grid (n³, 3) with its exact
    ``values`` (n³,), laid out as ``shape`` (X slowest, Θ fastest: app.grid.grid_bases);
    rng_: the arm's BaseRange; nominal: (3,) the nominal optimum."""
    starts = local_maxima(filtered_worst(values, shape, rng_, error), shape, STARTS)
    robust_score = WorstCase(score, error)
    nominal = np.asarray(nominal, dtype=float)
    best, best_worst = None, -np.inf
    for start in [grid[i] for i in starts] + [nominal]:
        b, w = refine(robust_score, start, rng_, shape[0], rounds=REFINE_ROUNDS, points=REFINE_POINTS, floor=True)
        if w > best_worst:
            best, best_worst = b, w
    report = error.offsets(REPORT_RING, REPORT_RINGS, REPORT_THETAS)
    at = worst(score, np.vstack([best, nominal]), report)
    exact = score(np.vstack([best, nominal]))
    k = 0 if at[0] >= at[1] else 1  # on the denser set the nominal optimum may be the more robust one
    return RobustResult(error, BasePose.from_array([best, nominal][k]), float(exact[k]), float(at[k]),
                        BasePose.from_array(nominal), float(exact[1]), float(at[1]))
