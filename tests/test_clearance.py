"""Arm–arm clearance: the capsule model against the drawn URDF, exact segment distances against
brute force, the port constraints, and the pair optimum (app.clearance, app.pair)."""

import json

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation

from app import (
    capsules,
    clearance,
    cli,
    logs,
    optimize,
    pair,
    pair_checks,
    pair_tolerance,
    pattern,
    ports,
    robot,
    scoring,
)
from app import kinematics as kin
from app.arm_model import ArmModel
from app.base_pose import BasePose, ScoredBase, base_transform
from app.grid import grid_bases
from app.resources import SAMPLE_LOGS
from app.scorer import Scorer
from app.settings import Settings

CLASSIC = ArmModel.classic()

# No cart error: the robust pair is tests/test_robust.py's and test_recommendation.py's.
QUICK = dict(samples=300, grid=12, mlp_epochs=3, svr_max_train=200, n_random=50, contour_resolution=10,
             robust_radius=0.0, robust_theta_deg=0.0)


def _random_q(rng, n):
    return rng.uniform(CLASSIC.q_min, CLASSIC.q_max, size=(n, 6))


# --------------------------------------------------------------------------- the capsule model


def test_every_drawn_primitive_lies_inside_its_links_capsule():
    """Read the visuals with yourdfpy (not our parser); every corner and rim point of every box
    and cylinder is within its capsule's radius of its segment."""
    u = robot.load_urdf()
    m = capsules.model()
    checked = 0
    for link in u.robot.links:
        caps = [i for i, ln in enumerate(m.links) if ln == link.name]
        assert len(caps) == len(link.visuals), link.name
        for visual, c in zip(link.visuals, caps):
            T = visual.origin if visual.origin is not None else np.eye(4)
            g = visual.geometry
            if g.box is not None:
                sx, sy, sz = g.box.size
                grid = np.stack(np.meshgrid(*[np.linspace(-h / 2, h / 2, 5) for h in (sx, sy, sz)], indexing="ij"),
                                axis=-1).reshape(-1, 3)
            else:
                r, length = g.cylinder.radius, g.cylinder.length
                phi = np.linspace(0, 2 * np.pi, 36, endpoint=False)
                rim = np.column_stack([r * np.cos(phi), r * np.sin(phi)])
                grid = np.vstack(
                    [np.column_stack([rim, np.full(len(rim), z)]) for z in np.linspace(-length / 2, length / 2, 5)]
                )
            pts = grid @ T[:3, :3].T + T[:3, 3]
            d = clearance.segment_distance(pts, pts, m.a[c], m.b[c])
            assert d.max() <= m.radius[c] + 1e-9, (link.name, d.max(), m.radius[c])
            checked += 1
    assert checked == len(m.links) >= 12


def test_link_poses_follow_the_urdf_and_the_kinematics():
    rng = np.random.default_rng(3)
    q = _random_q(rng, 6)
    m = capsules.model()
    poses = m.link_poses(q, jaw=0.4)
    u = robot.load_urdf()
    for i in range(len(q)):
        u.update_cfg({**dict(zip(capsules.ACTUATED, q[i])), "jaw": 0.4})
        for name, T in poses.items():
            assert np.abs(u.get_transform(name, u.base_link) - T[i]).max() < 1e-9, name
    frames = kin.fk_frames(q)
    for i, (_, link) in enumerate(robot.CHAIN):
        assert np.abs(poses[link] - frames[:, i]).max() < 1e-9


def test_the_compiled_segments_are_the_urdf_link_poses_carried_to_the_world():
    """segments (the compiled joint tree, where numba is) against the capsule ends placed
    by hand from link_poses (yourdfpy-checked above) and T_world_base, per sample and for one base."""
    rng = np.random.default_rng(5)
    q = _random_q(rng, 40)
    m = capsules.model()
    bases = np.column_stack([rng.uniform(-0.1, 0.1, 40), rng.uniform(-0.1, 0.1, 40), rng.uniform(-np.pi, np.pi, 40)])
    tilted = Rotation.from_euler("YX", [20.0, -7.0], degrees=True).as_matrix()  # a recorded set-up's mount
    for base, tilt in ((bases, None), (bases[7], None), (bases, tilted)):
        for jaw in (0.0, 0.6):
            seg = m.segments(q, base, 0.14, jaw=jaw, tilt=tilt)
            poses = m.link_poses(q, jaw=jaw)
            T_world_base = base_transform(base, 0.14, tilt)
            for c, link in enumerate(m.links):
                T = T_world_base @ poses[link]
                for end, p in ((0, m.a[c]), (1, m.b[c])):
                    hand = np.einsum("nij,j->ni", T[:, :3, :3], p) + T[:, :3, 3]
                    assert np.abs(seg[:, c, end] - hand).max() < 1e-12, (link, end, jaw)
            assert np.abs(seg - m.segments_numpy(q, base, 0.14, jaw=jaw, tilt=tilt)).max() < 1e-12
    assert np.abs(m.segments(q, bases, 0.14, tilt=tilted) - m.segments(q, bases, 0.14)).max() > 0.01


# --------------------------------------------------------------------------- distances


def _brute_segment_distance(p1, q1, p2, q2) -> float:
    """Dense points on the first segment, each exactly projected on the second, then the
    minimum polished by a bounded scalar search (the distance to a segment is convex along a line)."""

    d2 = q2 - p2

    def to_second(s):
        x = p1 + np.multiply.outer(s, q1 - p1)
        t = np.clip((x - p2) @ d2 / max(np.dot(d2, d2), 1e-300), 0, 1)
        return np.linalg.norm(x - (p2 + np.multiply.outer(t, d2)), axis=-1)

    ss = np.linspace(0, 1, 2001)
    values = to_second(ss)
    k = int(np.argmin(values))
    lo, hi = ss[max(k - 1, 0)], ss[min(k + 1, len(ss) - 1)]
    res = minimize_scalar(lambda v: float(to_second(np.array(v))), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-12})
    return min(float(values.min()), float(res.fun))


def test_segment_distance_equals_brute_force_including_degenerate_cases():
    rng = np.random.default_rng(7)
    cases = [rng.normal(size=(4, 3)) * 0.1 for _ in range(150)]
    a = rng.normal(size=3) * 0.1
    d = rng.normal(size=3)
    cases += [np.array([a, a + d * 0.1, a + [0.01, 0, 0], a + [0.01, 0, 0] + d * 0.05]),  # parallel
              np.array([a, a, a + [0.02, 0.01, 0], a + [0.05, -0.03, 0.01]]),  # a point and a segment
              np.array([a, a, a + [0.02, 0, 0], a + [0.02, 0, 0]]),  # two points
              np.array([a, a + d * 0.1, a + d * 0.05, a + d * 0.2])]  # collinear, overlapping
    for p1, q1, p2, q2 in cases:
        got = float(clearance.segment_distance(p1, q1, p2, q2))
        assert abs(got - _brute_segment_distance(p1, q1, p2, q2)) < 1e-6 * 1e-3 + 1e-9, (p1, q1, p2, q2)


@pytest.mark.parametrize("inside", [False, True])
@pytest.mark.slow
def test_arm_distance_equals_brute_force_on_random_configurations(inside, monkeypatch):
    """Both arms at random joints and bases 6–20 cm apart; the minimum over all capsule
    pairs, each by brute force, minus the radii, cut at the port plane as documented."""
    rng = np.random.default_rng(11 + inside)
    m = capsules.model()
    n, base_z = 12, 0.13
    q_l, q_r = _random_q(rng, n), _random_q(rng, n)
    base_l = np.array([0.0, 0.05, np.radians(-20)])
    base_r = np.array([0.02, -0.06, np.radians(200)])
    got = clearance.arm_distance(q_l, base_l, q_r, base_r, base_z, inside=inside)
    monkeypatch.setattr(scoring, "HAVE_NUMBA", False)  # the numpy path gives the same
    numpy_path = clearance.arm_distance(q_l, base_l, q_r, base_r, base_z, inside=inside)
    np.testing.assert_allclose(numpy_path.distance, got.distance, atol=1e-12)
    L, R = m.segments(q_l, base_l, base_z), m.segments(q_r, base_r, base_z)
    if not inside:
        (L, keep_l), (R, keep_r) = clearance.outside(L, base_z), clearance.outside(R, base_z)
    else:
        keep_l = keep_r = np.ones(L.shape[:2], dtype=bool)
    for i in range(n):
        brute = min(_brute_segment_distance(*L[i, c], *R[i, d]) - m.radius[c] - m.radius[d]
                    for c in range(len(m.links)) for d in range(len(m.links)) if keep_l[i, c] and keep_r[i, d])
        assert abs(got.distance[i] - brute) < 1e-6, i
        gap = np.linalg.norm(got.left_point[i] - got.right_point[i])
        c, d = m.links.index(got.left_link[i]), m.links.index(got.right_link[i])
        assert gap == pytest.approx(got.distance[i] + m.radius[c] + m.radius[d], abs=1e-9)


@pytest.mark.parametrize("inside", [False, True])
def test_contacts_flag_exactly_the_capsule_pairs_closer_than_the_threshold(inside):
    """What the dashboard draws red: at every moment, each capsule pair closer than the
    threshold (pair by pair, with segment_distance, itself checked against brute force above),
    the minimum of arm_distance, and its closest points."""
    rng = np.random.default_rng(5 + inside)
    m = capsules.model()
    n, base_z, threshold = 40, 0.13, 0.02
    q_l, q_r = _random_q(rng, n), _random_q(rng, n)
    base_l = np.array([0.0, 0.04, np.radians(-20)])
    base_r = np.array([0.02, -0.04, np.radians(200)])
    got = clearance.contacts(m, q_l, base_l, q_r, base_r, base_z, threshold, inside, chunk=7)
    ref = clearance.arm_distance(q_l, base_l, q_r, base_r, base_z, inside=inside)
    np.testing.assert_allclose(got.distance, ref.distance, atol=1e-12)
    L, R = m.segments(q_l, base_l, base_z), m.segments(q_r, base_r, base_z)
    (cl, keep_l), (cr, keep_r) = ((clearance.outside(S, base_z) if not inside else (S, np.ones(S.shape[:2], bool)))
                                  for S in (L, R))
    C = len(m.links)
    n_close = 0
    for i in range(n):
        brute = {(c, d) for c in range(C) for d in range(C) if keep_l[i, c] and keep_r[i, d]
                 and clearance.segment_distance(*cl[i, c], *cr[i, d]) - m.radius[c] - m.radius[d] < threshold}
        at = got.at(i)
        assert {(c, d) for c, d in zip(*np.nonzero(got.close[i]))} == brute, i
        assert set(at["close"]) == {("left", c) for c, _ in brute} | {("right", d) for _, d in brute}
        for (arm, c), seg in at["close"].items():
            np.testing.assert_allclose(seg, (L if arm == "left" else R)[i, c])  # the whole capsule is drawn
        if brute:
            n_close += 1
            assert at["links"] == (ref.left_link[i], ref.right_link[i])
            np.testing.assert_allclose(at["line"], [ref.left_point[i], ref.right_point[i]], atol=1e-9)
        else:
            assert at["line"] is None and at["distance"] >= threshold
    assert 0 < n_close < n  # both kinds of moment were checked
    none = clearance.contacts(m, q_l, base_l, q_r, base_r, base_z, None, inside)
    assert not none.close.any() and all(none.at(i)["line"] is None for i in range(n))


def test_cutting_at_the_port_plane_keeps_what_is_above():
    seg = np.array([[[0, 0, 0.2], [0, 0, 0.0]], [[0, 0, 0.0], [0, 0, 0.05]], [[0, 0, 0.2], [0, 0, 0.3]]], float)
    cut, keep = clearance.outside(seg, 0.13)
    np.testing.assert_allclose(cut[0], [[0, 0, 0.2], [0, 0, 0.13]])
    np.testing.assert_array_equal(keep, [True, False, True])
    np.testing.assert_allclose(cut[2], seg[2])


def test_the_compiled_cut_matches_the_numpy_path():
    """Every capsule of random configurations at several base heights, many crossing the port
    plane, some wholly below it and one end exactly on it: the compiled cut gives the ends and keep
    flags of the numpy one (clearance.outside)."""
    m = capsules.model()
    q = _random_q(np.random.default_rng(11), 200)
    base = (0.0, 0.04, -0.3)
    z = m.segments(q, base, 0.0)[..., 2]  # heights above the base frame
    on_plane = -z[3, 2, 0]
    for base_z in (0.13, -np.quantile(z, 0.25), -np.median(z), on_plane):
        seg = m.segments(q, base, base_z)
        got = clearance.flagged_rows(m, q, base, base_z, False)
        reference = clearance.packed(*clearance.outside(seg, base_z))
        kept = got[..., 6] > 0
        crossing = (seg[..., 0, 2] < base_z) != (seg[..., 1, 2] < base_z)
        assert kept.any() and not kept.all() and (crossing & kept).sum() > 10  # cut, not only kept or dropped
        np.testing.assert_array_equal(got[..., 6], reference[..., 6])
        np.testing.assert_allclose(got, reference, rtol=0, atol=1e-15)
        assert np.all(got[kept][:, [2, 5]] >= base_z - 1e-15)  # what is kept lies above the plane
        cut, keep = clearance.flagged(m, q, base, base_z, False)
        np.testing.assert_array_equal(keep, kept)
        np.testing.assert_allclose(cut, got[..., :6].reshape(seg.shape), rtol=0, atol=0)


def test_pair_kernel_matches_the_numpy_path(monkeypatch):
    rng = np.random.default_rng(5)
    m = capsules.model()
    segs = {}
    for side, base in (("l", (0.0, 0.04, -0.3)), ("r", (0.0, -0.05, 3.5))):
        rows = []
        for _ in range(3):
            seg, keep = clearance.flagged(m, _random_q(rng, 20), base, 0.13, False)
            rows.append(clearance.packed(seg, keep))
        segs[side] = np.stack(rows).astype(np.float32)  # the search's store (app.pair), as the kernel gets it
    pairs = np.array([[i, j] for i in range(3) for j in range(3)])
    got = pair_checks.pair_clearance(segs["l"], segs["r"], (m.radius, m.radius), pairs, -np.inf)
    monkeypatch.setattr(scoring, "HAVE_NUMBA", False)
    # float32 segment ends: the two paths round differently, to well under a micrometre
    numpy_path = pair_checks.pair_clearance(segs["l"], segs["r"], (m.radius, m.radius), pairs, -np.inf)
    np.testing.assert_allclose(numpy_path, got, atol=1e-6)


# --------------------------------------------------------------------------- ports


def test_port_regions_contain_their_inside_and_edges_only():
    concave = ports.PortRegion([(0, 0), (0.1, 0), (0.1, 0.1), (0.05, 0.03), (0, 0.1)])
    inside = concave.contains([(0.02, 0.02), (0.1, 0.05), (0.05, 0.0), (0, 0)])
    assert inside.all()  # including points on edges and corners
    assert not concave.contains([(0.05, 0.08), (0.11, 0.05), (-0.001, 0.05)]).any()  # the notch, outside
    with pytest.raises(ValueError, match="at least 3"):
        ports.PortRegion([(0, 0), (1, 1)])
    with pytest.raises(ValueError, match="collinear"):
        ports.PortRegion([(0, 0), (1, 1), (2, 2)])
    assert ports.port_separation((0, 0, 1.0), (0.03, 0.04, -2.0)) == pytest.approx(0.05)


def test_pair_settings_are_validated_and_round_trip():
    s = Settings(clearance=None, port_separation=0.1, port_regions={"left": [[0, 0], [0.05, 0], [0, 0.05]]})
    assert Settings.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    assert s.port_region("left").contains([(0.01, 0.01)])[0] and not s.port_region("left").contains([(0.04, 0.04)])[0]
    assert s.port_region("right").contains([Settings().ranges["right"].center[:2]])[0]
    for bad, msg in ((dict(clearance="1cm"), "clearance"), (dict(port_separation=-0.1), "port_separation"),
                     (dict(port_regions={"middle": [[0, 0], [1, 0], [0, 1]]}), "unknown arm"),
                     (dict(pair="yes"), "pair")):
        with pytest.raises(ValueError, match=msg):
            Settings(**bad)


def test_time_alignment_pairs_nearest_samples_and_refuses_no_overlap():
    il, ir = clearance.align(np.arange(5) * 0.1, np.arange(5) * 0.1)
    np.testing.assert_array_equal(il, ir)
    il, ir = clearance.align(np.array([0.0, 0.1, 0.2, 0.3]), np.array([0.09, 0.21, 0.32]))
    np.testing.assert_array_equal(il, [1, 2, 3])  # 0.0 has no right sample within 50 ms
    np.testing.assert_array_equal(ir, [0, 1, 2])
    with pytest.raises(ValueError, match="do not overlap"):
        clearance.align(np.array([0.0, 1.0]), np.array([5.0, 6.0]))


# --------------------------------------------------------------------------- the pair optimum


@pytest.fixture(scope="module")
def operator_a():
    s = Settings(**QUICK)
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    trajs = {arm: rec.arm(arm) for arm in ("left", "right")}
    pats = {arm: pattern.analyze(t.positions, t.rotations, s.workspace) for arm, t in trajs.items()}
    results = optimize.optimize_arms({arm: (p, None) for arm, p in pats.items()}, s)
    return s, results, pats, trajs


def _base(scored):
    return scored.to_array()


@pytest.mark.slow
def test_two_arms_5_cm_apart_facing_each_other_collide_and_are_rejected(operator_a):
    s, results, pats, trajs = operator_a
    bl, br = np.array([0.0, 0.025, np.pi]), np.array([0.0, -0.025, 0.0])  # each body over the other port
    rep = clearance.pair_replay(trajs["left"], trajs["right"], bl, br, s.base_z)
    assert rep.distance.distance.min() < -0.03  # the capsules overlap …
    assert rep.summary()["below_threshold_share"] > 0.5  # … for most of the recording
    tight = s.replace(port_separation=0.0, ranges={
        "left": {"x": (-0.001, 0.001), "y": (0.024, 0.026), "theta_deg": (179.9, 180.1)},
        "right": {"x": (-0.001, 0.001), "y": (-0.026, -0.024), "theta_deg": (-0.1, 0.1)}})
    forced = {arm: _forced_result(results[arm], b, pats[arm], tight) for arm, b in (("left", bl), ("right", br))}
    res = pair.optimize_pair(forced, pats, trajs, tight)
    assert not res.feasible
    assert "clearance binds" in res.message
    assert any("clearance" in v for v in res.unconstrained_violations)


def _forced_result(r, base, wp, settings):
    """A copy of an ArmResult whose candidates are a small grid of its (tight) range."""
    import copy

    out = copy.copy(r)
    grid = grid_bases(settings.ranges[r.arm], 3)
    out.candidates = grid
    out.candidate_parts = Scorer(wp, settings).parts(grid)
    out.refined = ScoredBase(BasePose.from_array(base), 0.0)
    return out


@pytest.mark.slow
def test_the_pair_optimum_meets_every_constraint_on_the_whole_recording(operator_a):
    s, results, pats, trajs = operator_a
    res = pair.optimize_pair(results, pats, trajs, s)
    assert res.feasible
    bl, br = res.bases["left"], res.bases["right"]
    assert ports.port_separation(bl, br) >= s.port_separation
    for arm, b in res.bases.items():
        assert s.port_region(arm).contains(b[None, :2])[0]
        assert res.scores[arm] == pytest.approx(float(Scorer(pats[arm], s)(b[None])[0]), rel=1e-12)
    # An independent check: the numpy capsule distances over every sample.
    rep = clearance.pair_replay(trajs["left"], trajs["right"], bl, br, s.base_z)
    assert rep.distance.distance.min() >= s.clearance
    assert res.clearance["min_clearance_m"] == pytest.approx(rep.distance.distance.min(), abs=1e-9)
    d = res.to_dict()
    assert d["score_lost"] >= -1e-9 and d["total"] == pytest.approx(sum(res.scores.values()))
    # The sample operators' single-arm optima collide (their housings, 8 cm apart): the constraint bites.
    assert res.unconstrained_violations and d["score_lost"] > 0


@pytest.mark.slow
def test_without_constraints_the_pair_is_the_two_single_arm_optima(operator_a):
    s, results, pats, trajs = operator_a
    free = s.replace(clearance=None, port_separation=0.0)
    res = pair.optimize_pair(results, pats, trajs, free)
    assert res.feasible and not res.unconstrained_violations
    for arm in ("left", "right"):
        np.testing.assert_array_equal(res.bases[arm], _base(results[arm].refined))
    assert res.to_dict()["score_lost"] == 0.0
    assert "already meet every constraint" in res.message
    # The tolerance: each arm's own within its port region, nothing joint to check.
    for arm in ("left", "right"):
        t = res.tolerance[arm][0]
        assert t.score == pytest.approx(res.scores[arm]) and t.radius_m > 0
        edge = pair_tolerance.disk_edge(t)
        assert s.port_region(arm).contains(edge[:, :2]).all()
        assert (Scorer(pats[arm], s)(edge) >= t.threshold).all()
    # A separation asked just below the ports' own: both disks shrink until their edges keep it.
    sep = ports.port_separation(res.bases["left"], res.bases["right"])
    tight = free.replace(port_separation=sep - 0.004)
    room = pair_tolerance.pair_tolerance(_no_clearance_search(res, tight, pats, trajs), res.bases, res.scores,
                               {arm: Scorer(pats[arm], tight) for arm in pats}, tight.tolerance_levels)
    for k in range(len(tight.tolerance_levels)):
        r = room["left"][k].radius_m + room["right"][k].radius_m
        assert r == pytest.approx(0.004, abs=1e-9)
        assert room["left"][k].limited_by == "the port separation"


def _no_clearance_search(res, settings, pats, trajs):
    """A pair search's checks (separation, regions) for a pair_tolerance call on its own."""
    il, ir = clearance.align(trajs["left"].t, trajs["right"].t)
    arms = [pair_checks.Arm(arm, trajs[arm], idx, res.bases[arm][None], np.zeros(1), settings)
            for arm, idx in (("left", il), ("right", ir))]
    return pair_checks.Search(*arms, settings, {arm: settings.port_region(arm) for arm in ("left", "right")})


@pytest.mark.slow
def test_the_search_returns_the_best_feasible_candidate_pair(operator_a, monkeypatch):
    """Without refinement, over candidates spread over the ranges, on the first
    recording: the same pair as checking every pair's clearance on every sample."""
    s, results, pats, trajs = operator_a
    monkeypatch.setattr(pair, "REFINE_ROUNDS", 0)
    first = {arm: logs.Trajectory(t.t[: t.breaks[0]], t.positions[: t.breaks[0]], t.rotations[: t.breaks[0]])
             for arm, t in trajs.items()}
    spread = {}
    for arm, r in results.items():
        grid = grid_bases(s.ranges[arm], 3)[::2]  # 14 bases over the whole range
        spread[arm] = _forced_result(r, _base(r.refined), pats[arm], s)
        spread[arm].candidates, spread[arm].candidate_parts = grid, Scorer(pats[arm], s).parts(grid)
    res = pair.optimize_pair(spread, pats, first, s, top=12)
    cands = {}
    for arm, r in spread.items():
        total = scoring.combine(r.candidate_parts, s.alpha)
        best = pair.candidate_indices(r.candidates, total, s.ranges[arm], 12)
        refined = _base(results[arm].refined)
        cands[arm] = (np.vstack([refined[None], r.candidates[best]]),
                      np.concatenate([Scorer(pats[arm], s)(refined[None]), total[best]]))
    feasible = []
    for (bl, sl) in zip(*cands["left"]):
        for (br, sr) in zip(*cands["right"]):
            if ports.port_separation(bl, br) < s.port_separation:
                continue
            rep = clearance.pair_replay(first["left"], first["right"], bl, br, s.base_z)
            if rep.distance.distance.min() >= s.clearance:
                feasible.append((sl + sr, tuple(bl), tuple(br)))
    assert 0 < len(feasible) < len(cands["left"][0]) * len(cands["right"][0])  # the constraints bite, and can be met
    best = max(feasible)
    assert res.feasible and res.total == pytest.approx(best[0], rel=1e-12)
    np.testing.assert_allclose(res.bases["left"], best[1])
    np.testing.assert_allclose(res.bases["right"], best[2])


def test_pair_candidates_are_the_best_bases_and_the_best_of_every_cell():
    rng_ = Settings().ranges["left"]
    bases = grid_bases(rng_, 10)
    total = -np.linalg.norm(bases[:, :2] - [0.0, 0.03], axis=1)  # best near one point
    idx = pair.candidate_indices(bases, total, rng_, top=5, cells=(2, 2, 1))
    assert len(set(idx)) == len(idx)
    np.testing.assert_array_equal(idx[:5], np.argsort(-total, kind="stable")[:5])
    cells = {(bool(b[0] > -0.02), bool(b[1] > 0.03)) for b in bases[idx]}
    assert len(cells) == 4  # every quarter of the range has its best base among the candidates


@pytest.mark.slow
def test_an_impossible_separation_says_the_separation_binds(operator_a):
    s, results, pats, trajs = operator_a
    res = pair.optimize_pair(results, pats, trajs, s.replace(port_separation=0.5))
    assert not res.feasible
    assert "separation" in res.message and "50.0 cm" in res.message


@pytest.mark.slow
def test_optimize_cli_writes_the_pair_and_the_placement_figure(tmp_path, capsys):
    out = tmp_path / "out"
    cli.main(["optimize", str(SAMPLE_LOGS / "operator_c" / "train"), "--samples", "300", "--grid", "12",
              "--epochs", "3", "--out", str(out)])
    printed = capsys.readouterr().out
    assert "[both arms]" in printed and "minimum clearance" in printed
    data = json.loads((out / "result.json").read_text())
    p = data["pair"]
    assert p["feasible"] and p["clearance"]["min_clearance_m"] >= data["settings"]["clearance"]
    assert p["port_separation_m"] >= data["settings"]["port_separation"]
    assert set(p["bases"]) == {"left", "right"} and "score_lost" in p
    page = (out / "report.html").read_text()
    assert page.index("placement from above") < page.index("How well the score surrogates fit")
    assert (out / "placement.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # --no-pair: the arms alone, no pair in the result.
    cli.main(["optimize", str(SAMPLE_LOGS / "operator_c" / "train"), "--samples", "300", "--grid", "12",
              "--epochs", "3", "--no-pair", "--out", str(out)])
    assert "pair" not in json.loads((out / "result.json").read_text())


def test_the_closest_approach_is_said_in_words():
    over = {"min_clearance_m": -0.08, "min_clearance_at_s": 406.6,
            "closest_links": ["outer_insertion_link", "outer_insertion_link"]}
    assert clearance.closest_words(over) == ("the arms overlap by 8.0 cm (the left arm's insertion stage and the right "
                                             "arm's insertion stage) at 6:46.6 (406.6 s)")
    near = {"min_clearance_m": 0.012, "min_clearance_at_s": 3.9, "closest_links": ["tool_main_link", "pitch_top_link"]}
    assert clearance.closest_words(near) == ("the arms come within 1.2 cm (the left arm's instrument shaft and the "
                                             "right arm's top parallelogram bar) at 0:03.9 (3.9 s)")
    import yourdfpy

    from app.resources import URDF_PATH

    links = {link.name for link in yourdfpy.URDF.load(str(URDF_PATH)).robot.links}
    assert set(clearance.LINK_WORDS) <= links  # every word names a drawn link
