"""The robust optimum (app.robust): against brute force on a small grid, and on a sample operator
with the exact scorer."""

import json

import numpy as np
import pytest

from app import cli, logs, pattern, robust
from app.cart_error import CartError
from app.grid import grid_bases, refine
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import BaseRange, Settings

RANGE = BaseRange(x=(-0.04, 0.04), y=(-0.04, 0.04), theta_deg=(-20.0, 20.0))
SPIKE = np.array([-0.02, -0.02, 0.0])  # a sharp peak: the nominal optimum …
PLATEAU = np.array([0.02, 0.015, np.radians(5.0)])  # … and a broad hill, lower on its top


def _landscape(b):
    d_spike = np.hypot(*(b[:, :2] - SPIKE[:2]).T)
    d_hill = np.hypot(*(b[:, :2] - PLATEAU[:2]).T)
    t_hill = b[:, 2] - PLATEAU[2]
    return np.maximum(110.0 * np.exp(-(d_spike / 0.003) ** 2), 100.0 - 2e4 * d_hill**2 - 50 * t_hill**2)


def test_the_robust_base_beats_every_grid_base_on_its_worst_score():
    error = CartError(0.01, 5.0)
    n = 17
    grid = grid_bases(RANGE, n)
    values = _landscape(grid)
    nominal = SPIKE
    res = robust.robust_optimum(_landscape, grid, values, (n,) * 3, RANGE, error, nominal)
    report = error.offsets(robust.REPORT_RING, robust.REPORT_RINGS, robust.REPORT_THETAS)
    brute = robust.worst(_landscape, grid, report)  # every grid base's worst, by brute force
    assert res.worst >= brute.max() - 1e-9
    assert np.hypot(res.base.x - PLATEAU[0], res.base.y - PLATEAU[1]) < 0.005  # the hill, not the spike
    assert res.nominal_exact == pytest.approx(110.0) and res.exact < res.nominal_exact
    assert res.worst > res.nominal_worst + 50  # the spike's worst is far down its sides
    assert res.worst == pytest.approx(robust.worst(_landscape, res.base.to_array(), report)[0])
    d = res.to_dict()
    assert d["gives_up"] == pytest.approx(res.nominal_exact - res.exact) and d["gains"] > 50
    back = robust.RobustResult.from_dict(json.loads(json.dumps(d)))
    assert back.worst == pytest.approx(res.worst) and back.base.x == pytest.approx(res.base.x)


def test_a_floor_skips_only_bases_below_it_and_the_refinement_finds_the_same_base(monkeypatch):
    error = CartError(0.01, 5.0)
    asked = []

    def counted(b):
        asked.append(len(b))
        return _landscape(b)

    value = robust.WorstCase(counted, error)
    bases = grid_bases(RANGE, 9)
    exact = robust.worst(_landscape, bases, error.offsets(robust.SEARCH_RING))
    floor = float(np.quantile(exact, 0.8))
    value(PLATEAU[None], floor)  # a best so far: its worst offsets lead
    asked.clear()
    got = value(bases, floor)
    above = exact >= floor
    assert 0 < above.sum() < len(bases)
    np.testing.assert_allclose(got[above], exact[above], rtol=0, atol=1e-12)  # exact where it can matter
    assert np.all(got[~above] < floor) and np.all(got >= exact - 1e-12)  # below the floor: below it, ≥ the worst
    assert sum(asked) < 0.6 * len(bases) * len(error.offsets(robust.SEARCH_RING))  # most skipped early
    np.testing.assert_allclose(value(bases), exact, rtol=0, atol=1e-12)  # no floor: every worst
    for start in (SPIKE, PLATEAU, np.array([0.0, 0.03, -0.2])):
        bounded = refine(robust.WorstCase(_landscape, error), start, RANGE, 17, rounds=3, points=5, floor=True)
        whole = refine(robust.WorstCase(_landscape, error), start, RANGE, 17, rounds=3, points=5)
        np.testing.assert_allclose(bounded[0], whole[0], rtol=0, atol=1e-12)
        assert bounded[1] == pytest.approx(whole[1], abs=1e-12)


def test_the_footprint_is_the_error_set_on_the_grid():
    f = robust.footprint(CartError(0.01, 4.0), (0.005, 0.005, np.radians(2.0)))
    assert f.shape == (5, 5, 5) and f[2, 2, 2] and f[0, 2, 0] and f[4, 2, 4]
    assert not f[0, 0, 2]  # (1 cm, 1 cm) is outside the 1 cm disk
    assert f.sum() == 13 * 5  # the disk's 13 cells at each of 5 Θ cells


@pytest.mark.parametrize("radius, theta, message", [(-0.01, 5.0, "≥ 0"), (0.0, 0.0, "is zero"),
                                                    (0.2, 5.0, "beyond"), (float("nan"), 1.0, "≥ 0")])
def test_bad_cart_errors_are_refused(radius, theta, message):
    with pytest.raises(ValueError, match=message):
        CartError(radius, theta)


@pytest.mark.slow
def test_robust_1cm_5deg_on_a_sample_operator_holds_up_on_50_points_of_the_set(tmp_path, capsys):
    """The issue's check: the robust base's worst over 50 points of the error set is at least the
    nominal optimum's over the same points."""
    settings = tmp_path / "small.json"
    settings.write_text(json.dumps(Settings(samples=300, grid=12, contour_resolution=10).to_dict()))
    out = tmp_path / "out"
    assert cli.main(["optimize", str(SAMPLE_LOGS / "operator_b" / "train"), "--arm", "right", "--answer-only",
                     "--settings", str(settings), "--robust", "1,5", "--out", str(out)]) == 0
    assert "robust to 1 cm and ±5° of cart error" in capsys.readouterr().out
    data = json.loads((out / "result.json").read_text())
    s = Settings.from_dict(data["settings"])
    assert (s.robust_radius, s.robust_theta_deg) == (0.01, 5.0)
    r = data["arms"]["right"]["robust"]
    tr = logs.load(SAMPLE_LOGS / "operator_b" / "train").arm("right")
    score = Scorer(pattern.analyze(tr.positions, tr.rotations, s.workspace), s)
    # 50 points of the set's edge (where a worst lies), none of them among the points it was found on:
    # 25 angles, at ±5°. Points drawn inside the set miss the worst on a landscape this flat.
    a = np.radians(7.3 + np.arange(25) * 14.4)
    off = np.vstack([np.column_stack([0.01 * np.cos(a), 0.01 * np.sin(a), np.full(25, np.radians(t))])
                     for t in (-5.0, 5.0)])
    at = lambda b: score(np.array([b["x"], b["y"], np.radians(b["theta_deg"])]) + off).min()
    assert at(r["base"]) >= at(r["nominal"]) - 1e-9
    assert r["base"]["worst"] <= at(r["base"]) + 1e-9  # the reported worst covers these points (a denser set)
    nominal = data["arms"]["right"]["refined"]
    assert r["nominal"]["x"] == pytest.approx(nominal["x"]) and r["nominal"]["exact"] == pytest.approx(nominal["exact"])


@pytest.mark.slow
def test_the_robust_pair_keeps_every_constraint_over_both_arms_cart_errors_where_the_nominal_pair_does_not(
        tmp_path, capsys):
    from app import clearance

    settings = tmp_path / "small.json"
    settings.write_text(json.dumps(Settings(grid=12, contour_resolution=10).to_dict()))
    out = tmp_path / "out"
    assert cli.main(["optimize", str(SAMPLE_LOGS / "operator_a" / "train"), "--answer-only", "--settings",
                     str(settings), "--robust", "1,5", "--out", str(out)]) == 0
    assert "robust to 1 cm and ±5° of cart error, both arms: summed worst" in capsys.readouterr().out
    data = json.loads((out / "result.json").read_text())
    s = Settings.from_dict(data["settings"])
    r = data["pair"]["robust"]
    assert r["feasible"]
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    as_array = lambda b: np.array([b["x"], b["y"], np.radians(b["theta_deg"])])  # noqa: E731
    bases = {arm: as_array(b) for arm, b in r["bases"].items()}
    nominal = {arm: as_array(b) for arm, b in data["pair"]["bases"].items()}
    # Each arm off its mark independently, at points of its error set the search did not use
    # (other angles of the edge, inside the disk, between the Θ ends), and the ports pushed at each other.
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 2 * np.pi, (12, 2))
    f = np.sqrt(rng.uniform(0.3, 1.0, (12, 2)))
    t = rng.uniform(-5.0, 5.0, (12, 2))
    offsets = [[np.array([0.01 * f[k, i] * np.cos(a[k, i]), 0.01 * f[k, i] * np.sin(a[k, i]), np.radians(t[k, i])])
                for i in range(2)] for k in range(12)]

    def facing(pair, dtheta_deg):
        u = (pair["right"][:2] - pair["left"][:2]) / np.hypot(*(pair["right"][:2] - pair["left"][:2])) * 0.01
        return [np.r_[u, np.radians(dtheta_deg[0])], np.r_[-u, np.radians(dtheta_deg[1])]]

    offsets += [facing(bases, (tl, tr)) for tl in (-5.0, 5.0) for tr in (-5.0, 5.0)]

    def closest(pair, off):
        replayed = clearance.pair_replay(rec.arm("left"), rec.arm("right"), pair["left"] + off[0],
                                         pair["right"] + off[1], s.base_z, s.clearance)
        return replayed.distance.distance.min()

    for off in offsets:
        assert closest(bases, off) >= s.clearance
        assert np.hypot(*(bases["left"][:2] + off[0][:2] - bases["right"][:2] - off[1][:2])) >= s.port_separation
    # The nominal pair, pushed the same way, does not keep the clearance: the robust pair is needed.
    assert not r["nominal"]["holds_under_error"]
    assert min(closest(nominal, facing(nominal, (tl, tr))) for tl in (-5.0, 5.0) for tr in (-5.0, 5.0)) < s.clearance
    report = CartError(0.01, 5.0).offsets(robust.REPORT_RING, robust.REPORT_RINGS, robust.REPORT_THETAS)
    for arm in ("left", "right"):  # every reported score reproduces
        tr = rec.arm(arm)
        score = Scorer(pattern.analyze(tr.positions, tr.rotations, s.workspace), s)
        assert r["bases"][arm]["exact"] == pytest.approx(float(score(bases[arm][None])[0]), rel=1e-9)
        assert r["bases"][arm]["worst"] == pytest.approx(float(robust.worst(score, bases[arm], report)[0]), rel=1e-9)
        assert r["nominal"]["bases"][arm]["worst"] == pytest.approx(
            float(robust.worst(score, nominal[arm], report)[0]), rel=1e-9)
    assert r["gains"] == pytest.approx(r["worst"] - r["nominal"]["worst"])
