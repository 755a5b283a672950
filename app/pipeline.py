"""One optimisation for the CLI, the dashboard and studies: the answer first, the paper after.

From files to recordings (:func:`load`: the first placed in the world frame, the others in its
frame), then to patterns (:func:`recorded_settings`, :func:`working_patterns`): the settings
take the recorded set-up's tilted mounts and the recorded arm models; each arm's training
recordings are laid end to end and analysed, with its test recordings. After the optimisation,
:func:`replays` and :func:`recorded_moves` give the recorded motion at the placement and the
moves from the recorded set-up to it. For a team (app.team), :func:`team_setup` refuses operators
whose mounts or arm models differ and :func:`team` places the team's bases (and pair).

:func:`optimize` places the arms of an operator's working patterns:

1. **The answer** (seconds): each arm's exact optimum (:func:`app.optimize.answer_arm`: an
   exact coarse grid, refined exactly) and, with both arms, the pair under the clearance and
   port constraints (:func:`app.pair.optimize_pair`). ``on_answer`` receives it at once; with a
   cart error the pair robust to it follows (:func:`app.robust_pair.robust_pair`, ``PairResult.robust``),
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

from app import logs, move, pattern_cache, recommendation, replay, robust_pair
from app import optimize as opt
from app import pair as pair_search
from app import team as team_
from app.arm_result import ArmResult
from app.pair_result import PairResult
from app.progress import DONE, Progress
from app.settings import Settings
from app.side_by_side import per_arm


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
    before the surrogates start. workers: arms answered and optimised side by side
    (app.side_by_side; 1: one after the other, with the same results).
    """
    t0 = time.perf_counter()
    both = settings.pair and set(patterns) == {"left", "right"}
    answers = per_arm(lambda arm, stop: opt.answer_arm(arm, patterns[arm][0], settings, progress, stop),
                      patterns, workers, cancel)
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
    robust = robust_pair.robust_pair(results, {arm: p[0] for arm, p in patterns.items()},
                                     {arm: trajectories[arm] for arm in results}, settings, pair, cancel)
    timings["robust_pair"] = time.perf_counter() - t0
    return replace(pair, robust=robust)


def _moved(answer: ArmResult, result: ArmResult) -> bool:
    """Whether the surrogate stage found a better base than the answer's."""
    a, b = answer.refined, result.refined
    return b.exact > a.exact and not np.allclose(a.to_array(), b.to_array())


def load(paths, read: dict, place: dict, frame_of=None, split: bool = False, on_loaded=None) -> list:
    """The recordings of ``paths`` in one world frame: the first placed by ``place`` (app.logs.place
    keyword arguments: frame, rotate, transform) or into ``frame_of``'s frame, the others into the
    first one's; read with ``read`` (app.logs.read keyword arguments). With ``split`` each set-up
    of a recording is a recording of its own (app.logs.split). on_loaded(recording, parts): called
    for each path, for what the caller says of it (its set-ups, dropped rows, warnings)."""
    recs = []
    for path in paths:
        rec = logs.load(path, **read, **({"frame_of": frame_of} if frame_of is not None else place))
        parts = logs.split(rec) if split else [rec]
        if on_loaded is not None:
            on_loaded(rec, parts)
        frame_of = frame_of or rec
        recs += parts
    return recs


def provenance(train: list, test: list) -> dict:
    """What result.json records of where the data came from: each recording's source, frame and
    warnings (app.report.result_dict's ``provenance``)."""
    return {"sources": {"train": [r.source for r in train], "test": [r.source for r in test]},
            "frames": {"train": [r.frame_info() for r in train], "test": [r.frame_info() for r in test]},
            "warnings": [w for r in list(train) + list(test) for w in r.warnings]}


def recorded_settings(settings: Settings, train: list, test: list = ()) -> Settings:
    """The settings for recordings (app.logs.Recording): a single recorded set-up's tilted mounts
    (unless the settings tilt the arms themselves) and the arm models the recordings say, where the
    settings set none (ValueError where two recordings disagree)."""
    if len(train) == 1 and train[0].rcm:
        settings = move.with_recorded_tilts(settings, train[0].placements)
    return move.with_recorded_models(settings, list(train) + list(test))


def arm_trajectory(recordings: list, arm: str):
    """The arm's motion over several recordings laid end to end (app.logs.concatenate), the one
    recording's as it is, or None where none has the arm."""
    have = [r.arm(arm) for r in recordings if arm in r.arms]
    if len(have) == 1:  # one recording: its own times, which the other arm's are aligned with
        return have[0]
    return logs.concatenate(have) if have else None


def _analyze(trajectory, workspace, arm: str, test: bool):
    return pattern_cache.analyze(trajectory, workspace)


def working_patterns(train: list, test: list, arms, settings: Settings, progress=None,
                     analyze=_analyze, workers: int = 2) -> tuple[dict, dict]:
    """(arm → (training WorkingPattern, test pattern or None), arm → training Trajectory) of the
    recordings; progress gets Progress(arm, "working pattern", 0 then 1). ValueError names an arm
    no training recording has. analyze(trajectory, workspace, arm, test): the analysis (default
    app.pattern_cache.analyze; the dashboard's session passes its cached one; it is called from
    ``workers`` threads, one per arm)."""
    trajectories = {}
    for arm in arms:
        traj = arm_trajectory(train, arm)
        if traj is None:
            raise ValueError(f"no training recording has a {arm} arm")
        trajectories[arm] = traj

    def both(arm, stop):
        if progress is not None:
            progress(Progress(arm, "working pattern", 0.0))
        tt = arm_trajectory(test, arm)
        out = tuple(None if t is None else analyze(t, settings.workspace, arm, is_test)
                    for t, is_test in ((trajectories[arm], False), (tt, True)))
        if progress is not None:
            progress(Progress(arm, "working pattern", 1.0))
        return out

    return per_arm(both, trajectories, workers), trajectories


def replays(placement: Placement, trajectories: dict, settings: Settings) -> dict:
    """arm → (the training motion replayed at the middle of the arm's range, at the placement
    recommended: the pair's where both arms were placed together) (app.replay.Replay)."""
    chosen = recommendation.recommend(placement.arms, placement.pair, settings).arrays

    def at(arm, base):
        return replay.replay(trajectories[arm], base, settings.base_z, min_shaft_distance=settings.min_shaft_distance,
                             tilt=settings.tilt(arm), model=settings.arm_model(arm))

    return {arm: (at(arm, settings.ranges[arm].center), at(arm, tuple(chosen[arm]))) for arm in placement.arms}


def recorded_moves(placement: Placement, patterns: dict, train, settings: Settings) -> dict | None:
    """The moves from the recorded set-up of the training recording ``train`` (app.logs.Recording)
    to the recommendation (app.move.recommended_moves), or None where it records no set-up."""
    if not train.rcm:
        return None
    rec = recommendation.recommend(placement.arms, placement.pair, settings)
    recorded = train.placements
    return move.recommended_moves(recorded, rec.bases, rec.scores, {arm: p[0] for arm, p in patterns.items()},
                                  {arm: train.arm(arm) for arm in rec.bases if arm in recorded}, settings)


def team_setup(settings: dict) -> Settings:
    """The one set-up a team placement is for, from each operator's settings (operator → Settings):
    ValueError, naming each operator's, where their mounts are tilted differently or their arms
    or instruments differ (one placement serves one mount and one arm model)."""
    mounts = {op: s.base_tilt for op, s in settings.items()}
    if len({repr(sorted(m.items())) for m in mounts.values()}) > 1:
        raise ValueError("the operators' recordings stand on differently tilted mounts (" + "; ".join(
            f"{op}: {', '.join(m) or 'upright'}" for op, m in mounts.items()) + "); one team placement needs one mount")
    models = {op: s.models() for op, s in settings.items()}
    if len({tuple(sorted(m.items())) for m in models.values()}) > 1:
        raise ValueError("the operators' arms or instruments differ (" + "; ".join(
            f"{op}: " + ", ".join(f"{a} {m.label}" for a, m in ms.items()) for op, ms in models.items())
            + "); one team placement is for one arm model")
    return next(iter(settings.values()))


def team(results: dict, patterns: dict, trajectories: dict, settings: Settings, objective: str,
         pair: bool = True) -> tuple[dict, object]:
    """(arm → app.team.TeamResult for every arm all the operators have, the team pair
    (app.team.TeamPair) where those are both arms and ``pair``, else None) from each operator's
    results (operator → arm → ArmResult, e.g. the answers), training patterns (operator → arm →
    WorkingPattern) and trajectories (operator → arm → Trajectory; needed for the pair only)."""
    arms = [a for a in ("left", "right") if all(a in r for r in results.values())]
    teams = {arm: team_.from_answers(arm, {op: r[arm] for op, r in results.items()},
                                     {op: patterns[op][arm] for op in results}, settings, objective) for arm in arms}
    if not (pair and set(teams) == {"left", "right"}):
        return teams, None
    return teams, team_.team_pair(teams, patterns, trajectories, settings)
