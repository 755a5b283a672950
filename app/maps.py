"""Score maps: a score, or the two arms' clearance, over an X–Y grid of an arm's base range at one Θ.

One layout for every map: ``xs`` (R,) and ``ys`` (R,) [m] along the range, values (R, R) with rows
following y (``values[j, i]`` at ``(xs[i], ys[j])``), as contour plots and images take them. The
optimisation's contour (:func:`contour`) and the dashboard's live maps (:func:`score_map`) come
from here, and their collision shading (app.pair.collision_map) is laid out by :func:`xy_bases`.
"""

from __future__ import annotations

from dataclasses import dataclass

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


@dataclass(frozen=True)
class ScoreMap:
    """A live score map (:func:`score_map`): axes xs, ys (R,) [m]; parts (R, R, 2), both parts of the
    score at each base (any α is ``scoring.combine(parts, α)``); exact (R, R) bool, the bases whose
    parts are float64's (the others a float32 screen's, drawn and never reported); and the scorer
    it sums the poses of, from which a map of another box is updated."""

    xs: np.ndarray
    ys: np.ndarray
    parts: np.ndarray
    exact: np.ndarray
    score: Scorer


def score_map(score: Scorer, rng_: BaseRange, theta: float, resolution: int, cancel=None, screen: bool = True,
              previous: ScoreMap | None = None) -> ScoreMap:
    """Both parts of the score over the map.

    screen: every base in float32 (app.scoring.score_bases' dtype: twice as fast, within ~3e-5 of
    float64), then in float64 every one within SCREEN_MARGIN of the map's best at any α
    (SCREEN_ALPHAS): the map's top, where a user reads a best placement off it, is exact. False:
    all in float64.

    previous: the same map of another box (the same bases, settings and recording; the pattern's
    clusters reused: app.pattern.analyze's reuse). A score is a sum over poses: where the two
    patterns share most poses (:func:`pose_change`), the map is the previous one less the poses
    that left and plus those that entered (in float64), its top then re-checked as above.
    """
    xs, ys, bases = xy_bases(rng_, theta, resolution)
    change = None
    if previous is not None and np.array_equal(previous.xs, xs) and np.array_equal(previous.ys, ys):
        change = pose_change(previous.score, score)
    if change is None:
        parts = score.parts(bases, cancel=cancel, dtype=np.float32 if screen else np.float64)
        exact = np.full(len(bases), not screen)
    else:
        left, entered, scale = change
        parts = previous.parts.reshape(-1, 2) - _parts(previous.score, left, bases, cancel)
        parts[:, 0] *= scale
        parts += _parts(score, entered, bases, cancel)
        exact = previous.exact.ravel().copy()
    if not exact.all():
        totals = parts[:, :1] + parts[:, 1:] * SCREEN_ALPHAS  # (M, len(SCREEN_ALPHAS)): S = S_visited + α S_unvisited
        near_top = (totals >= totals.max(axis=0) - SCREEN_MARGIN).any(axis=1) & ~exact
        parts[near_top] = score.parts(bases[near_top], cancel=cancel)
        exact |= near_top
    shape = (len(ys), len(xs))
    return ScoreMap(xs, ys, parts.reshape(*shape, 2), exact.reshape(shape), score)


def _parts(score: Scorer, poses: np.ndarray, bases: np.ndarray, cancel) -> np.ndarray:
    """(M, 2) float64: the parts of the score of ``bases`` over the poses ``poses`` (indices) alone."""
    if len(poses) == 0:
        return np.zeros((len(bases), 2))
    return score.only(poses).parts(bases, cancel=cancel)


def pose_change(before: Scorer, after: Scorer):
    """How the poses of ``after`` differ from those of ``before``: (left (K,) indices into before's
    poses, entered (L,) into after's, scale: the factor of the visited weights they share), or None
    where a map of ``before`` is no start for one of ``after``: other clusters, samples, settings
    or weights, or more than half the poses changed (scoring them would cost the whole screen).

    A pose is its voxel's lattice index and its place among the voxel's poses: with the same
    clusters (WorkingPattern.clusters_of) that is the same position and rotation in any box.
    """
    a, b = before.pattern, after.pattern
    if a is None or b is None or not a.clusters_of or a.clusters_of != b.clusters_of:
        return None
    if not _scored_alike(before, after):
        return None
    _, in_a, in_b = np.intersect1d(_pose_keys(a), _pose_keys(b), assume_unique=True, return_indices=True)
    left = np.setdiff1d(np.arange(len(a.rep_voxel)), in_a)
    entered = np.setdiff1d(np.arange(len(b.rep_voxel)), in_b)
    if 2 * (len(left) + len(entered)) >= len(b.rep_voxel):
        return None
    if not all(np.array_equal(getattr(a, name)[in_a], getattr(b, name)[in_b])
               for name in ("rep_visited", "rep_positions", "rep_rotations")):
        return None  # guards the construction: shared poses are the very same
    wa, wb, visited = before.weights[in_a], after.weights[in_b], a.rep_visited[in_a]
    scale = float(wb[visited][0] / wa[visited][0]) if visited.any() and wa[visited][0] > 0 else 1.0
    if not (np.allclose(wb[visited], scale * wa[visited], rtol=1e-12, atol=0)
            and np.array_equal(wb[~visited], wa[~visited])):
        return None
    return left, entered, scale


def _scored_alike(before: Scorer, after: Scorer) -> bool:
    """Whether the two score a pose alike (what Scorer.parts scores with besides the poses and their
    weights), and lay their poses voxel by voxel, as analyze does."""
    s, t = before.settings, after.settings
    tilts = (before.tilt is None and after.tilt is None) or (
        before.tilt is not None and after.tilt is not None and np.array_equal(before.tilt, after.tilt))
    return ((s.base_z, s.min_shaft_distance) == (t.base_z, t.min_shaft_distance) and before.model == after.model
            and tilts and all(np.all(np.diff(p.rep_voxel) >= 0) for p in (before.pattern, after.pattern)))


def _pose_keys(wp) -> np.ndarray:
    """(N,) one per representative pose, comparable and sortable: its voxel's lattice index and its
    rank among the voxel's poses (rep_voxel is sorted)."""
    rank = np.arange(len(wp.rep_voxel)) - np.searchsorted(wp.rep_voxel, wp.rep_voxel)
    rows = np.column_stack([wp.workspace.lattice_index()[wp.rep_voxel], rank]).astype(np.int64)
    return rows.view([(f"f{i}", np.int64) for i in range(4)]).ravel()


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
