"""How far off a placement may be (app.tolerance): against closed-form regions, and on a sample
operator with the exact scorer."""

import numpy as np
import pytest

from app import logs, optimize, pattern
from app import tolerance as tol
from app.arm_result import ArmResult
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import Settings

BASE = np.array([0.01, -0.02, 0.3])
A, B, PHI, THETA_HALF = 0.03, 0.012, np.radians(30.0), np.radians(6.0)


def _elliptic(bases):
    """100 at BASE, falling quadratically: the 1 % level set is an ellipse with semi-axes A, B at
    PHI, and Θ within ±THETA_HALF."""
    d = bases[:, :2] - BASE[:2]
    u = np.cos(PHI) * d[:, 0] + np.sin(PHI) * d[:, 1]
    v = -np.sin(PHI) * d[:, 0] + np.cos(PHI) * d[:, 1]
    return 100.0 - (u / A) ** 2 - (v / B) ** 2 - ((bases[:, 2] - BASE[2]) / THETA_HALF) ** 2


def test_an_elliptic_region_gives_its_inner_radius_its_theta_interval_and_its_ellipse():
    t = tol.tolerance(_elliptic, BASE, 0.01)
    assert t.score == pytest.approx(100.0) and t.threshold == pytest.approx(99.0)
    assert t.radius_m == pytest.approx(tol.DISK_MARGIN * B, rel=2e-3) and t.radius_m <= B
    np.testing.assert_allclose(t.theta_rad, BASE[2] + np.array([-THETA_HALF, THETA_HALF]), atol=1e-4)
    e = t.ellipse
    np.testing.assert_allclose(e.semi_axes_m, (A, B), rtol=0.01)  # a 72-gon inscribed in the ellipse
    assert np.degrees(e.angle_rad) == pytest.approx(30.0, abs=0.1)
    np.testing.assert_allclose(e.centre_m, 0.0, atol=1e-9)
    assert not t.radius_capped and t.theta_capped == (False, False)
    assert "within 1.2 cm of the mark" in t.sentence("left") and "±6°" in t.sentence("left")
    d = t.to_dict()
    assert d["radius_cm"] == pytest.approx(100 * t.radius_m) and d["theta_deg"] == pytest.approx(list(t.theta_deg))
    back = tol.Tolerance.from_dict(d, BASE)
    assert back.radius_m == pytest.approx(t.radius_m) and back.ellipse.semi_axes_m == pytest.approx(e.semi_axes_m)


def test_the_scan_stops_where_the_region_ends_and_finds_what_a_whole_scan_finds(monkeypatch):
    reach = []

    def recording(bases):
        reach.append(np.hypot(*(bases[:, :2] - BASE[:2]).T).max())
        return _elliptic(bases)

    t = tol.tolerance(recording, BASE, 0.01)
    assert max(reach) <= A + tol.SCAN_CHUNK * tol.RADIAL_STEP_M + 1e-12 < tol.MAX_RADIUS_M  # not out to the limit
    monkeypatch.setattr(tol, "SCAN_CHUNK", 10**6)  # every step of every ray at once
    whole = tol.tolerance(_elliptic, BASE, 0.01)
    assert t.radius_m == pytest.approx(whole.radius_m, abs=1e-12)
    np.testing.assert_allclose(t.theta_rad, whole.theta_rad, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t.ellipse.semi_axes_m, whole.ellipse.semi_axes_m, rtol=0, atol=1e-12)


def test_a_notch_between_the_rays_shrinks_the_disk_to_what_holds():
    """A thin wedge (2.4° wide, between two rays 5° apart) fails beyond 1 cm: the rays miss it, the disk check
    (every 1°) does not."""

    def notched(bases):
        d = bases[:, :2] - BASE[:2]
        ang = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
        bad = (np.abs(ang - 2.5) < 1.2) & (np.hypot(d[:, 0], d[:, 1]) > 0.01)
        return np.where(bad, 0.0, 100.0)

    t = tol.tolerance(notched, BASE, 0.01)
    assert 0.009 < t.radius_m <= 0.01
    a = np.radians(np.linspace(0.0, 360.0, 7201))
    ring = np.column_stack([BASE[0] + t.radius_m * np.cos(a), BASE[1] + t.radius_m * np.sin(a),
                            np.full(a.size, BASE[2])])
    assert (notched(ring) >= t.threshold).all()


def test_a_flat_score_reaches_the_limits_and_says_at_least():
    t = tol.tolerance(lambda b: np.full(len(b), 5.0), BASE, 0.02)
    assert t.radius_m == tol.MAX_RADIUS_M and t.radius_capped and t.theta_capped == (True, True)
    assert "at least 10.0 cm" in t.sentence("right") and "or more" in t.sentence("right")


@pytest.mark.parametrize("level", [0.0, 1.0, -0.01, float("nan"), True, "1%"])
def test_bad_levels_are_refused(level):
    with pytest.raises(ValueError, match="tolerance level"):
        tol.tolerance(_elliptic, BASE, level)
    with pytest.raises(ValueError, match="tolerance_levels"):
        Settings(tolerance_levels=(level,))


@pytest.mark.slow
def test_the_answer_reports_a_tolerance_that_the_exact_scorer_confirms():
    s = Settings(grid=12, contour_resolution=10, tolerance_levels=(0.01, 0.02))
    tr = logs.load(SAMPLE_LOGS / "operator_c" / "train").arm("right")
    wp = pattern.analyze(tr.positions, tr.rotations, s.workspace)
    r = optimize.answer_arm("right", wp, s)
    score = Scorer(wp, s)
    assert [t.level for t in r.tolerance] == [0.01, 0.02]
    inner, outer = r.tolerance
    assert 0 < inner.radius_m <= outer.radius_m
    for t in r.tolerance:
        np.testing.assert_allclose(t.base, r.refined.to_array(), rtol=0, atol=0)
        assert t.score == pytest.approx(r.refined.exact, rel=1e-12)
        a = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
        edge = np.column_stack([t.base[0] + t.radius_m * np.cos(a), t.base[1] + t.radius_m * np.sin(a),
                                np.full(16, t.base[2])])
        ends = np.array([[t.base[0], t.base[1], th] for th in t.theta_rad])
        assert (score(edge) >= t.threshold).all() and (score(ends) >= t.threshold).all()
        # Just beyond the region, along the ray that limits it, the level no longer holds somewhere.
        beyond = np.column_stack([t.base[0] + 1.05 * t.radius_m * np.cos(np.linspace(0, 2 * np.pi, 360)),
                                  t.base[1] + 1.05 * t.radius_m * np.sin(np.linspace(0, 2 * np.pi, 360)),
                                  np.full(360, t.base[2])])
        assert (score(beyond) < t.threshold).any() or t.radius_capped
    back = ArmResult.from_dict("right", r.to_dict() | {"contour": {}}, s.alpha)
    assert [b.to_dict() for b in back.tolerance] == [t.to_dict() for t in r.tolerance]
