"""operator_a's exact answer with the default settings, pinned: the README's results and the
dashboard's first recommendation cannot drift unnoticed through a refactor.

The figures were computed on 2026-12-20 (main at 6d6ad3a) with ``pipeline.optimize(…,
surrogates=False)``, the README's Python example. Bases within 1 mm and 0.1°, exact scores to
1e-6 relative: a change of the kinematics, the pattern, the scoring, the search or the
constraints moves them by more, a change of BLAS kernel or machine by less.
"""

import math

import numpy as np
import pytest

from app import logs, pattern, pipeline, recommendation
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import Settings

#: arm → (X [m], Y [m], Θ [rad]), exact score at α = 0.5.
ARMS = {"left": ((-0.001371, 0.012500, -0.323159), 712.523210248139),
        "right": ((-0.030343, -0.063206, 3.510012), 610.7682009406522)}
#: The pair under the clearance and port constraints.
PAIR = {"left": ((-0.008363, 0.031568, -0.432520), 709.3455804879839),
        "right": ((-0.030343, -0.063206, 3.510012), 610.7682009406522)}
#: The pair robust to the default cart error (1 cm, ±5°): base, exact on the mark, worst over the error.
ROBUST = {"left": ((-0.022581, 0.053226, -0.743172), 700.5913196693382, 695.4331273866748),
          "right": ((-0.027742, -0.063548, 3.580740), 609.3648739330123, 605.0827144945638)}


@pytest.fixture(scope="module")
def answer():
    settings = Settings()
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    patterns = {arm: (pattern.analyze(rec.arm(arm).positions, rec.arm(arm).rotations, settings.workspace), None)
                for arm in ("left", "right")}
    placement = pipeline.optimize(patterns, {arm: rec.arm(arm) for arm in patterns}, settings, surrogates=False)
    return settings, patterns, placement


def assert_base(found, pinned, what):
    found = np.asarray(found, dtype=float)
    assert math.dist(found[:2], pinned[:2]) < 1e-3, f"{what}: X, Y {found[:2]} moved from {pinned[:2]}"
    assert abs(math.degrees(found[2] - pinned[2])) < 0.1, f"{what}: Θ {found[2]} moved from {pinned[2]}"


@pytest.mark.slow
def test_each_arm_s_exact_answer_is_pinned(answer):
    _, _, placement = answer
    for arm, (base, score) in ARMS.items():
        refined = placement.arms[arm].refined
        assert_base(refined.to_array(), base, f"{arm} arm")
        assert refined.exact == pytest.approx(score, rel=1e-6), arm


@pytest.mark.slow
def test_the_pair_and_the_robust_pair_are_pinned(answer):
    settings, patterns, placement = answer
    for arm, (base, score) in PAIR.items():
        assert_base(placement.pair.bases[arm], base, f"pair, {arm} arm")
        assert placement.pair.scores[arm] == pytest.approx(score, rel=1e-6), arm
    robust = placement.pair.robust
    for arm, (base, exact, worst) in ROBUST.items():
        assert_base(robust.pair.bases[arm], base, f"robust pair, {arm} arm")
        assert robust.exact[arm] == pytest.approx(exact, rel=1e-6), arm
        assert robust.worst[arm] == pytest.approx(worst, rel=1e-6), arm
        # The pinned score is the exact score of the pinned base itself, not only the search's figure.
        on_mark = Scorer(patterns[arm][0], settings, arm)(np.array([robust.pair.bases[arm]]))[0]
        assert on_mark == pytest.approx(exact, rel=1e-6), arm
    # The recommendation (the README's example, the dashboard's box) is the robust pair.
    rec = recommendation.recommend(placement.arms, placement.pair, settings)
    for arm, (base, _, _) in ROBUST.items():
        b = rec.bases[arm]
        assert_base((b.x, b.y, b.theta), base, f"recommendation, {arm} arm")
