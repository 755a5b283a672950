"""The one recommendation (app.recommendation): what it picks, its room in words, and result.json."""

import json

import numpy as np
import pytest

from app import recommendation
from app.base_pose import BasePose
from app.cart_error import CartError
from app.tolerance import Ellipse, Tolerance


def _tol(level, radius_cm, limited_by="score", theta_deg=10.0, score=600.0):
    base = (0.0, 0.0, 0.3)
    h = np.radians(theta_deg)
    return Tolerance(level, score, base, radius_cm / 100, (base[2] - h, base[2] + h),
                     Ellipse((0.0, 0.0), (0.02, 0.01), 0.0), limited_by)


def _rec(tolerance, worst=None):
    bases = {"left": BasePose(0.01, 0.05, 0.3), "right": BasePose(-0.02, -0.06, 3.4)}
    return recommendation.Recommendation(recommendation.ROBUST_PAIR, 0.5, bases, {"left": 650.0, "right": 600.0},
                                         tolerance, CartError(0.01, 5.0), worst or {"left": 640.0, "right": 585.0})


def test_an_arm_with_less_room_than_the_cart_error_says_what_sets_it_and_what_to_relax():
    rec = _rec({"left": [_tol(0.01, 1.2), _tol(0.02, 2.0)],
                "right": [_tol(0.01, 0.6), _tol(0.02, 1.1)]})
    (line,) = rec.room_lines()  # the left arm has its 1 cm: nothing to say of it
    assert line.startswith("the right arm's score falls by 1% within 0.6 cm of its mark")
    assert "within 2.5% (worst 585.0)" in line and line.endswith("accept 2% (room ± 1.1 cm, ±10°).")
    rec = _rec({"left": [_tol(0.01, 0.0, "the clearance")], "right": [_tol(0.01, 1.0)]})
    assert rec.room_lines() == ["the clearance leaves the left port 0.0 cm: relax the clearance."]
    assert recommendation.room_cell(_tol(0.01, 0.0, "the port separation")) == "none (port separation)"


def test_the_recommendation_reads_back_from_result_json_and_old_files_still_read():
    rec = _rec({"left": [_tol(0.01, 1.2)], "right": [_tol(0.01, 1.0)]})
    d = rec.to_dict()
    assert d["kind"] == "robust pair" and d["cart_error"] == {"radius_cm": 1.0, "theta_deg": 5.0}
    assert d["bases"]["right"]["worst"] == 585.0 and "move" not in d
    assert "every constraint holds with the cart up to 1 cm and ±5°" in d["headline"]
    back = recommendation.from_result({"recommendation": d, "pair": {"feasible": False}, "arms": {}})
    assert back["right"].x == pytest.approx(-0.02) and back["right"].theta == pytest.approx(3.4)
    old = {"pair": {"feasible": True, "bases": {"left": {"x": 0.1, "y": 0.2, "theta_deg": 10.0}}}}
    assert recommendation.from_result(old)["left"].x == pytest.approx(0.1)


@pytest.mark.slow
def test_the_default_recommendation_has_room_for_the_cart_error_or_says_what_allows_none():
    from app import logs, pattern, pipeline, report
    from app.resources import SAMPLE_LOGS
    from app.settings import Settings

    s = Settings()
    # The bag: its right arm has less than 1 cm at 1 % (the score's shape), its left more.
    path = SAMPLE_LOGS / "rosbag" / "pick_place_setup"
    rec_ = logs.load(path / "train" if (path / "train").is_dir() else path)
    pats = {a: (pattern.analyze(rec_.arm(a).positions, rec_.arm(a).rotations, s.workspace), None)
            for a in ("left", "right")}
    placed = pipeline.optimize(pats, {a: rec_.arm(a) for a in pats}, s, surrogates=False)
    rec = report.recommendation(s, placed.arms, None, placed.pair)
    assert rec.kind == recommendation.ROBUST_PAIR
    short = [arm for arm, ts in rec.tolerance.items() if ts[0].radius_m < s.robust_radius - 5e-5]
    lines = rec.room_lines()
    assert len(lines) == len(short) and all(any(f"the {arm} " in line for line in lines) for arm in short)
    for ts in rec.tolerance.values():  # every constraint holds over the cart error: never "no room"
        assert ts[0].radius_m > 0.0 and (ts[0].limited_by == "score" or ts[0].radius_m >= s.robust_radius - 5e-5)
    # Read back from result.json (a study's results, the dashboard's study panel): the same one.
    import json

    from app.files import json_default
    from app.pair_result import PairResult

    back = PairResult.from_dict(json.loads(json.dumps(placed.pair.to_dict(), default=json_default)))
    again = recommendation.recommend(placed.arms, back, s)
    assert again.kind == rec.kind and again.notes == rec.notes
    for arm, b in rec.bases.items():
        np.testing.assert_allclose(again.bases[arm].to_array(), b.to_array(), rtol=0, atol=1e-12)
        assert again.worst[arm] == pytest.approx(rec.worst[arm], rel=1e-12)
        assert [t.radius_m for t in again.tolerance[arm]] == pytest.approx([t.radius_m for t in rec.tolerance[arm]])


def test_where_no_pair_is_robust_it_says_which_constraint_to_relax_and_by_how_much():
    from app.pair_result import PairResult, RobustPair
    from app.settings import Settings

    s = Settings()  # 1 cm and ±5° of cart error, ports ≥ 8 cm apart, clearance 1 cm
    bases = {"left": np.array([0.0, 0.045, 0.0]), "right": np.array([0.0, -0.04, 3.1])}  # 8.5 cm apart
    nominal = PairResult(True, bases, {"left": 700.0, "right": 600.0}, {}, [], None, {}, "the nominal pair")
    none = PairResult(False, bases, {"left": 0.0, "right": 0.0}, {}, [], None, {}, "No feasible pair: none.")
    rp = RobustPair(s.cart_error, none, {}, {}, {}, {}, False, nominal_clearance_m=0.004)
    nominal.robust = rp
    rec = recommendation.recommend({}, nominal, s)
    assert rec.kind == recommendation.PAIR and rec.error is None
    (note,) = rec.notes
    assert "No pair keeps every constraint with the cart 1 cm and ±5° off its mark" in note
    assert "its ports are 8.5 cm apart, so the separation holds 1 cm off only if lowered to 6.5 cm" in note
    assert "its arms come within 0.4 cm, so lower the clearance to that" in note
    assert note.endswith("or place the cart more exactly than 1 cm and ±5°.")
    assert rp.to_dict()["nominal"]["clearance_under_error_m"] == 0.004


def test_the_recommendation_names_the_arm_and_instrument_of_each_placement():
    from app.arm_model import ArmModel
    from app.pair_result import PairResult
    from app.settings import Settings

    bases = {"left": np.array([0.0, 0.045, 0.0]), "right": np.array([0.0, -0.04, 3.1])}
    pair = PairResult(True, bases, {"left": 700.0, "right": 600.0}, {}, [], None, {}, "the pair")
    rec = recommendation.recommend({}, pair, Settings(robust_radius=0.0, robust_theta_deg=0.0))
    assert rec.models_line() == "Scored for both arms: Classic PSM + LARGE_NEEDLE_DRIVER 400006."
    s = Settings(robust_radius=0.0, robust_theta_deg=0.0, arm_models={"left": ArmModel.si("420172")})
    rec = recommendation.recommend({}, pair, s)
    assert rec.models_line() == ("Scored for the left arm: Si PSM + MARYLAND_BIPOLAR_FORCEPS 420172; "
                                 "the right arm: Classic PSM + LARGE_NEEDLE_DRIVER 400006.")
    assert rec.to_dict()["models"]["left"] == "Si PSM + MARYLAND_BIPOLAR_FORCEPS 420172"
    # The settings carry the model through result.json and back.
    back = Settings.from_dict(json.loads(json.dumps(s.to_dict())))
    assert back.arm_model("left") == ArmModel.si("420172") and back.arm_model("right") == ArmModel.classic()
    assert back.digest() == s.digest() != Settings(robust_radius=0.0, robust_theta_deg=0.0).digest()
