"""Working pattern: voxels, visit counts, orientation clusters (with the π wrap)."""


import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app import logs, pattern, simulate, workspace
from app.pattern import Workspace
from app.resources import SAMPLE_LOGS


def test_workspace_grid_and_ids():
    ws = Workspace()
    assert ws.shape == (10, 5, 5) and ws.n_voxels == 250
    c = ws.voxel_centers()
    np.testing.assert_allclose(c[0], [-0.09, -0.04, -0.04])
    np.testing.assert_allclose(c[1], [-0.07, -0.04, -0.04])  # x fastest
    np.testing.assert_allclose(c[10], [-0.09, -0.02, -0.04])  # then y
    np.testing.assert_allclose(c[50], [-0.09, -0.04, -0.02])  # then z
    np.testing.assert_array_equal(ws.voxel_ids(c), np.arange(250))
    assert ws.voxel_ids(np.array([[0.2, 0, 0], [0, 0, -0.051]])).tolist() == [-1, -1]


def test_every_box_is_cells_of_one_lattice():
    default = Workspace()
    np.testing.assert_allclose(default.lower, workspace.LATTICE_ANCHOR, atol=1e-15)
    np.testing.assert_allclose(default.box_center, default.center, atol=1e-15)
    points = np.random.default_rng(3).uniform(-0.15, 0.15, (2000, 3))
    home = default.lattice_index()
    for ws in (Workspace(size=(0.22, 0.1, 0.1)), Workspace(size=(0.24, 0.12, 0.06)),
               Workspace(center=(0.04, -0.02, 0.02)), Workspace(center=(0.013, 0.0, -0.004), size=(0.21, 0.1, 0.1))):
        # the box lies on the lattice, less than half a voxel from where it was asked, whole voxels big
        on = (ws.lower - default.lower) / ws.voxel
        np.testing.assert_allclose(on, np.round(on), atol=1e-9)
        assert np.all(np.abs(ws.box_center - ws.center) <= ws.voxel / 2 + 1e-12), ws
        np.testing.assert_allclose(ws.box_size, np.array(ws.shape) * ws.voxel)
        assert np.all(ws.box_size >= np.array(ws.size) - 1e-12)
        # a voxel of the world is the same voxel in every box: its centre to the bit, its points
        index = ws.lattice_index()
        shared = {tuple(i): v for v, i in enumerate(index)}
        pairs = [(v, shared[tuple(i)]) for v, i in enumerate(home) if tuple(i) in shared]
        assert pairs, ws
        a, b = np.array(pairs).T
        assert np.array_equal(default.voxel_centers()[a], ws.voxel_centers()[b])
        ids_home, ids = default.voxel_ids(points), ws.voxel_ids(points)
        both = (ids_home >= 0) & (ids >= 0)
        assert np.array_equal(home[ids_home[both]], index[ids[both]])
        assert np.array_equal(default.voxel_seeds(0)[a], ws.voxel_seeds(0)[b])  # and its seed
    np.testing.assert_array_equal(default.voxel_seeds(7), 7 + np.arange(250))  # the default box's as before


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(size=(0.2, -0.1, 0.1)), "positive"),
        (dict(size=(0.2, 0.1, np.nan)), "positive"),
        (dict(voxel=0.0), "voxel size"),
        (dict(voxel=0.5), "no voxel fits"),
        (dict(size=(2.0, 2.0, 2.0), voxel=0.01), "maximum is 100000"),
        (dict(center=(0, 0)), "centre"),
    ],
)
def test_workspace_validation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Workspace(**kwargs)


def _around(R0, n, spread, seed):
    rng = np.random.default_rng(seed)
    return (Rotation.from_matrix(R0) * Rotation.from_rotvec(rng.normal(0, spread, (n, 3)))).as_matrix()


def test_two_orientation_clusters_are_found_with_proper_means():
    A = Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix()
    B = Rotation.from_rotvec([1.4, 0.7, -1.1]).as_matrix()
    R = np.concatenate([_around(A, 150, 0.05, 1), _around(B, 90, 0.05, 2)])
    means, sizes, bw = pattern.cluster_orientations(R)
    assert sizes.tolist() == [150, 90] and bw is not None
    for M, ref in zip(means, (A, B)):
        assert Rotation.from_matrix(M.T @ ref).magnitude() < 0.02


def test_cluster_straddling_the_rotation_vector_wrap_stays_one_cluster():
    # Rotations of nearly π about z: their rotation vectors flip between +π z and -π z.
    R0 = Rotation.from_rotvec([0, 0, np.pi]).as_matrix()
    R = _around(R0, 200, 0.04, 3)
    rv = Rotation.from_matrix(R).as_rotvec()
    assert (rv[:, 2] > 0).any() and (rv[:, 2] < 0).any()  # the data really straddles the wrap
    means, sizes, _ = pattern.cluster_orientations(R)
    assert sizes.tolist() == [200]
    assert Rotation.from_matrix(means[0].T @ R0).magnitude() < 0.01
    naive = Rotation.from_rotvec(rv.mean(axis=0))  # what averaging vectors would give
    assert Rotation.from_matrix(naive.as_matrix().T @ R0).magnitude() > 1.0


def test_few_samples_fall_back_to_one_cluster_deterministically():
    R = Rotation.random(2, random_state=0).as_matrix()
    means, sizes, bw = pattern.cluster_orientations(R)
    assert sizes.tolist() == [2] and bw is None
    assert np.allclose(means, pattern.cluster_orientations(R)[0])


def test_analyze_counts_clusters_and_flat_representatives():
    ws = Workspace()
    rng = np.random.default_rng(0)
    p = np.concatenate([rng.normal([0.01, 0.0, 0.0], 0.002, (300, 3)), [[0.5, 0, 0]]])
    R = np.concatenate(
        [_around(np.eye(3), 200, 0.05, 1), _around(Rotation.from_rotvec([0, 1.5, 0]).as_matrix(), 101, 0.05, 2)]
    )
    wp = pattern.analyze(p, R, ws)
    assert wp.n_samples == 301 and wp.n_outside == 1
    assert wp.visit_counts.sum() == 300
    v = ws.voxel_ids(np.array([[0.01, 0.0, 0.0]]))[0]
    assert wp.visit_counts[v] >= 250
    assert len(wp.rep_positions) == len(wp.rep_rotations) == len(wp.rep_visited) == len(wp.rep_voxel)
    vis = wp.rep_visited
    assert set(wp.rep_voxel[vis]) == set(np.flatnonzero(wp.visit_counts))
    assert wp.rep_count[vis].sum() == 300 and np.all(wp.rep_count[~vis] == 0)
    # unvisited voxels carry the global orientations at their centres
    n_global = len(wp.global_sizes)
    assert (~vis).sum() == n_global * (ws.n_voxels - len(wp.visited_voxels))
    np.testing.assert_allclose(wp.rep_positions, wp.voxel_centers[wp.rep_voxel])
    assert wp.to_dict()["voxels"][0]["clusters"]
    # without durations every sample counts a second; "voxel" weighting is the paper's 1 each
    assert wp.rep_time[vis].sum() == pytest.approx(300) and np.all(wp.rep_time[~vis] == 0)
    np.testing.assert_array_equal(wp.weights("voxel"), np.ones(len(vis)))


def test_time_weighting_follows_the_recording_time_per_voxel():
    ws = Workspace()
    rng = np.random.default_rng(4)
    # 100 samples in one voxel at 10 Hz (10 s), 100 in another at 100 Hz (1 s)
    a, b = ws.voxel_centers()[[10, 200]]
    p = np.concatenate([a + rng.normal(0, 1e-4, (100, 3)), b + rng.normal(0, 1e-4, (100, 3))])
    R = _around(np.eye(3), 200, 0.02, 3)
    t = np.concatenate([np.arange(100) * 0.1, 10.0 + np.arange(100) * 0.01])
    wp = pattern.analyze(p, R, ws, durations=logs.Trajectory(t, p, R).durations())
    vis = wp.rep_visited
    time_a = wp.rep_time[vis & (wp.rep_voxel == 10)].sum()
    time_b = wp.rep_time[vis & (wp.rep_voxel == 200)].sum()
    assert time_a == pytest.approx(10.0, abs=0.06) and time_b == pytest.approx(1.0, abs=0.06)
    assert wp.rep_time.sum() == pytest.approx(t[-1] - t[0])
    w = wp.weights("time")
    assert w[vis].sum() == pytest.approx(vis.sum()) and np.all(w[~vis] == 1.0)
    per_voxel = {v: w[vis & (wp.rep_voxel == v)].sum() for v in (10, 200)}
    assert per_voxel[10] / per_voxel[200] == pytest.approx(time_a / time_b)
    assert {v["id"]: v["time_s"] for v in wp.to_dict()["voxels"]}[10] == pytest.approx(time_a)
    with pytest.raises(ValueError, match="weighting must be one of"):
        wp.weights("visits")
    with pytest.raises(ValueError, match="durations must be 200 finite times"):
        pattern.analyze(p, R, ws, durations=np.full(200, np.nan))


def test_analyze_is_deterministic_and_rejects_bad_rotations():
    rec = logs.load(SAMPLE_LOGS / "operator_c" / "test")
    tr = rec.arm("left")
    a = pattern.analyze(tr.positions[:3000], tr.rotations[:3000])
    b = pattern.analyze(tr.positions[:3000], tr.rotations[:3000])
    np.testing.assert_allclose(a.rep_rotations, b.rep_rotations, rtol=0, atol=1e-12)
    bad = tr.rotations[:10].copy()
    bad[3] *= -1
    with pytest.raises(ValueError, match="rotation 3 is a reflection"):
        pattern.analyze(tr.positions[:10], bad)


def _pattern(op, split, arm="left"):
    tr = logs.load(SAMPLE_LOGS / op / split).arm(arm)
    return pattern.analyze(tr.positions, tr.rotations)


@pytest.mark.slow
def test_sample_operators_differ_and_train_test_agree():
    names = [op.name for op in simulate.SAMPLE_OPERATORS]
    train = {n: _pattern(n, "train") for n in names}
    test = {n: _pattern(n, "test") for n in names}

    def tv(a, b):  # total-variation distance of the visit distributions
        return 0.5 * np.abs(a.visit_counts / a.visit_counts.sum() - b.visit_counts / b.visit_counts.sum()).sum()

    def orient(a, b):  # geodesic distance of the dominant global orientations [rad]
        return Rotation.from_matrix(a.global_rotations[0].T @ b.global_rotations[0]).magnitude()

    for n in names:
        same = tv(train[n], test[n])
        others = [tv(train[m], test[n]) for m in names if m != n]
        assert same < min(others), (n, same, others)
        for m in names:
            if m != n:
                assert tv(train[n], train[m]) > 0.3
                assert orient(train[n], train[m]) > 0.1


def test_ray_picks_the_first_voxel_it_enters():
    ws = Workspace()
    ids = np.arange(ws.n_voxels)
    c = ws.voxel_centers()
    # A ray along +x through the row of voxels at y = 0, z = 0 enters the left-most one first.
    row = np.flatnonzero((np.abs(c[:, 1]) < 1e-9) & (np.abs(c[:, 2]) < 1e-9))
    first = row[np.argmin(c[row, 0])]
    assert ws.first_hit(np.array([-1.0, 0.0, 0.0]), np.array([1.0, 0, 0]), ids) == first
    # restricted to a subset, the first of that subset along the ray
    assert ws.first_hit(np.array([-1.0, 0.0, 0.0]), np.array([1.0, 0, 0]), row[3:]) == row[3]
    assert ws.first_hit(np.array([-1.0, 0.0, 0.0]), np.array([-1.0, 0, 0]), ids) is None  # pointing away
    assert ws.first_hit(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0]), []) is None


def _sklearn_mean_shift(X, bw):
    import sklearn
    from sklearn.cluster import MeanShift

    with sklearn.config_context(assume_finite=True, skip_parameter_validation=True):
        try:
            return MeanShift(bandwidth=bw, bin_seeding=True, min_bin_freq=3, cluster_all=True).fit(X).labels_
        except ValueError:  # no seed bin with min_bin_freq points
            return None


def _local_chart(R):
    rots = Rotation.from_matrix(R)
    return (rots.mean().inv() * rots).as_rotvec()


@pytest.mark.parametrize("case", range(12))
def test_vectorised_mean_shift_matches_scikit_learn(case):
    """The reference stays scikit-learn's MeanShift: same labels, same silhouette."""
    from sklearn.metrics import euclidean_distances, silhouette_score

    rng = np.random.default_rng(case)
    if case < 4:  # random blobs of rotation vectors, 3 to 120 samples
        k = rng.integers(1, 4)
        X = np.concatenate([rng.normal(rng.normal(0, 0.6, 3), rng.uniform(0.03, 0.2), (rng.integers(2, 40), 3))
                            for _ in range(k)])
    elif case < 8:  # uniform clutter
        X = rng.uniform(-1, 1, (rng.integers(3, 120), 3))
    else:  # clusters straddling the |ω| = π wrap, in the chart cluster_orientations uses
        R0 = Rotation.from_rotvec([0, 0, np.pi]).as_matrix()
        R1 = Rotation.from_rotvec([np.pi * 0.7, 0.4, 0]).as_matrix()
        X = _local_chart(np.concatenate([_around(R0, 60, 0.05, case), _around(R1, 30, 0.08, case + 50)]))
    D = pattern.distances(X)
    np.testing.assert_allclose(D, euclidean_distances(X), rtol=0, atol=1e-12)
    for bw in pattern.DEFAULT_BANDWIDTHS:
        ref, got = _sklearn_mean_shift(X, bw), pattern.mean_shift(X, bw)
        assert (ref is None) == (got is None)
        if ref is None:
            continue
        np.testing.assert_array_equal(got, ref)
        if 1 < len(np.unique(ref)) < len(X):
            assert pattern.silhouette(D, got) == pytest.approx(silhouette_score(X, ref), abs=1e-12)


def test_a_box_moved_or_resized_reuses_the_clusters_of_the_voxels_it_keeps(monkeypatch):
    tr = logs.load(SAMPLE_LOGS / "operator_c" / "train").arm("right")
    first = pattern.analyze(tr.positions, tr.rotations, Workspace(), durations=tr.durations())
    real, calls = pattern.cluster_orientations, []
    monkeypatch.setattr(pattern, "cluster_orientations", lambda *a, **k: calls.append(1) or real(*a, **k))
    for ws in (Workspace(size=(0.24, 0.1, 0.1)), Workspace(center=(0.0, -0.02, 0.02)),
               Workspace(center=(0.01, 0.0, 0.0), size=(0.22, 0.12, 0.1))):
        calls.clear()
        reused = pattern.analyze(tr.positions, tr.rotations, ws, durations=tr.durations(), reuse=first)
        n_new = len(calls)
        fresh = pattern.analyze(tr.positions, tr.rotations, ws, durations=tr.durations())
        assert len(calls) - n_new == len(fresh.clusters) + 1  # whole: every visited voxel and the global
        kept = set(map(tuple, first.workspace.lattice_index()[first.visited_voxels]))
        entered = [v for v in fresh.visited_voxels if tuple(ws.lattice_index()[v]) not in kept]
        assert n_new == len(entered) < len(fresh.clusters), ws  # only the voxels that entered
        for name in ("rep_positions", "rep_rotations", "rep_visited", "rep_count", "rep_time", "visit_counts"):
            assert np.array_equal(getattr(reused, name), getattr(fresh, name)), (ws, name)
        assert reused.clusters_of == fresh.clusters_of == first.clusters_of
    # another recording's pattern, or another seed's, is no source of clusters: all computed afresh
    other = logs.load(SAMPLE_LOGS / "operator_d" / "train").arm("right")
    for source in (pattern.analyze(other.positions, other.rotations, Workspace()),
                   pattern.analyze(tr.positions, tr.rotations, Workspace(), seed=5)):
        calls.clear()
        p = pattern.analyze(tr.positions, tr.rotations, Workspace(size=(0.24, 0.1, 0.1)), reuse=source)
        assert len(calls) == len(p.clusters) + 1
