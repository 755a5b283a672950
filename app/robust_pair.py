"""Both arms robust to the cart error (issue 20): the pair search on each arm's worst exact score
over its error set, every constraint held over both error sets (:func:`robust_pair`)."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from app import clearance, robust, scoring
from app.grid import ANSWER_GRID, grid_bases
from app.pair import Side, search_pair
from app.pair_checks import Arm, Search, error_points, search_samples, worst_clearance
from app.pair_result import PairResult, RobustPair
from app.pair_tolerance import pair_tolerance, tolerance_samples
from app.scorer import Scorer
from app.settings import Settings


def robust_pair(results: dict, patterns: dict, trajectories: dict, settings: Settings, nominal: PairResult,
                cancel=None) -> RobustPair:
    """Both arms robust to the settings' cart error: :func:`search_pair` on each arm's worst exact
    score over its error set (app.robust: the grid's minimum filter for the candidates, the exact
    worst over the search set for the start, the arm's robust base, and the refinement), with the
    separation, the regions and the clearance checked over both error sets. results and
    patterns as :func:`optimize_pair`; nominal: the nominal pair it is compared with."""
    s, error = settings, settings.cart_error
    if error is None:
        raise ValueError("a robust pair needs a cart error (robust_radius, robust_theta_deg)")
    n = min(ANSWER_GRID, s.grid)
    sides, scorers = {}, {}
    for arm in ("left", "right"):
        r, score = results[arm], Scorer(patterns[arm], s, arm)
        grid = grid_bases(s.ranges[arm], n)
        known = r.candidates is not None and len(r.candidates) >= len(grid) and np.array_equal(r.candidates[:len(grid)],
                                                                                              grid)
        total = scoring.combine(r.candidate_parts[:len(grid)], s.alpha) if known else score(grid)
        value = robust.WorstCase(score, error)
        start = (r.robust.base.to_array() if r.robust is not None and r.robust.error == error
                 else robust.robust_optimum(score, grid, total, (n,) * 3, s.ranges[arm], error,
                                            r.optimum_at(s.alpha).to_array()).base.to_array())
        sides[arm] = Side(start, float(value(start[None])[0]), grid,
                          robust.filtered_worst(total, (n,) * 3, s.ranges[arm], error), value)
        scorers[arm] = score
    result = search_pair(sides, trajectories, s, cancel=cancel, optima="The arms' robust bases", error=error,
                         lost_in_words=lambda lost, total: f"{lost:.1f} of the summed worst-case score "
                                                           f"({100 * lost / total if total else 0.0:.1f} %)")
    report = error.offsets(robust.REPORT_RING, robust.REPORT_RINGS, robust.REPORT_THETAS)
    at = lambda arm, b: (float(scorers[arm](np.asarray(b)[None])[0]),  # noqa: E731
                         float(robust.worst(scorers[arm], b, report)[0]))
    mine = {arm: at(arm, result.bases[arm]) for arm in scorers}
    theirs = {arm: at(arm, nominal.bases[arm]) for arm in scorers}
    if result.feasible:
        # How far off the robust pair may be with the score on its marks as the reference: the
        # constraints hold over the cart error by construction; the score's level may bind first.
        t0 = time.perf_counter()
        result = replace(result, tolerance=pair_tolerance(nominal_search(trajectories, result.bases, s),
                                                          result.bases, {a: v[0] for a, v in mine.items()},
                                                          scorers, s.tolerance_levels, error))
        result.timings_s["tolerance"] = time.perf_counter() - t0
    holds = nominal.feasible and _holds_under_error(trajectories, nominal.bases, s, error)
    # Where none is robust: how far the clearance would have to come down for the nominal pair.
    below = (clearance_under_error(trajectories, nominal.bases, s, error)
             if not result.feasible and nominal.feasible and s.clearance is not None else None)
    return RobustPair(error, result, {a: v[0] for a, v in mine.items()}, {a: v[1] for a, v in mine.items()},
                      {a: v[0] for a, v in theirs.items()}, {a: v[1] for a, v in theirs.items()}, holds, below)


def _holds_under_error(trajectories: dict, bases: dict, settings: Settings, error) -> bool:
    """Whether a pair of bases (arm → (3,)) keeps the separation, the regions and the clearance over
    both arms' cart-error sets, checked as the robust search checks them."""
    search = nominal_search(trajectories, bases, settings, error)
    bl, br = (np.asarray(bases[arm], dtype=float) for arm in ("left", "right"))
    return bool(search.static_ok(bl[None], br[None])[0]) and search.holds_under_error(bl, br)


def nominal_search(trajectories: dict, bases: dict, settings: Settings, error=None) -> Search:
    """The constraint checks of one pair of bases (arm → (3,)), searching on the samples where
    it comes closest; over a cart error's sets with ``error``."""
    il, ir = clearance.align(trajectories["left"].t, trajectories["right"].t)
    arms = [Arm(arm, trajectories[arm], index, np.asarray(bases[arm], dtype=float)[None], np.zeros(1), settings)
            for arm, index in (("left", il), ("right", ir))]
    search = Search(*arms, settings, {arm: settings.port_region(arm) for arm in ("left", "right")}, error)
    search.use_samples(search_samples(search.full(bases["left"], bases["right"]).distance.distance))
    return search


def clearance_under_error(trajectories: dict, bases: dict, settings: Settings, error) -> float:
    """The smallest clearance [m] of a pair of bases (arm → (3,)) with each arm anywhere on its
    cart error's points (:func:`error_points`), over the recording: the worst combination on the
    samples where the pair comes closest and a spread, then on every sample."""
    search = nominal_search(trajectories, bases, settings)
    return worst_clearance(search, error_points(bases["left"], error), error_points(bases["right"], error),
                            tolerance_samples(search, bases))
