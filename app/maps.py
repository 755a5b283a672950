"""Score maps: a score, or the two arms' clearance, over an X–Y grid of an arm's base range at one Θ.

One layout for every map: ``xs`` (R,) and ``ys`` (R,) [m] along the range, values (R, R) with rows
following y (``values[j, i]`` at ``(xs[i], ys[j])``), as contour plots and images take them. The
optimisation's contour (:func:`contour`) and the dashboard's live maps (:func:`score_map`) come
from here, and their collision shading (app.pair.collision_map) is laid out by :func:`xy_bases`.
"""

from __future__ import annotations

import numpy as np

from app import scoring
from app.grid import normalise
from app.scorer import Scorer
from app.settings import BaseRange

CONTOUR_RESOLUTION = 100  # live score maps: 100 × 100 bases …
MAP_MAX_EVALUATIONS = 30_000_000  # … fewer where the pattern is huge (5 mm voxels): ~1 s a map


#: What a float32 screen re-scores in float64: every base within this of the best at any of these
#: α. Measured on the eight sample arms' maps (tests/test_maps.py): rounding costs at most 4e-5,
#: and one base in 28,800 had a pose reachable in one precision and not the other at a joint limit
#: (1.03); the margin holds one such pose (up to 3) on top of the rounding.
SCREEN_MARGIN = 3.5
SCREEN_ALPHAS = np.linspace(0.0, 1.0, 11)


def map_resolution(n_poses: int) -> int:
    """Live map resolution for a pattern of n_poses: 100, or less (not under 20) so that
    a map stays within MAP_MAX_EVALUATIONS and the view within a second or so."""
    return int(np.clip(np.sqrt(MAP_MAX_EVALUATIONS / max(n_poses, 1)), 20, CONTOUR_RESOLUTION))


def xy_bases(rng_: BaseRange, theta: float, resolution: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The map's axes xs, ys (R,) [m] over the range and its bases (R·R, 3) at Θ ``theta`` [rad],
    y slowest (rows follow y)."""
    xs = np.linspace(*rng_.x, resolution)
    ys = np.linspace(*rng_.y, resolution)
    XX, YY = np.meshgrid(xs, ys, indexing="xy")
    return xs, ys, np.column_stack([XX.ravel(), YY.ravel(), np.full(XX.size, theta)])


def score_map(score: Scorer, rng_: BaseRange, theta: float, resolution: int, cancel=None, screen: bool = True):
    """Both parts of the score over the map: (xs, ys, parts (R, R, 2)); any α is
    ``scoring.combine(parts, α)``.

    screen: every base in float32 (app.scoring.score_bases' dtype: twice as fast, within
    ~3e-5 of float64), then in float64 every one within SCREEN_MARGIN of the map's best at any
    α (SCREEN_ALPHAS): the map's top, where a user reads a best placement off it, is exact;
    elsewhere its values are float32's, drawn and never reported. False: all in float64.
    """
    xs, ys, bases = xy_bases(rng_, theta, resolution)
    if not screen:
        return xs, ys, score.parts(bases, cancel=cancel).reshape(len(ys), len(xs), 2)
    parts = score.parts(bases, cancel=cancel, dtype=np.float32)
    totals = parts[:, :1] + parts[:, 1:] * SCREEN_ALPHAS  # (M, len(SCREEN_ALPHAS)): S = S_visited + α S_unvisited
    near_top = np.flatnonzero((totals >= totals.max(axis=0) - SCREEN_MARGIN).any(axis=1))
    parts[near_top] = score.parts(bases[near_top], cancel=cancel)
    return xs, ys, parts.reshape(len(ys), len(xs), 2)


def contour(score: Scorer, surrogate, rng_: BaseRange, theta: float, resolution: int) -> dict:
    """The exact score at the scorer's α over the map, and the surrogate's prediction (None without
    one): {theta_deg, x (R,), y (R,), exact (R, R), predicted (R, R) or None}, as ArmResult.contour."""
    xs, ys, bases = xy_bases(rng_, theta, resolution)
    exact = score(bases).reshape(len(ys), len(xs))
    predicted = None
    if surrogate is not None:
        parts = surrogate.predict(normalise(bases, rng_))
        predicted = scoring.combine(parts, score.settings.alpha).reshape(len(ys), len(xs))
    return {"theta_deg": float(np.degrees(theta)), "x": xs, "y": ys, "exact": exact, "predicted": predicted}
