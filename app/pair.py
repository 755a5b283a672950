"""Both arms together: the placement of the pair that maximises S_left + S_right subject to
the arms' clearance over the recording, the ports' separation and the allowed port regions.

Each arm's optimisation (:func:`app.optimize.optimize_arm`) leaves the exact scores of its
grid candidates. The pair search takes each arm's best PAIR_TOP of them plus its refined
optimum, orders every pair by its summed score, and walks down that order until a pair meets
every constraint: the separation and the regions are checked on all pairs at once, the
clearance by a compiled kernel on a search set of samples (those where the unconstrained
optimum comes closest, and an even spread), and the first pair that passes is then checked on
every sample of the recording. A sample where it fails joins the search set and the walk goes
on, so the answer is exact about the constraints on the whole recording. The best feasible
pair is then refined locally, one arm at a time, under the same checks.

With every constraint met by the two single-arm optima, the pair is those optima, unchanged.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from app import checks, clearance, scoring
from app.base_pose import BasePose
from app.cart_error import CartError
from app.maps import xy_bases
from app.pair_checks import (
    REFINE_POINTS,
    REFINE_ROUNDS,
    Arm,
    Search,
    constraint_violations,
    pair_clearance,
    search_samples,
)
from app.pair_result import PairResult
from app.pair_tolerance import pair_tolerance
from app.progress import DONE, Progress
from app.scorer import Scorer
from app.settings import Settings

PAIR_TOP = 200  # candidates per arm by score …
PAIR_CELLS = (8, 8, 4)  # … plus the best in each cell of the range (X, Y, Θ): the top ones cluster at the optimum
FOOTPRINT_MOMENTS = 40


def candidate_indices(bases: np.ndarray, total: np.ndarray, rng_, top: int = PAIR_TOP,
                      cells=PAIR_CELLS) -> np.ndarray:
    """Indices of an arm's pair candidates among its exactly scored bases (K, 3) with scores
    (K,): the ``top`` best, then the best of each cell of a cells-grid over the range, so that
    bases far from the single-arm optimum are there when the constraints push the arms apart."""
    order = np.argsort(-total, kind="stable")
    lo, hi = np.array(rng_.lower), np.array(rng_.upper)
    ijk = np.clip(((bases - lo) / (hi - lo) * cells).astype(int), 0, np.array(cells) - 1)
    cell = np.ravel_multi_index(ijk.T, cells)[order]
    _, first = np.unique(cell, return_index=True)
    picked = np.concatenate([order[:top], order[np.sort(first)]])
    _, keep = np.unique(picked, return_index=True)
    return picked[np.sort(keep)]


@dataclass
class Side:
    """One arm's input to the pair search: its unconstrained optimum (3,) and its value there,
    its exactly scored candidate bases (K, 3) with their values (K,), and the exact value
    function ((M, 3) bases → (M,)) the refinement uses. The values are what the pair's sum
    adds up: an operator's score at α, or a team's objective (app.team)."""

    optimum: np.ndarray
    optimum_value: float
    candidates: np.ndarray
    values: np.ndarray
    value: object


def optimize_pair(results: dict, patterns: dict, trajectories: dict, settings: Settings, progress=None,
                  cancel=None, top: int = PAIR_TOP) -> PairResult:
    """The best placement of both arms under the settings' pair constraints.

    results: arm → app.arm_result.ArmResult (with its exact candidates); patterns: arm → the
    training WorkingPattern it was optimised on; trajectories: arm → the training
    app.logs.Trajectory (world frame; the two are aligned in time, clearance.align).
    Scores are exact, at settings.alpha, which may differ from the arms' own (the exact grid
    parts serve every α; each arm's unconstrained optimum is then its grid optimum there).
    """
    s = settings
    sides = {}
    for arm in ("left", "right"):
        r, scorer = results[arm], Scorer(patterns[arm], s, arm)
        optimum = r.optimum_at(s.alpha).to_array()
        sides[arm] = Side(optimum, float(scorer(optimum[None])[0]), r.candidates,
                          scoring.combine(r.candidate_parts, s.alpha), scorer)
    return search_pair(sides, trajectories, s, progress, cancel, top)


def search_pair(sides: dict, trajectories: dict, settings: Settings, progress=None, cancel=None,
                top: int = PAIR_TOP, where=None, lost_in_words=None, optima="The single-arm optima",
                error=None) -> PairResult:
    """The pair of bases with the highest summed value (arm → :class:`Side`) that meets the
    settings' pair constraints over the aligned ``trajectories`` (arm → app.logs.Trajectory).

    where(k, replayed): aligned sample k of a replayed pair (clearance.PairReplay) in words for
    the messages (default "at T s");
    lost_in_words(lost, unconstrained total): what the constraints cost, in words (default:
    "L of the summed score (P %)"); optima: what the sides' optima are, to begin a sentence;
    error: an app.cart_error.CartError over which every constraint must hold (:meth:`Search.static_ok`,
    :meth:`Search.holds_under_error`); the result then has no tolerance (the error set is its own).
    """
    t_start, timings, s = time.perf_counter(), {}, settings
    report = (lambda f: progress(Progress("pair", "search", f))) if progress is not None else (lambda f: None)
    report(0.0)
    il, ir = clearance.align(trajectories["left"].t, trajectories["right"].t)
    scorers = {arm: side.value for arm, side in sides.items()}
    regions = {arm: s.port_region(arm) for arm in ("left", "right")}

    arms = {}
    for arm, index in (("left", il), ("right", ir)):
        side = sides[arm]
        best = candidate_indices(side.candidates, side.values, s.ranges[arm], top)
        bases = np.vstack([np.asarray(side.optimum, dtype=float)[None], side.candidates[best]])
        scores = np.concatenate([[side.optimum_value], side.values[best]])
        arms[arm] = Arm(arm, trajectories[arm], index, bases, scores, s)
    left, right = arms["left"], arms["right"]
    search = Search(left, right, s, regions, error)
    if where is not None:
        search.where = where
    unconstrained = {"left": left.bases[0], "right": right.bases[0],
                     "scores": {"left": float(left.scores[0]), "right": float(right.scores[0])}}
    constraints = {"clearance_m": s.clearance, "port_separation_m": s.port_separation, "inside": s.clearance_inside,
                   "port_regions": {arm: regions[arm].to_list() for arm in regions}}

    # The unconstrained pair: what it violates, and the samples where it comes closest.
    t0 = time.perf_counter()
    free = search.full(left.bases[0], right.bases[0])
    violations = constraint_violations(search, free, left.bases[0], right.bases[0])
    search.use_samples(search_samples(free.distance.distance))
    if error is not None and not violations:
        violations = _violations_under_error(search, left.bases[0], right.bases[0], error)
    timings["unconstrained_check"] = time.perf_counter() - t0
    report(0.1)

    t0 = time.perf_counter()
    if not violations:
        bases = {"left": left.bases[0], "right": right.bases[0]}
        message = f"{optima} already meet every constraint: the pair is those bases, nothing given up."
        result = PairResult(True, bases, dict(unconstrained["scores"]), unconstrained, [], free.summary(),
                            constraints, message, 1)
        timings["search"] = time.perf_counter() - t0
        return _finish(result, search, timings, t_start, progress, scorers)

    pairs = _ranked_pairs(search, left, right)
    k = search.first_feasible(pairs, cancel)
    timings["search"] = time.perf_counter() - t0
    report(0.7)
    if k is None:
        message = _infeasible_message(search, len(left.bases) * len(right.bases), len(pairs))
        result = PairResult(False, {"left": left.bases[0], "right": right.bases[0]}, dict(unconstrained["scores"]),
                            unconstrained, violations, free.summary(), constraints, message, search.checked)
        return _finish(result, search, timings, t_start, progress, scorers)

    # Refine one arm at a time with the other fixed, under the same checks.
    t0 = time.perf_counter()
    best = _refine_pair(search, arms, scorers, s, pairs[k], cancel)
    timings["refine"] = time.perf_counter() - t0
    bases = {arm: best[arm][0] for arm in best}
    scores = {arm: best[arm][1] for arm in best}
    final = search.full(bases["left"], bases["right"])
    free_total = sum(unconstrained["scores"].values())
    lost_words = (lost_in_words or _lost_in_words)(free_total - sum(scores.values()), free_total)
    message = (f"{optima} violate {'; '.join(violations)}. The best pair that meets every "
               f"constraint gives up {lost_words}.")
    result = PairResult(True, bases, scores, unconstrained, violations, final.summary(), constraints, message,
                        search.checked)
    return _finish(result, search, timings, t_start, progress, scorers)


def _ranked_pairs(search: Search, left: Arm, right: Arm) -> np.ndarray:
    """(P, 2) candidate index pairs that keep the separation and the regions, best summed score first."""
    i_left, j_right = np.meshgrid(np.arange(len(left.bases)), np.arange(len(right.bases)), indexing="ij")
    i_left, j_right = i_left.ravel(), j_right.ravel()
    # The regions per candidate, the separation per pair: (K + L) region checks instead of 2 K L.
    keep = (search.in_region("left", left.bases)[i_left] & search.in_region("right", right.bases)[j_right]
            & search.separated(left.bases[i_left], right.bases[j_right]))
    i_left, j_right = i_left[keep], j_right[keep]
    ranked = np.argsort(-(left.scores[i_left] + right.scores[j_right]), kind="stable")
    return np.column_stack([i_left[ranked], j_right[ranked]])


def _violations_under_error(search: Search, base_left, base_right, error: CartError) -> list[str]:
    """What the pair of bases violates with both arms anywhere on their cart-error sets."""
    off = f"{error.radius_m * 100:g} cm and ±{error.theta_deg:g}° off their marks"
    out = []
    if not search.static_ok(base_left[None], base_right[None])[0]:
        out.append(f"the port separation or the regions {off}")
    if not search.holds_under_error(base_left, base_right):
        out.append(f"the clearance {off}")
    return out


def _refine_pair(search: Search, arms: dict, scorers: dict, s: Settings, start, cancel) -> dict:
    """From the first feasible pair (start: its candidate indices), each arm refined in turn on a
    shrinking local grid with the other fixed, every move checked: arm → (base (3,), value)."""
    left, right = arms["left"], arms["right"]
    i, j = start
    best = {"left": (left.bases[i], float(left.scores[i])), "right": (right.bases[j], float(right.scores[j]))}
    steps = {arm: (np.array(s.ranges[arm].upper) - np.array(s.ranges[arm].lower)) / max(s.grid - 1, 1)
             for arm in best}
    for _ in range(REFINE_ROUNDS):
        for arm, other in (("left", "right"), ("right", "left")):
            base, score = best[arm]
            axes = [np.clip(np.linspace(b - h, b + h, REFINE_POINTS), lo, hi) for b, h, lo, hi in
                    zip(base, steps[arm], s.ranges[arm].lower, s.ranges[arm].upper)]
            local = np.unique(np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3), axis=0)
            local_scores = scorers[arm](local)
            better = local_scores > score
            if not better.any():
                continue
            local, local_scores = local[better], local_scores[better]
            o = np.argsort(-local_scores, kind="stable")
            local, local_scores = local[o], local_scores[o]
            fixed = np.repeat(best[other][0][None], len(local), axis=0)
            bl, br = (local, fixed) if arm == "left" else (fixed, local)
            ok = search.static_ok(bl, br)
            if not ok.any():
                continue
            local, local_scores = local[ok], local_scores[ok]
            new = arms[arm].add(local, local_scores)
            fixed_index = i if other == "left" else j
            cand = np.column_stack([np.full(len(new), fixed_index), new]) if arm == "right" else \
                np.column_stack([new, np.full(len(new), fixed_index)])
            m = search.first_feasible(cand, cancel)
            if m is not None:
                best[arm] = (arms[arm].bases[new[m]], float(local_scores[m]))
                if arm == "left":
                    i = new[m]
                else:
                    j = new[m]
        for arm in steps:
            steps[arm] = steps[arm] * 2.0 / (REFINE_POINTS - 1)
    return best


def _lost_in_words(lost: float, total: float) -> str:
    return f"{lost:.1f} of the summed score ({100 * lost / total if total else 0.0:.1f} %)"


def _finish(result: PairResult, search: Search, timings: dict, t_start: float, progress, scorers) -> PairResult:
    """Footprints, range-limit warnings, the tolerance and timings of a result; the progress stage ends."""
    if result.feasible and result.unconstrained_violations:  # the single-arm optima are warned about already
        for arm, b in result.bases.items():
            result.limit_warnings += checks.range_limit_warnings(arm, BasePose.from_array(b), search.s,
                                                                 "the pair placement's")
    n = search.n_aligned
    moments = np.linspace(0, n - 1, min(n, FOOTPRINT_MOMENTS)).astype(int)
    for arm in (search.left, search.right):
        base = result.bases[arm.arm]
        q = arm.q(base, arm.index[moments])
        result.footprints[arm.arm] = arm.capsules.segments(q, base, search.s.base_z, tilt=arm.tilt)
    if result.feasible and search.error is None:
        t0 = time.perf_counter()
        result.tolerance = pair_tolerance(search, result.bases, result.scores, scorers, search.s.tolerance_levels)
        timings["tolerance"] = time.perf_counter() - t0
    result.timings_s = {**timings, "total": time.perf_counter() - t_start}
    if progress is not None:
        progress(Progress("pair", "search", 1.0))
        progress(Progress("pair", DONE, 1.0))
    return result


def _infeasible_message(search: Search, n_pairs: int, n_static: int) -> str:
    s = search.s
    if n_static == 0:
        what = []
        if s.port_separation > 0:
            what.append(f"ports {s.port_separation * 100:.1f} cm apart")
        return (f"No feasible pair: among the {n_pairs:,} candidate pairs none has "
                f"{' inside the port regions and '.join(what) or 'both ports inside their regions'}; "
                "the separation or the regions bind. Widen the ranges or regions, or lower the separation.")
    return (f"No feasible pair: {n_static:,} of the {n_pairs:,} candidate pairs meet the separation and the "
            f"regions, and none of them keeps {s.clearance * 100:.1f} cm of clearance between the arms over the "
            "whole recording; the clearance binds. Lower it, or widen the ranges.")


#: The score maps' collision shading (:func:`collision_map`): this many bases per axis, checked at
#: this many moments spread evenly over the recording.
COLLISION_MAP_RESOLUTION = 25
COLLISION_MOMENTS = 100


def collision_map(arm_name: str, trajectories: dict, index: dict, other_base, settings: Settings, samples,
                  theta: float, resolution: int = COLLISION_MAP_RESOLUTION):
    """The smallest clearance [m] between arm ``arm_name`` at each base of its map at Θ ``theta``
    [rad] (app.maps.xy_bases) and the other arm at ``other_base`` (3,), over the aligned
    ``samples`` of their recordings (trajectories: arm → Trajectory; index: arm → its
    clearance.align indices): (xs, ys, clearance (R, R)). For the dashboard's score-map shading;
    the compiled kernel, no early stop."""
    other_name = "right" if arm_name == "left" else "left"
    xs, ys, bases = xy_bases(settings.ranges[arm_name], theta, resolution)
    arm = Arm(arm_name, trajectories[arm_name], index[arm_name], bases, np.zeros(len(bases)), settings)
    other = Arm(other_name, trajectories[other_name], index[other_name], np.asarray(other_base, dtype=float)[None],
                 np.zeros(1), settings)
    samples = np.asarray(samples, dtype=int)
    for a in (arm, other):
        a.use_samples(samples)
    pairs = np.column_stack([np.arange(len(bases)), np.zeros(len(bases), dtype=int)])
    values = pair_clearance(arm.segments(pairs[:, 0]), other.segments([0]),
                             (arm.capsules.radius, other.capsules.radius), pairs, -np.inf)
    return xs, ys, values.reshape(len(ys), len(xs))
