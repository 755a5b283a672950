"""One placement for a team (app.team): against brute force on a grid, and `compare --team` on
sample operators, whose every reported score `score` reproduces."""

import json

import numpy as np
import pytest

from app import cli, logs, pattern, team
from app.cart_error import CartError
from app.grid import grid_bases
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import BaseRange, Settings

RANGE = BaseRange(x=(-0.05, 0.05), y=(-0.05, 0.05), theta_deg=(-30.0, 30.0))


def _hill(centre, height):
    c = np.asarray(centre, float)
    return lambda b: height * np.exp(-np.sum(((b - c) / [0.03, 0.03, 0.5]) ** 2, axis=1))


def test_the_team_base_is_the_best_worst_ratio_on_a_fine_grid_and_the_mean_differs():
    scorers = {"a": _hill([-0.02, 0.0, 0.0], 100.0), "b": _hill([0.03, 0.01, 0.2], 50.0),
               "c": _hill([0.0, -0.03, -0.1], 80.0)}
    own = {"a": 100.0, "b": 50.0, "c": 80.0}
    res = team.team_placement("left", scorers, own, RANGE, "worst", n=12)
    fine = grid_bases(RANGE, 41)
    brute = np.min([scorers[k](fine) / own[k] for k in scorers], axis=0)
    assert res.value >= brute.max() - 1e-9  # refined beyond the fine grid's best
    assert res.value == pytest.approx(min(res.scores[k] / own[k] for k in own), rel=1e-12)
    for k, loss in res.losses().items():
        assert loss == pytest.approx(1 - scorers[k](res.base.to_array()[None])[0] / own[k], rel=1e-9)
    assert max(res.losses().values()) == pytest.approx(1 - res.value)
    mean = team.team_placement("left", scorers, own, RANGE, "mean", n=12)
    brute_mean = np.mean([scorers[k](fine) / own[k] for k in scorers], axis=0)
    assert mean.value >= brute_mean.max() - 1e-9
    assert np.hypot(mean.base.x - res.base.x, mean.base.y - res.base.y) > 0.002


def test_the_teams_robust_base_has_the_best_worst_case_objective_against_brute_force():
    from app import robust

    scorers = {"a": _hill([-0.02, 0.0, 0.0], 100.0), "b": _hill([0.03, 0.01, 0.2], 50.0)}
    own = {"a": 100.0, "b": 50.0}
    error = CartError(0.01, 5.0)
    res = team.team_placement("left", scorers, own, RANGE, "worst", n=12, cart_error=error)
    r = res.robust
    assert r is not None and r.nominal == res.base and r.worst >= r.nominal_worst - 1e-12
    objective = lambda b: np.min([scorers[k](b) / own[k] for k in scorers], axis=0)  # noqa: E731
    offsets = error.offsets(robust.REPORT_RING, robust.REPORT_RINGS, robust.REPORT_THETAS)
    inner = RANGE.__class__(x=(-0.04, 0.04), y=(-0.04, 0.04), theta_deg=(-25.0, 25.0))  # the error set inside
    brute = robust.worst(objective, grid_bases(inner, 15), offsets).max()
    assert r.worst >= brute - 1e-3
    for k, loss in res.losses(res.robust_scores).items():
        assert loss == pytest.approx(1 - scorers[k](r.base.to_array()[None])[0] / own[k], rel=1e-9)
    d = res.to_dict()["robust"]
    assert set(d["operators"]) == {"a", "b"} and d["error"] == {"radius_cm": 1.0, "theta_deg": 5.0}


@pytest.mark.parametrize("objective, own, message", [("best", {"a": 1.0}, "one of worst, mean"),
                                                      ("worst", {"a": 0.0}, "scores 0")])
def test_bad_team_inputs_are_refused(objective, own, message):
    with pytest.raises(ValueError, match=message):
        team.team_placement("left", {"a": _hill([0, 0, 0], 1.0)}, own, RANGE, objective, n=4)


@pytest.mark.slow
def test_compare_team_reports_each_operators_loss_and_score_reproduces_it(tmp_path, capsys):
    settings = tmp_path / "small.json"
    settings.write_text(json.dumps(Settings(grid=12, contour_resolution=10, pair=False, robust_radius=0.0,
                                            robust_theta_deg=0.0).to_dict()))
    ops = ["operator_a", "operator_d"]
    assert cli.main(["compare", *[str(SAMPLE_LOGS / op) for op in ops], "--arm", "left", "--answer-only",
                     "--settings", str(settings), "--team", "--robust", "1,5", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "One placement for the team (worst" in out and "left  robust to 1 cm and ±5°: X" in out
    assert "nan" not in out  # no test tasks with the answer alone: "—", not nan
    data = json.loads((tmp_path / "compare.json").read_text())
    t = data["team"]["left"]
    s = Settings.from_dict(data["settings"])
    base = np.array([t["base"]["x"], t["base"]["y"], np.radians(t["base"]["theta_deg"])])
    rb = t["robust"]["base"]
    robust_base = np.array([rb["x"], rb["y"], np.radians(rb["theta_deg"])])
    for op in ops:
        tr = logs.load(SAMPLE_LOGS / op / "train").arm("left")
        score = Scorer(pattern.analyze(tr.positions, tr.rotations, s.workspace), s)
        row = t["operators"][op]
        assert row["exact"] == pytest.approx(float(score(base[None])[0]), rel=1e-9)
        assert t["robust"]["operators"][op]["exact"] == pytest.approx(float(score(robust_base[None])[0]), rel=1e-9)
        assert row["own_optimum"] == pytest.approx(data["operators"][op]["left"]["refined"]["exact"])
        assert 0 <= row["loss_pct"] == pytest.approx(100 * (1 - row["exact"] / row["own_optimum"]))
    assert t["value"] == pytest.approx(min(1 - r["loss_pct"] / 100 for r in t["operators"].values()))


@pytest.mark.slow
def test_compare_team_places_both_arms_keeping_the_clearance_over_every_operators_recording(tmp_path, capsys):
    from app import clearance

    settings = tmp_path / "small.json"
    # No cart error: the robust team placement has its own test.
    settings.write_text(json.dumps(Settings(grid=12, contour_resolution=10, robust_radius=0.0,
                                            robust_theta_deg=0.0).to_dict()))
    ops = ["operator_a", "operator_d"]
    assert cli.main(["compare", *[str(SAMPLE_LOGS / op) for op in ops], "--answer-only", "--settings", str(settings),
                     "--team", "--out", str(tmp_path)]) == 0
    assert "Both arms together for the team" in capsys.readouterr().out
    data = json.loads((tmp_path / "compare.json").read_text())
    s = Settings.from_dict(data["settings"])
    p = data["team"]["pair"]
    # The team's per-arm bases collide in operator_d's recording: the constraint bites.
    assert p["feasible"] and "The team's bases of the two arms violate" in p["message"]
    assert "in operator_d's recording" in p["message"]
    bases = {arm: np.array([b["x"], b["y"], np.radians(b["theta_deg"])]) for arm, b in p["bases"].items()}
    assert not np.allclose(bases["right"], [data["team"]["right"]["base"][k] for k in ("x", "y")] + [
        np.radians(data["team"]["right"]["base"]["theta_deg"])])
    assert np.hypot(*(bases["left"][:2] - bases["right"][:2])) >= s.port_separation
    for op in ops:
        rec = logs.load(SAMPLE_LOGS / op / "train")
        # Checked here on the operator's own recording, not the search's recordings laid end to end.
        replayed = clearance.pair_replay(rec.arm("left"), rec.arm("right"), bases["left"], bases["right"], s.base_z,
                                         s.clearance, min_shaft_distance=s.min_shaft_distance)
        assert replayed.distance.distance.min() >= s.clearance
        assert p["clearance_by_operator"][op]["min_clearance_m"] == pytest.approx(replayed.distance.distance.min(),
                                                                                  abs=1e-9)
        for arm in ("left", "right"):
            tr = rec.arm(arm)
            score = Scorer(pattern.analyze(tr.positions, tr.rotations, s.workspace,
                                                    durations=tr.durations()), s)
            row = p["operators"][arm][op]
            assert row["exact"] == pytest.approx(float(score(bases[arm][None])[0]), rel=1e-9)
            assert row["own_optimum"] == pytest.approx(data["operators"][op][arm]["refined"]["exact"])
    for arm in ("left", "right"):  # each arm's value in the pair is the worst operator's share of their optimum
        assert p["bases"][arm]["exact"] == pytest.approx(min(1 - r["loss_pct"] / 100
                                                             for r in p["operators"][arm].values()))
    assert p["clearance"]["operator"] == "operator_d"
