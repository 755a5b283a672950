"""The dashboard's texts as pure functions of results: no server, real numbers."""

import dataclasses

import pytest

from app.dashboard import readouts, state, views


@pytest.fixture(scope="module")
def optimum(tiny_budget):
    session = state.Session()
    view = state.default_view(session, "operator_d")
    view = dataclasses.replace(view, arms=("left",))
    return session.compute_optimum((view, tiny_budget), lambda: False, lambda label, f: None)


def _where(pose) -> str:
    return f"X {pose.x * 100:.1f} cm, Y {pose.y * 100:.1f} cm, Θ {pose.theta_deg:.1f}°"


@pytest.mark.slow
def test_at_its_own_alpha_the_panel_gives_the_refined_placement_and_table_one(optimum):
    text = readouts.optimum_text(optimum, optimum.view, running=False, pair_here=None)
    r = optimum.arms["left"]
    assert f"**left arm**: {_where(r.refined)}" in text
    assert f"refined {r.refined.exact:.1f}" in text and "RMSE lasso" in text
    assert "ghosts follow" not in text and "⚠ Computed with" not in text and "⏳" not in text


@pytest.mark.slow
def test_at_another_alpha_the_details_give_each_arms_exact_optimum_there_and_the_box_says_it_differs(optimum):
    view = dataclasses.replace(optimum.view, alpha=0.9)
    text = readouts.optimum_text(optimum, view, running=False, pair_here=None)
    g = optimum.arms["left"].optimum_at(0.9)
    assert f"Each arm alone, the exact optimum at α = 0.90: left {_where(g)}, exact {g.exact:.1f}" in text
    box = readouts.recommendation_text(optimum, view, running=False)
    assert "Not for the settings on screen" in box and "α 0.50 (on screen: 0.90)" in box
    assert f"are at α = {optimum.view.alpha:.2f}" in text


@pytest.mark.slow
def test_the_box_names_the_model_and_says_when_the_one_on_screen_differs(optimum):
    from app.arm_model import ArmModel

    box = readouts.recommendation_text(optimum, optimum.view, running=False)
    assert "Scored for the left arm: Classic PSM + LARGE_NEEDLE_DRIVER 400006." in box
    assert "Not for the settings on screen" not in box
    si = dataclasses.replace(optimum.view, arm_models=(("left", ArmModel.si()),))
    box = readouts.recommendation_text(optimum, si, running=False)
    assert ("Not for the settings on screen**: computed for the left arm as Classic PSM + LARGE_NEEDLE_DRIVER 400006 "
            "(on screen: Si PSM + LARGE_NEEDLE_DRIVER 420006)") in box


@pytest.mark.slow
def test_an_answer_still_running_and_a_result_of_another_recording_are_said(optimum):
    answer = dataclasses.replace(optimum, complete=False)
    assert "⏳ The exact answer." in readouts.optimum_text(answer, optimum.view, running=True, pair_here=None)
    assert "did not finish" in readouts.optimum_text(answer, optimum.view, running=False, pair_here=None)
    other = dataclasses.replace(optimum.view, recording="operator_a")
    text = readouts.optimum_text(optimum, other, running=False, pair_here=None)
    assert "not the recording on screen: no ghosts drawn" in text and "recording operator_d" in text


@pytest.mark.slow
def test_the_pair_at_the_views_alpha_is_its_own_at_its_alpha_else_the_one_placed_again(optimum):
    assert views.pair_at_view_alpha(optimum, optimum.view, None) is None  # one arm: no pair
    mark = object()
    with_pair = dataclasses.replace(optimum, pair=mark)
    assert views.pair_at_view_alpha(with_pair, optimum.view, None) is mark
    elsewhere = dataclasses.replace(optimum.view, alpha=0.9)
    assert views.pair_at_view_alpha(with_pair, elsewhere, None) is None  # not placed again yet
    placed = type("PairView", (), {"optimum_pair": "again"})()
    assert views.pair_at_view_alpha(with_pair, elsewhere, placed) == "again"


@pytest.mark.slow
def test_the_answer_only_budget_runs_no_surrogates_and_says_so():
    session = state.Session()
    view = dataclasses.replace(state.default_view(session, "operator_d"), arms=("left",))
    seen = []
    opt = session.compute_optimum((view, views.ANSWER_ONLY), lambda: False, lambda label, f: seen.append((label, f)))
    r = opt.arms["left"]
    assert opt.complete and not r.surrogates and r.regressors == {} and r.optimum is None
    text = readouts.optimum_text(opt, opt.view, running=False, pair_here=None)
    assert f"**left arm**: {_where(r.refined)}" in text and "budget “answer only”" in text and "RMSE" not in text
    fractions = [f for _, f in seen]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert not any("sampling scores" in label for label, _ in seen)
