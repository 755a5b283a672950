"""One placement for a team (issue 20): one base per arm that serves several operators.

Each operator k has its own exact score S_k and its own optimum S_k*. The team's objective at a
base b is, over the operators, either the ``worst`` (the default) of S_k(b) / S_k*, or their
``mean``. It is maximised like the answer (:func:`app.optimize.answer_arm`): on an exact grid of
the arm's range (every operator's scores, so a grid each operator's answer already scored is
reused), then refined exactly from the objective's best local maxima.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app import clearance, scoring
from app import pair as pair_search
from app.base_pose import BasePose
from app.cart_error import CartError
from app.grid import ANSWER_GRID, grid_bases, local_maxima, refine
from app.logs import concatenate
from app.robust import RobustResult, robust_optimum
from app.scorer import Scorer

OBJECTIVES = ("worst", "mean")
STARTS = 3


@dataclass(frozen=True)
class TeamResult:
    """The team's base for one arm, the objective there, and each operator's exact score at it
    against their own optimum."""

    arm: str
    objective: str
    base: BasePose
    value: float  # the objective at the base: a fraction of the operators' own optima
    scores: dict  # operator → exact score at the team base
    own: dict  # operator → exact score at the operator's own optimum
    # With a cart error: the team's robust optimum (app.robust; its values are the objective's,
    # fractions of the own optima) and each operator's exact score at its base.
    robust: RobustResult | None = None
    robust_scores: dict | None = None
    # What the team pair (team_pair) searches: the exact grid (K, 3), the objective there (K,),
    # and the objective as a function ((M, 3) bases → (M,)); not in JSON.
    candidates: np.ndarray | None = field(default=None, repr=False, compare=False)
    candidate_values: np.ndarray | None = field(default=None, repr=False, compare=False)
    objective_at: object = field(default=None, repr=False, compare=False)

    def losses(self, scores: dict | None = None) -> dict:
        """operator → the fraction of their own optimum's score the team base (or the base of
        ``scores``) gives up."""
        scores = self.scores if scores is None else scores
        return {op: 1.0 - scores[op] / self.own[op] for op in scores}

    def to_dict(self) -> dict:
        d = {"objective": self.objective, "base": self.base.to_dict(), "value": self.value,
             "operators": self._operators(self.scores)}
        if self.robust is not None:
            d["robust"] = {**self.robust.to_dict(), "operators": self._operators(self.robust_scores)}
        return d

    def _operators(self, scores: dict) -> dict:
        return {op: {"exact": scores[op], "own_optimum": self.own[op], "loss_pct": 100 * loss}
                for op, loss in self.losses(scores).items()}


def from_answers(arm: str, results: dict, patterns: dict, settings, objective: str = "worst") -> TeamResult:
    """The team's base for ``arm`` from each operator's result (operator → app.arm_result.ArmResult,
    whose refined score is their own optimum) and training pattern (operator → WorkingPattern),
    each operator's exact answer grid reused where the result holds it; with the settings'
    cart error also the team's robust optimum."""
    n = min(ANSWER_GRID, settings.grid)
    grid = grid_bases(settings.ranges[arm], n)
    scorers, own, known = {}, {}, {}
    for op, r in results.items():
        scorers[op] = Scorer(patterns[op], settings, arm)
        own[op] = r.refined.exact
        if r.candidates is not None and len(r.candidates) >= len(grid) and \
                np.array_equal(r.candidates[:len(grid)], grid):
            known[op] = scoring.combine(r.candidate_parts[:len(grid)], settings.alpha)
    return team_placement(arm, scorers, own, settings.ranges[arm], objective, n, known, settings.cart_error)


def objective_values(ratios: np.ndarray, objective: str) -> np.ndarray:
    """(M,) the team objective of (K, M) ratios S_k / S_k*."""
    if objective == "worst":
        return ratios.min(axis=0)
    if objective == "mean":
        return ratios.mean(axis=0)
    raise ValueError(f"team objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")


def team_placement(arm: str, scorers: dict, own: dict, rng_, objective: str = "worst", n: int = 32,
                   grid_scores: dict | None = None, cart_error: CartError | None = None) -> TeamResult:
    """The team's base for ``arm``. scorers: operator → exact score function ((M, 3) bases →
    (M,)); own: operator → that operator's own optimum score (> 0); rng_: the arm's BaseRange;
    n: grid points per axis; grid_scores: operator → (n³,) exact scores on
    ``app.grid_bases(rng_, n)`` where known (else they are computed); cart_error: also
    the team's robust optimum, the base whose worst objective over that error is highest."""
    objective_values(np.zeros((1, 1)), objective)  # validates the name before any scoring
    if not scorers:
        raise ValueError("a team placement needs at least one operator")
    bad = [op for op, s in own.items() if not s > 0]
    if bad:
        raise ValueError(f"{arm} arm: the own optimum of {', '.join(bad)} scores 0: nothing is reachable there")
    ops = list(scorers)
    grid = grid_bases(rng_, n)
    known = grid_scores or {}
    ratios = np.stack([(known[op] if op in known else scorers[op](grid)) / own[op] for op in ops])
    values = objective_values(ratios, objective)

    def team_score(bases):
        return objective_values(np.stack([scorers[op](bases) / own[op] for op in ops]), objective)

    best, best_value = None, -np.inf
    for i in local_maxima(values, (n,) * 3, STARTS):
        b, v = refine(team_score, grid[i], rng_, n)
        if v > best_value:
            best, best_value = b, v
    scores = {op: float(scorers[op](best[None])[0]) for op in ops}
    robust, robust_scores = None, None
    if cart_error is not None:
        robust = robust_optimum(team_score, grid, values, (n,) * 3, rng_, cart_error, best)
        robust_scores = {op: float(scorers[op](robust.base.to_array()[None])[0]) for op in ops}
    return TeamResult(arm, objective, BasePose.from_array(best), float(best_value), scores,
                      {op: float(own[op]) for op in ops}, robust, robust_scores, grid, values, team_score)


@dataclass
class TeamPair:
    """Both arms for a team: the pair search (app.pair.search_pair) on the sum of the arms' team
    objectives, with the clearance kept over every operator's recording. ``pair`` holds the
    bases and, as its scores, each arm's objective there (fractions of the own optima);
    ``scores`` and ``own``: arm → operator → exact score at the pair's base and at the
    operator's own optimum; ``clearance``: operator → app.clearance.PairReplay.summary() of
    that operator's recording at the pair (their own times)."""

    objective: str
    pair: object  # app.pair_result.PairResult
    scores: dict
    own: dict
    clearance: dict

    def losses(self) -> dict:
        """arm → operator → the fraction of their own optimum the pair's base gives up."""
        return {arm: {op: 1.0 - v / self.own[arm][op] for op, v in ops.items()} for arm, ops in self.scores.items()}

    def to_dict(self) -> dict:
        d = self.pair.to_dict()
        losses = self.losses()
        d["objective"] = self.objective
        d["operators"] = {arm: {op: {"exact": self.scores[arm][op], "own_optimum": self.own[arm][op],
                                     "loss_pct": 100 * losses[arm][op]} for op in self.scores[arm]}
                          for arm in self.scores}
        # The search's own summary is on the recordings laid end to end: give the closest
        # operator's instead, in that operator's time.
        closest = min(self.clearance, key=lambda op: self.clearance[op]["min_clearance_m"])
        d["clearance"] = {**self.clearance[closest], "operator": closest}
        d["clearance_by_operator"] = self.clearance
        return d


def team_pair(teams: dict, patterns: dict, trajectories: dict, settings, progress=None, cancel=None) -> TeamPair:
    """One pair of bases for a team. teams: arm → TeamResult of both arms (team_placement, with
    its grid); patterns: operator → arm → the training WorkingPattern; trajectories:
    operator → arm → the training app.logs.Trajectory (world frame).

    The pair maximises the sum of the two arms' objectives under the settings' constraints,
    with the clearance over every operator's recording: their aligned samples are laid end to
    end (app.logs.concatenate), so the search checks each operator's motion as its own.
    """

    ops = list(teams["left"].own)
    if set(ops) != set(teams["right"].own) or set(ops) - set(trajectories):
        raise ValueError("a team pair needs both arms' team placements and recordings of the same operators")
    aligned, whose, t_own = {"left": [], "right": []}, [], []
    for op in ops:
        tl, tr = trajectories[op]["left"], trajectories[op]["right"]
        il, ir = clearance.align(tl.t, tr.t)
        for arm, tj, idx in (("left", tl, il), ("right", tr, ir)):
            # Both arms on the left's times, so that the laid-end-to-end recordings pair sample by sample.
            aligned[arm].append(type(tj)(t=np.asarray(tl.t, dtype=float)[il], positions=tj.positions[idx],
                                         rotations=tj.rotations[idx]))
        whose += [op] * len(il)
        t_own.append(np.asarray(tl.t, dtype=float)[il])
    combined = {arm: concatenate(aligned[arm]) for arm in aligned}
    t_own = np.concatenate(t_own)

    def where(k, replayed):
        return f"in {whose[k]}'s recording at {t_own[k]:.1f} s"

    def lost_in_words(lost, total):
        return f"{100 * lost:.2f} percentage points of the arms' summed objective ({100 * lost / total:.1f} %)"

    sides = {arm: pair_search.Side(t.base.to_array(), t.value, t.candidates, t.candidate_values, t.objective_at)
             for arm, t in teams.items()}
    result = pair_search.search_pair(sides, combined, settings, progress, cancel, where=where,
                                     lost_in_words=lost_in_words, optima="The team's bases of the two arms")
    scores = {arm: {op: float(Scorer(patterns[op][arm], settings, arm)(result.bases[arm][None])[0])
                    for op in ops} for arm in ("left", "right")}
    by_op = {op: clearance.pair_replay(trajectories[op]["left"], trajectories[op]["right"], result.bases["left"],
                                       result.bases["right"], settings.base_z, settings.replay_threshold,
                                       inside=settings.clearance_inside, min_shaft_distance=settings.min_shaft_distance,
                                       tilts={arm: settings.tilt(arm) for arm in ("left", "right")},
                                       models=settings.models()).summary()
             for op in ops}
    return TeamPair(teams["left"].objective, result, scores, {arm: dict(teams[arm].own) for arm in teams}, by_op)
