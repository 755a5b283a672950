"""How far off a placement may be: the region around a base where the exact score stays within a
level of the score there (issue 20: nobody rolls a patient cart to a millimetre).

For a base (X, Y, Θ) with exact score S and a level ℓ (1 % = 0.01), the tolerance region is the
set of bases at the same Θ whose exact score stays ≥ (1 − ℓ) · S, seen from the base along
RAYS directions (the part of it that every straight push of the cart from the mark stays in).
From it:

- ``radius_m``: the largest disk around the base in which every base meets the level, checked
  on rings of points inside it (and shrunk until it holds), less a 3 % margin;
- ``theta_rad``: the Θ interval at the base's (X, Y) where the level holds;
- ``ellipse``: the ellipse with the region's area moments (centre, semi-axes, orientation), what
  the region looks like when it is not round.

Everything is exact scoring: ``score`` is any function (M, 3) bases → (M,) exact scores, e.g.
:class:`app.scorer.Scorer`. ``allowed`` (optional, (M, 3) → (M,) bool) is a constraint every
base of the region must meet too (a pair's port regions). The pair's joint constraints
(separation, clearance over the recording) are :func:`app.pair_tolerance.pair_tolerance`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

LEVELS = (0.01, 0.02)  # the default levels: 1 % and 2 % of the score
RAYS = 72  # directions in the X–Y plane (every 5°)
MAX_RADIUS_M = 0.10  # the search stops here: a region this wide is "at least 10 cm"
RADIAL_STEP_M = 0.002  # the first scan along each ray, then bisection
MAX_THETA_DEG = 45.0
THETA_STEP_DEG = 0.5
BISECTIONS = 8  # 2 mm / 2⁸ < 0.01 mm; 0.5° / 2⁸ < 0.002°
SCAN_CHUNK = 8  # scan steps scored at a time (_first_failure)
DISK_CHECK_RINGS = (1.0, 0.8, 0.6, 0.4, 0.2)  # fractions of the radius …
DISK_CHECK_POINTS = 360  # … at this many angles each: the disk check …
DISK_MARGIN = 0.97  # … and the radius reported is this much of the one that passed it: between
# the checked points the score may dip (by 1e-4 of it on operator_a's right arm, 16 edge points)


@dataclass(frozen=True)
class Ellipse:
    """An ellipse in the X–Y plane: centre offset from the base [m], semi-axes [m] (major first)
    and the major axis' angle from world x [rad]."""

    centre_m: tuple[float, float]
    semi_axes_m: tuple[float, float]
    angle_rad: float

    def to_dict(self) -> dict:
        return {"centre_cm": [100 * v for v in self.centre_m], "semi_axes_cm": [100 * v for v in self.semi_axes_m],
                "angle_deg": float(np.degrees(self.angle_rad))}

    @classmethod
    def from_dict(cls, d: dict) -> Ellipse:
        return cls(tuple(v / 100 for v in d["centre_cm"]), tuple(v / 100 for v in d["semi_axes_cm"]),
                   float(np.radians(d["angle_deg"])))

    def points(self, base_xy, n: int = 120) -> np.ndarray:
        """(n, 2) points on the ellipse, in world X, Y [m], around the base at base_xy."""
        t = np.linspace(0.0, 2 * np.pi, n)
        a, b = self.semi_axes_m
        c, s = np.cos(self.angle_rad), np.sin(self.angle_rad)
        u, v = a * np.cos(t), b * np.sin(t)
        return np.column_stack([base_xy[0] + self.centre_m[0] + c * u - s * v,
                                base_xy[1] + self.centre_m[1] + s * u + c * v])


@dataclass(frozen=True)
class Tolerance:
    """One level's tolerance of one arm's base. The search stops at MAX_RADIUS_M and
    ±MAX_THETA_DEG: a radius or Θ margin there is "at least" that (``radius_capped``,
    ``theta_capped``). ``limited_by``: what set the radius and the Θ interval ("score", or a
    constraint of the pair). The ellipse is the score's region, whatever limited the rest."""

    level: float
    score: float  # the exact score at the base, the reference
    base: tuple[float, float, float]  # X [m], Y [m], Θ [rad]
    radius_m: float
    theta_rad: tuple[float, float]  # the interval, absolute
    ellipse: Ellipse
    limited_by: str = "score"

    @property
    def radius_capped(self) -> bool:
        return self.radius_m >= MAX_RADIUS_M

    @property
    def theta_capped(self) -> tuple[bool, bool]:
        """Whether the Θ margin below and above reached ±MAX_THETA_DEG."""
        return tuple(m >= MAX_THETA_DEG - 1e-9 for m in self.theta_margin_deg)

    @property
    def threshold(self) -> float:
        return (1.0 - self.level) * self.score

    @property
    def theta_deg(self) -> tuple[float, float]:
        return tuple(float(np.degrees(t)) for t in self.theta_rad)

    @property
    def theta_margin_deg(self) -> tuple[float, float]:
        """How far Θ may be off to each side [°]: (below, above), both ≥ 0."""
        lo, hi = self.theta_rad
        return float(np.degrees(self.base[2] - lo)), float(np.degrees(hi - self.base[2]))

    def to_dict(self) -> dict:
        return {"level": self.level, "score": self.score, "threshold": self.threshold,
                "radius_cm": 100 * self.radius_m, "theta_deg": list(self.theta_deg),
                "ellipse": self.ellipse.to_dict(),
                "at_least": {"radius": self.radius_capped, "theta": list(self.theta_capped)},
                "limited_by": self.limited_by}

    @classmethod
    def from_dict(cls, d: dict, base) -> Tolerance:
        """From ``to_dict``, for the base it belongs to ((3,): X [m], Y [m], Θ [rad])."""
        return cls(float(d["level"]), float(d["score"]), tuple(float(v) for v in base), d["radius_cm"] / 100,
                   tuple(float(np.radians(v)) for v in d["theta_deg"]), Ellipse.from_dict(d["ellipse"]),
                   d.get("limited_by", "score"))

    def sentence(self, arm: str) -> str:
        """The tolerance in words, for clinical staff."""
        below, above = self.theta_margin_deg
        if self.radius_m < 1e-4:
            return (f"the {arm} port has no room: {self.limited_by} holds only at the mark; place it there as "
                    "exactly as you can, or relax that constraint")
        at_least = "at least " if self.radius_capped else ""
        theta = f"±{min(below, above):.0f}°" + (" or more" if all(self.theta_capped) else "")
        if abs(below - above) > 1:
            theta += f" ({-below:+.1f}° … {above:+.1f}°)"
        why = "" if self.limited_by == "score" else f" ({self.limited_by} sets it)"
        return (f"keep the {arm} port within {at_least}{self.radius_m * 100:.1f} cm of the mark{why} and the arm "
                f"within {theta}: the score stays within {self.level:.0%} of the best")


def tolerance(score, base, level: float, allowed=None, reference: float | None = None) -> Tolerance:
    """The tolerance of ``base`` (3,) (X [m], Y [m], Θ [rad]) at ``level`` (0 < level < 1); see
    the module docstring. reference: the score to stay within the level of (default: the
    exact score at the base)."""
    level = check_level(level)
    base = np.asarray(base, dtype=float).reshape(3)
    ref = float(score(base[None])[0]) if reference is None else float(reference)
    if ref <= 0:  # nothing reachable: there is no level to keep
        return Tolerance(level, ref, tuple(base), 0.0, (base[2], base[2]), Ellipse((0.0, 0.0), (0.0, 0.0), 0.0))
    threshold = (1.0 - level) * ref

    def ok(bases):
        good = score(bases) >= threshold
        return good & allowed(bases) if allowed is not None else good

    angles = np.linspace(0.0, 2 * np.pi, RAYS, endpoint=False)
    directions = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(RAYS)])
    reach = _first_failure(ok, base, directions, MAX_RADIUS_M, RADIAL_STEP_M)
    radius = float(reach.min())
    radius = _disk_that_holds(ok, base, radius)
    steps = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    t_reach = _first_failure(ok, base, steps, np.radians(MAX_THETA_DEG), np.radians(THETA_STEP_DEG))
    return Tolerance(level, ref, tuple(base), radius, (base[2] - t_reach[0], base[2] + t_reach[1]),
                     region_ellipse(reach[:, None] * directions[:, :2]))


def tolerances(score, base, levels=LEVELS, allowed=None, reference: float | None = None) -> list[Tolerance]:
    """:func:`tolerance` at each level, sharing the reference score."""
    base = np.asarray(base, dtype=float).reshape(3)
    ref = float(score(base[None])[0]) if reference is None else float(reference)
    return [tolerance(score, base, lv, allowed, ref) for lv in levels]


def check_level(level) -> float:
    if isinstance(level, bool) or not isinstance(level, (int, float)) or not 0.0 < level < 1.0:
        raise ValueError(f"a tolerance level must be a fraction in (0, 1), e.g. 0.01 for 1 %, got {level!r}")
    return float(level)


def _first_failure(ok, base, directions: np.ndarray, limit: float, step: float):
    """Along each of ``directions`` (k, 3) from base: the distance to the first base that fails
    ``ok``, scanned at ``step`` then bisected; ``limit`` where none fails before it. Returns
    (k,) distances and (k,) bool (reached the limit)."""
    t = np.arange(1, int(np.ceil(limit / step)) + 1) * step
    t[-1] = limit
    first = np.full(len(directions), len(t))  # each direction's first failing step (len(t): none)
    todo = np.arange(len(directions))
    # SCAN_CHUNK steps at a time, on the directions still holding: a region of a few centimetres
    # ends within the first chunks, and the rest of a 10 cm scan is never scored.
    for start in range(0, len(t), SCAN_CHUNK):
        steps = t[start : start + SCAN_CHUNK]
        pts = base + steps[None, :, None] * directions[todo, None, :]
        failed = ~ok(pts.reshape(-1, 3)).reshape(len(todo), len(steps))
        hit = failed.any(axis=1)
        first[todo[hit]] = start + np.argmax(failed[hit], axis=1)
        todo = todo[~hit]
        if not len(todo):
            break
    capped = first == len(t)
    lo = np.where(first == 0, 0.0, t[np.maximum(first - 1, 0)])  # last good (0: the base itself)
    hi = np.where(capped, limit, t[np.minimum(first, len(t) - 1)])  # first bad
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        g = ok(base + mid[:, None] * directions)
        lo, hi = np.where(g, mid, lo), np.where(g, hi, mid)
    return np.where(capped, limit, lo)


def _disk_that_holds(ok, base, radius: float) -> float:
    """The largest radius ≤ ``radius`` whose disk check (rings of points) passes: between the
    rays the region may come closer than along them; where a point fails, the first failure
    along its direction (scanned and bisected, as the rays) bounds the radius."""
    angles = np.linspace(0.0, 2 * np.pi, DISK_CHECK_POINTS, endpoint=False)
    unit = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
    rings = np.asarray(DISK_CHECK_RINGS)
    for _ in range(10):
        if radius <= 0:
            return 0.0
        rho = np.repeat(rings * radius, len(unit))
        directions = np.tile(unit, (len(rings), 1))
        bad = ~ok(base + rho[:, None] * directions)
        if not bad.any():  # (a disk as wide as the search has no edge to keep a margin from)
            return radius if radius >= MAX_RADIUS_M else DISK_MARGIN * radius
        failing = np.unique(np.flatnonzero(bad) % len(unit))
        reach = _first_failure(ok, base, unit[failing], radius, radius / 50)
        radius = min(float(reach.min()), 0.999 * float(rho[bad].min()))
    return radius


def region_ellipse(boundary: np.ndarray) -> Ellipse:
    """The ellipse with the same area, centroid and second moments as the polygon ``boundary``
    (k, 2) [m] (counter-clockwise, relative to the base). For a uniform ellipse with semi-axes
    a ≥ b the central second moments over the area are a²/4 and b²/4 along its axes."""
    x, y = boundary[:, 0], boundary[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    c = x * y1 - x1 * y
    area = 0.5 * c.sum()
    if area <= 0:
        return Ellipse((0.0, 0.0), (0.0, 0.0), 0.0)
    cx = ((x + x1) * c).sum() / (6 * area)
    cy = ((y + y1) * c).sum() / (6 * area)
    sxx = ((x * x + x * x1 + x1 * x1) * c).sum() / (12 * area) - cx * cx
    syy = ((y * y + y * y1 + y1 * y1) * c).sum() / (12 * area) - cy * cy
    sxy = ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * c).sum() / (24 * area) - cx * cy
    w, v = np.linalg.eigh(np.array([[sxx, sxy], [sxy, syy]]))
    a, b = 2 * np.sqrt(np.maximum(w[::-1], 0.0))
    angle = float(np.arctan2(v[1, 1], v[0, 1]))
    angle = (angle + np.pi / 2) % np.pi - np.pi / 2  # an axis, not a direction: (−90°, 90°]
    return Ellipse((float(cx), float(cy)), (float(a), float(b)), angle)


def shrunk(t: Tolerance, factor: float, why: str, theta: bool = True) -> Tolerance:
    """``t`` with its radius (and with ``theta`` its Θ interval) scaled by ``factor`` (≤ 1)
    about the base, limited by ``why``."""
    lo, hi = t.theta_rad
    th = t.base[2]
    if theta:
        lo, hi = th - (th - lo) * factor, th + (hi - th) * factor
    return replace(t, radius_m=t.radius_m * factor, theta_rad=(lo, hi), limited_by=why)
