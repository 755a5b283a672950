"""One optimisation for the CLI, the dashboard and studies: the answer first, the paper after.

:func:`optimize` places the arms of an operator's working patterns:

1. **The answer** (seconds): each arm's exact optimum (:func:`app.optimize.answer_arm`: an
   exact coarse grid, refined exactly) and, with both arms, the pair under the clearance and
   port constraints (:func:`app.pair.optimize_pair`). ``on_answer`` receives it at once; with a
   cart error the pair robust to it follows (:func:`app.pair.robust_pair`, ``PairResult.robust``),
   and ``on_answer`` receives the answer again with it: it is the recommendation
   (app.recommendation).
2. **The paper's surrogates** (unless ``surrogates=False``): sampling, LASSO, SVR and the MLP
   (Table I), the surrogate optimum, the exact grid check and the test-task comparison
   (:func:`app.optimize.optimize_arms`). The recommendation stays exact: the best of the
   answer and of the surrogate pipeline's refinements; the pair is searched again only if an
   arm's optimum moved.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from app import optimize as opt
from app import pair as pair_search
from app.optimize import ArmResult
from app.pair import PairResult
from app.progress import DONE, Progress
from app.settings import Settings


@dataclass
class Placement:
    """What an optimisation gives: arm → ArmResult, the pair (both arms with settings.pair) or
    None, and whether it is final (``complete``) or the answer with the surrogates still to
    come. Whether an arm's surrogates ran: ``ArmResult.surrogates``."""

    arms: dict[str, ArmResult]
    pair: PairResult | None = None
    complete: bool = False
    timings_s: dict = field(default_factory=dict)  # answer, surrogates, pair, total [s]


def optimize(patterns: dict, trajectories: dict, settings: Settings, progress=None, cancel=None, on_answer=None,
             surrogates: bool = True, workers: int = 2) -> Placement:
    """Place the arms of ``patterns`` (arm → (training WorkingPattern, test pattern or None)).

    trajectories: arm → the training app.logs.Trajectory in the world frame (the pair's
    clearance replays it; needed only when both arms are placed together). progress gets
    :class:`app.progress.Progress` events of tasks "<arm>" and "pair"; cancel() returning True stops
    with :class:`app.errors.Cancelled`. on_answer(Placement) is called with the answer
    before the surrogates start. workers: arms optimised side by side in the surrogate stage.
    """
    t0 = time.perf_counter()
    both = settings.pair and set(patterns) == {"left", "right"}
    answers = {arm: opt.answer_arm(arm, wp, settings, progress, cancel) for arm, (wp, _) in patterns.items()}
    t_arms = time.perf_counter()
    pair = _pair(answers, patterns, trajectories, settings, progress, cancel) if both else None
    timings = {"answer_arms": t_arms - t0, "answer_pair": time.perf_counter() - t_arms}
    timings["answer"] = time.perf_counter() - t0
    if on_answer is not None:
        on_answer(Placement(answers, pair, complete=not surrogates, timings_s=dict(timings)))
    # The pair robust to the cart error comes after the answer (seconds more), before the surrogates.
    pair = _robust(pair, answers, patterns, trajectories, settings, progress, cancel, timings)
    if on_answer is not None and surrogates and pair is not None and pair.robust is not None:
        on_answer(Placement(answers, pair, complete=False, timings_s=dict(timings)))
    if not surrogates:
        timings["total"] = time.perf_counter() - t0
        for arm in answers if progress is not None else ():
            progress(Progress(arm, DONE, 1.0))
        return Placement(answers, pair, complete=True, timings_s=timings)
    t1 = time.perf_counter()
    results = opt.optimize_arms(patterns, settings, progress=progress, cancel=cancel, workers=workers,
                                answers=answers)
    timings["surrogates"] = time.perf_counter() - t1
    if both and any(_moved(answers[arm], results[arm]) for arm in results):
        t2 = time.perf_counter()
        pair = _pair(results, patterns, trajectories, settings, progress, cancel)
        timings["pair_again"] = time.perf_counter() - t2
        pair = _robust(pair, results, patterns, trajectories, settings, progress, cancel, timings)
    timings["total"] = time.perf_counter() - t0
    return Placement(results, pair, complete=True, timings_s=timings)


def _pair(results, patterns, trajectories, settings, progress, cancel) -> PairResult:
    return pair_search.optimize_pair(results, {arm: p[0] for arm, p in patterns.items()},
                                     {arm: trajectories[arm] for arm in results}, settings, progress, cancel)


def _robust(pair, results, patterns, trajectories, settings, progress, cancel, timings) -> PairResult | None:
    """The pair with its robust pair (PairResult.robust) where the settings have a cart error."""
    if pair is None or settings.cart_error is None:
        return pair
    t0 = time.perf_counter()
    if progress is not None:
        progress(Progress("pair", "robust pair", 1.0))  # the bar has the pair's share full: the status says it
    robust = pair_search.robust_pair(results, {arm: p[0] for arm, p in patterns.items()},
                                     {arm: trajectories[arm] for arm in results}, settings, pair, cancel)
    timings["robust_pair"] = time.perf_counter() - t0
    return replace(pair, robust=robust)


def _moved(answer: ArmResult, result: ArmResult) -> bool:
    """Whether the surrogate stage found a better base than the answer's."""
    a, b = answer.refined, result.refined
    return b.exact > a.exact and not np.allclose(a.to_array(), b.to_array())
