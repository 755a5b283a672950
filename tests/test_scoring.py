"""Exact scores: a hand-checked case, a per-pose loop reference, α, invariance, validation."""

import os
import subprocess
import sys
import threading

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app import capsules, clearance, scoring
from app import kinematics as kin
from app.arm_model import ArmModel
from app.scorer import Scorer
from tests.helpers import T_world_base as _T_world_base
from tests.helpers import scoring_scene as _scene

CLASSIC = ArmModel.classic()

BACKENDS = ["numpy"] + (["numba"] if scoring.HAVE_NUMBA else [])


def _loop_reference(bases, positions, rotations, visited, alpha, base_z):
    """One base and one pose at a time through the public ik/jacobian."""
    out = []
    for X, Y, theta in bases:
        T_base_world = np.linalg.inv(_T_world_base(X, Y, theta, base_z))
        total = 0.0
        for p, R, v in zip(positions, rotations, visited):
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, p
            q, ok = kin.ik(T_base_world @ T)
            if not ok[0]:
                continue
            J = kin.jacobian(q)[0]
            lin = np.linalg.eigvalsh(J[:3] @ J[:3].T)
            ang = np.linalg.eigvalsh(J[3:] @ J[3:].T)
            jm = np.mean(1 - np.abs(q[0] - CLASSIC.q_mid) / CLASSIC.q_half_range)
            s = jm + np.sqrt(lin[0] / lin[-1]) + np.sqrt(ang[0] / ang[-1])
            total += (1.0 if v else alpha) * s
        out.append(total)
    return np.array(out)


@pytest.mark.parametrize("backend", BACKENDS)
def test_hand_checked_case(backend):
    # q at the middle of every range: joint margin 1. Shaft straight down, tool point
    # 0.1135 m below the RCM: J_v J_vᵀ = diag(0.1135², 0.1135² + 0.0091², 1) and
    # J_ω J_ωᵀ = diag(2, 2, 1), so LM = 0.1135 and AM = 1/√2.
    T = _T_world_base(0.1, -0.2, 0.5, 0.3) @ kin.fk(CLASSIC.q_mid)
    expected = 1.0 + 0.1135 + np.sqrt(0.5)
    base = [[0.1, -0.2, 0.5]]
    args = (T[:, :3, 3], T[:, :3, :3])
    s = scoring.score_bases(base, *args, np.array([True]), 0.4, 0.3, backend=backend)
    assert s[0] == pytest.approx(expected, abs=1e-12)
    s = scoring.score_bases(base, *args, np.array([False]), 0.4, 0.3, backend=backend)
    assert s[0] == pytest.approx(0.4 * expected, abs=1e-12)
    parts = scoring.score_poses(base[0], *args, 0.3, backend=backend)
    assert parts.reachable[0]
    assert parts.joint_margin[0] == pytest.approx(1.0, abs=1e-12)
    assert parts.lm[0] == pytest.approx(0.1135, abs=1e-12)
    assert parts.am[0] == pytest.approx(np.sqrt(0.5), abs=1e-12)
    np.testing.assert_allclose(parts.q[0], CLASSIC.q_mid, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_matches_per_pose_loop(backend):
    bases, p, R, visited = _scene(n_poses=60, n_bases=25)
    ref = _loop_reference(bases, p, R, visited, 0.35, 0.15)
    got = scoring.score_bases(bases, p, R, visited, 0.35, 0.15, backend=backend)
    assert np.abs(got - ref).max() < 1e-9
    assert ref.min() < ref.max()  # the scene really varies


def test_backends_agree_on_a_larger_scene():
    if not scoring.HAVE_NUMBA:
        pytest.skip("numba not installed")
    bases, p, R, visited = _scene(n_poses=400, n_bases=400, seed=3)
    a = scoring.score_bases(bases, p, R, visited, 0.2, 0.15, backend="numba")
    b = scoring.score_bases(bases, p, R, visited, 0.2, 0.15, backend="numpy")
    assert np.abs(a - b).max() < 1e-9
    pa = scoring.score_poses(bases[7], p, R, 0.15, backend="numba")
    pb = scoring.score_poses(bases[7], p, R, 0.15, backend="numpy")
    np.testing.assert_array_equal(pa.reachable, pb.reachable)
    for name in ("joint_margin", "lm", "am"):
        assert np.abs(getattr(pa, name) - getattr(pb, name)).max() < 1e-12


#: A mount tilted 25° about its y axis, then 10° about its x axis: its x axis keeps heading 0.
TILT = Rotation.from_euler("YX", [25.0, 10.0], degrees=True).as_matrix()


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_tilted_mount_scores_the_poses_its_own_forward_kinematics_reaches(backend):
    """Poses made by fk at a tilted base, T_world_base = Trans · Rz(Θ) · R_tilt, come back as the
    very joint values with that tilt, and not without it."""
    from app.base_pose import base_transform

    rng = np.random.default_rng(5)
    q = rng.uniform(CLASSIC.q_min * 0.8, CLASSIC.q_max * 0.8, size=(80, 6))
    q[:, 2] = rng.uniform(0.08, 0.2, len(q))
    base = np.array([0.03, -0.01, 0.7])
    T_world = base_transform(base, 0.14, TILT) @ kin.fk(q)
    got = scoring.score_poses(base, T_world[:, :3, 3], T_world[:, :3, :3], 0.14, tilt=TILT, backend=backend)
    apart = lambda a, b: np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)  # noqa: E731 - joint values, by the turn
    assert got.reachable.all()
    assert apart(got.q, q).max() < 1e-9
    upright = scoring.score_poses(base, T_world[:, :3, 3], T_world[:, :3, :3], 0.14, backend=backend)
    assert np.where(upright.reachable[:, None], apart(upright.q, q), 1.0).max() > 0.05


def test_backends_agree_on_a_tilted_mount():
    if not scoring.HAVE_NUMBA:
        pytest.skip("numba not installed")
    bases, p, R, visited = _scene(n_poses=300, n_bases=200, seed=4)
    a = scoring.score_bases(bases, p, R, visited, 0.3, 0.15, tilt=TILT, backend="numba", parts=True)
    b = scoring.score_bases(bases, p, R, visited, 0.3, 0.15, tilt=TILT, backend="numpy", parts=True)
    assert np.abs(a - b).max() < 1e-9
    upright = scoring.score_bases(bases, p, R, visited, 0.3, 0.15, backend="numba", parts=True)
    assert np.abs(a - upright).max() > 1.0  # the tilt matters


def test_a_tilt_that_is_not_a_rotation_is_refused():
    bases, p, R, visited = _scene(n_poses=5, n_bases=2)
    with pytest.raises(ValueError, match="tilt: not a rotation"):
        scoring.score_bases(bases, p, R, visited, 0.5, 0.15, tilt=2 * np.eye(3))


@pytest.mark.parametrize("backend", BACKENDS)
def test_alpha_zero_and_one(backend):
    bases, p, R, visited = _scene(seed=4)
    per_pose = np.stack([scoring.score_poses(b, p, R, 0.15, backend=backend).total for b in bases])
    s0 = scoring.score_bases(bases, p, R, visited, 0.0, 0.15, backend=backend)
    s1 = scoring.score_bases(bases, p, R, visited, 1.0, 0.15, backend=backend)
    np.testing.assert_allclose(s0, per_pose[:, visited].sum(axis=1), atol=1e-9)
    np.testing.assert_allclose(s1, per_pose.sum(axis=1), atol=1e-9)
    assert np.all(s1 >= s0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_invariant_under_a_common_yaw_of_scene_and_base(backend):
    bases, p, R, visited = _scene(seed=5)
    phi = 0.83
    Rz = Rotation.from_euler("z", phi).as_matrix()
    bases_rot = bases.copy()
    bases_rot[:, :2] = bases[:, :2] @ Rz[:2, :2].T
    bases_rot[:, 2] += phi
    a = scoring.score_bases(bases, p, R, visited, 0.5, 0.15, backend=backend)
    b = scoring.score_bases(bases_rot, p @ Rz.T, Rz @ R, visited, 0.5, 0.15, backend=backend)
    assert np.abs(a - b).max() < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
def test_chunking_progress_and_cancel(backend, monkeypatch):
    bases, p, R, visited = _scene(n_bases=50, seed=6)
    full = scoring.score_bases(bases, p, R, visited, 0.5, 0.15, backend=backend)
    monkeypatch.setattr(scoring, "_NUMBA_CHUNK_BASES", 7)
    monkeypatch.setattr(scoring, "_NUMPY_CHUNK_EVALS", 7 * len(p))
    seen = []
    chunked = scoring.score_bases(bases, p, R, visited, 0.5, 0.15, backend=backend, progress=seen.append)
    np.testing.assert_allclose(chunked, full, rtol=0, atol=1e-12)
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) == 8
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 2

    with pytest.raises(scoring.Cancelled):
        scoring.score_bases(bases, p, R, visited, 0.5, 0.15, backend=backend, cancel=cancel)


def test_joint_weights_change_the_margin():
    bases, p, R, visited = _scene(seed=7)
    w = np.array([1, 1, 0, 0, 0, 0.0])
    parts = scoring.score_poses(bases[0], p, R, 0.15, joint_weights=w)
    q = parts.q[parts.reachable]
    expected = 1 - np.abs(q[:, :2] - CLASSIC.q_mid[:2]) / CLASSIC.q_half_range[:2]
    np.testing.assert_allclose(parts.joint_margin[parts.reachable], expected.mean(axis=1), atol=1e-12)


def test_empty_inputs():
    out = scoring.score_bases(np.zeros((4, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0, bool), 0.5, 0.1)
    np.testing.assert_array_equal(out, np.zeros(4))


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda a: a.update(bases=np.zeros((3, 2))), "bases must have shape"),
        (lambda a: a["bases"].__setitem__((1, 0), np.nan), "bases: row 1 is not finite"),
        (lambda a: a["positions"].__setitem__((2, 1), np.inf), "position 2 is not finite"),
        (lambda a: a.update(rotations=a["rotations"][:-1]), "rotations must have shape"),
        (lambda a: a["rotations"].__setitem__((3, 0, 0), 1.5), "rotation 3 is not orthonormal"),
        (lambda a: a["rotations"].__setitem__(4, -a["rotations"][4]), "rotation 4 is a reflection"),
        (lambda a: a.update(visited=np.ones(len(a["positions"]))), "visited must be a bool array"),
        (lambda a: a.update(alpha=1.5), r"alpha must be in \[0, 1\]"),
        (lambda a: a.update(alpha=np.nan), r"alpha must be in \[0, 1\]"),
        (lambda a: a.update(base_z=np.inf), "base_z must be finite"),
    ],
)
def test_validation_messages(mutate, message):
    bases, p, R, visited = _scene(n_poses=10, n_bases=3)
    args = dict(bases=bases, positions=p, rotations=R, visited=visited, alpha=0.5, base_z=0.15)
    mutate(args)
    with pytest.raises(ValueError, match=message):
        scoring.score_bases(**args)


@pytest.mark.skipif(not scoring.HAVE_NUMBA, reason="numba not installed")
def test_kernel_atan2_matches_numpy():
    from app import _score_kernels as _kernels

    rng = np.random.default_rng(8)
    y = rng.normal(size=2000) * rng.choice([1e-6, 1.0, 1e6], 2000)
    x = rng.normal(size=2000)
    got = np.array([_kernels._atan2(a, b) for a, b in zip(y, x)])
    assert np.abs(got - np.arctan2(y, x)).max() < 2e-15  # a few ulps: FMA or not
    for a, b in [(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 0.0), (1.0, 1.0)]:
        # a few ulps: with or without FMA the last bit may differ from libm's
        assert _kernels._atan2(a, b) == pytest.approx(np.arctan2(a, b), abs=1e-15)


@pytest.mark.skipif(not scoring.HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("eigs", [(1.0, 2e-3, 2e-3 + 1e-10), (1.0, 1.0, 1e-4), (1.0, 1.0 - 1e-9, 0.3),
                                  (1.0, 1.0, 1.0), (2.0, 0.5, 0.1), (1.0, 1e-14, 0.0), (5.0, 5.0, 0.0)])
def test_kernel_inverse_condition_is_accurate_near_repeated_eigenvalues(eigs):
    from app import _score_kernels as _kernels

    for seed in range(20):
        Q = Rotation.random(random_state=seed).as_matrix()
        A = Q @ np.diag(eigs) @ Q.T
        got = _kernels._inv_cond(A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2])
        assert got == pytest.approx(np.sqrt(min(eigs) / max(eigs)), abs=1e-7 if min(eigs) < 1e-12 else 1e-12)


def test_pose_parts_sum_to_the_final_score():
    bases, p, R, visited = _scene(seed=9)
    s = scoring.score_bases(bases[:5], p, R, visited, 0.4, 0.15)
    for b, expected in zip(bases[:5], s):
        assert scoring.score_poses(b, p, R, 0.15).final(visited, 0.4) == pytest.approx(expected, abs=1e-9)


def test_chunks_are_bounded_by_evaluations_so_cancel_is_prompt(monkeypatch):
    bases, p, R, visited = _scene(n_poses=50, n_bases=40, seed=10)
    monkeypatch.setattr(scoring, "_NUMBA_CHUNK_EVALS", 10 * len(p))
    monkeypatch.setattr(scoring, "_NUMPY_CHUNK_EVALS", 10 * len(p))
    seen = []
    scoring.score_bases(bases, p, R, visited, 0.5, 0.15, progress=seen.append)
    assert len(seen) == 4  # 40 bases in chunks of 10, whatever the base cap


@pytest.mark.skipif(not scoring.HAVE_NUMBA, reason="numba not installed")
def test_two_threads_score_at_once_under_the_workqueue_layer():
    """numba's workqueue layer (where neither OpenMP nor TBB is present) aborts the process
    on concurrent parallel launches; the dashboard's two workers score at the same time."""
    import os
    import subprocess
    import sys

    code = """
import threading, numpy as np, numba
from tests.helpers import scoring_scene as _scene
from app import scoring
bases, p, R, visited = _scene(n_poses=120, n_bases=6000, seed=4)
ref = scoring.score_bases(bases, p, R, visited, 0.5, 0.15)
scoring._NUMBA_CHUNK_BASES = 50  # many short launches: the two threads' launches overlap
assert numba.threading_layer() == "workqueue", numba.threading_layer()
results = []
def run():
    for _ in range(4):
        results.append(scoring.score_bases(bases, p, R, visited, 0.5, 0.15))
threads = [threading.Thread(target=run) for _ in range(2)]
[t.start() for t in threads]; [t.join() for t in threads]
assert len(results) == 8 and all(np.abs(r - ref).max() < 1e-12 for r in results)
print("ok")
"""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "NUMBA_THREADING_LAYER": "workqueue"})
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_parts_serve_every_alpha_from_one_pass(backend):
    if backend == "numba" and not scoring.HAVE_NUMBA:
        pytest.skip("numba not installed")
    bases, p, R, visited = _scene(n_poses=80, n_bases=30, seed=12)
    parts = scoring.score_bases(bases, p, R, visited, 0.0, 0.15, parts=True, backend=backend)
    assert parts.shape == (30, 2)
    refs = {alpha: _loop_reference(bases, p, R, visited, alpha, 0.15) for alpha in (0.0, 0.3, 1.0)}
    for alpha, ref in refs.items():
        assert np.abs(scoring.combine(parts, alpha) - ref).max() < 1e-9
        assert np.abs(scoring.score_bases(bases, p, R, visited, alpha, 0.15, backend=backend) - ref).max() < 1e-9
    assert np.abs(parts[:, 0] - refs[0.0]).max() < 1e-9 and parts[:, 1].max() > 0  # α = 0: the visited part alone


@pytest.mark.skipif(not scoring.HAVE_NUMBA, reason="numba not installed")
def test_waiting_for_the_kernels_says_so_and_can_be_cancelled(monkeypatch):
    held = scoring._Compiler()
    held.thread = threading.current_thread()  # nothing starts a compile
    monkeypatch.setattr(scoring, "_compiler", held)
    notes = []
    with pytest.raises(scoring.Cancelled):
        scoring.wait_for_kernels(lambda text, waited: notes.append((text, waited)), cancel=lambda: len(notes) >= 2,
                                 poll_s=0.01)
    assert [n[0] for n in notes] == [scoring.COMPILE_NOTE] * 2 and notes[1][1] >= notes[0][1] >= 0
    assert held.asked == ["bases", "poses"]  # the scoring sets, unless the caller names others
    assert not scoring.ready(("poses",))
    held.ready["poses"].set()
    assert scoring.ready(("poses",)) and not scoring.ready(("poses", "bases"))
    threading.Timer(0.05, held.ready["bases"].set).start()
    scoring.wait_for_kernels(poll_s=0.01)  # returns once the compile is done
    held.errors["poses"] = RuntimeError("LLVM failed")
    assert not scoring.ready(("poses",))  # compiled, but failed: not usable
    with pytest.raises(RuntimeError, match="compiling the scoring kernels failed: LLVM failed"):
        scoring.wait_for_kernels()
    scoring.wait_for_kernels(kernels=("bases",))  # another set's failure is not this one's
    with pytest.raises(ValueError, match="unknown kernel sets.*'tables'"):
        scoring.wait_for_kernels(kernels=("tables",))


def test_float32_is_asked_for_by_name_and_the_numpy_path_stays_float64():
    bases, p, R, visited = _scene(n_poses=60, n_bases=5, seed=4)
    with pytest.raises(ValueError, match="dtype must be float64 or float32, got float16"):
        scoring.score_bases(bases, p, R, visited, 0.3, 0.15, dtype=np.float16)
    exact = scoring.score_bases(bases, p, R, visited, 0.3, 0.15, backend="numpy")
    np.testing.assert_allclose(scoring.score_bases(bases, p, R, visited, 0.3, 0.15, backend="numpy",
                                                   dtype=np.float32), exact, rtol=0, atol=1e-12)


@pytest.mark.skipif(not scoring.HAVE_NUMBA, reason="numba not installed")
def test_a_command_compiles_and_caches_only_the_kernels_it_asks_for(tmp_path):
    """Asked for the per-pose kernel and the float32 screen, a first run compiles those two alone;
    asked again in a new process with the same cache, they load: numba compiles nothing (the
    second run after install starts at once)."""
    child = (
        "import sys, numba; from app import scoring, _score_kernels as k, _clearance_kernels as c\n"
        "scoring.wait_for_kernels(kernels=('poses', 'screen'))\n"
        "print(len(k.pose_terms.signatures), len(k.score_parts.signatures), len(c.pair_clearance.signatures),"
        " sum(k.pose_terms.stats.cache_misses.values()) + sum(k.score_parts.stats.cache_misses.values()),"
        " sum(k.pose_terms.stats.cache_hits.values()) + sum(k.score_parts.stats.cache_hits.values()))\n"
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    runs = [subprocess.run([sys.executable, "-c", child], env=env, capture_output=True, text=True, timeout=300)
            for _ in range(2)]
    assert all(r.returncode == 0 for r in runs), [r.stderr for r in runs]
    first, second = ([int(v) for v in r.stdout.split()] for r in runs)
    assert first == [1, 1, 0, 2, 0]  # compiled pose_terms and float32 score_parts only: cache misses
    assert second == [1, 1, 0, 0, 2]  # loaded from the cache the first run wrote


@pytest.mark.skipif(not scoring.HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("backend", BACKENDS)
def test_scoring_poses_from_many_bases_is_scoring_them_from_each(backend):
    bases, p, R, _ = _scene(seed=6, n_bases=4)
    each = scoring.score_poses_each(bases, p, R, 0.15, backend=backend, tilt=TILT)
    assert len(each) == len(bases)
    for b, got in zip(bases, each):
        one = scoring.score_poses(b, p, R, 0.15, backend=backend, tilt=TILT)
        for name in ("joint_margin", "lm", "am", "q"):
            np.testing.assert_allclose(getattr(got, name), getattr(one, name), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(got.reachable, one.reachable)
    assert 0 < each[0].reachable.sum() < len(p) or 0 < each[1].reachable.sum() < len(p)
    with pytest.raises(ValueError, match="rotation 2 is not orthonormal"):
        bad = R.copy()
        bad[2] *= 2.0
        scoring.score_poses_each(bases, p, bad, 0.15, backend=backend)


def test_every_kernel_compiles_once_for_the_types_its_callers_pass():
    """The cold compile stays in seconds only while each kernel has one signature: a caller
    passing another layout or dtype would compile it again (and the warm-up would miss it)."""
    from app import _score_kernels as _kernels

    scoring.wait_for_kernels(kernels=scoring.KERNEL_SETS)
    bases, p, R, visited = _scene(n_poses=300, n_bases=7, seed=3)
    scoring.score_bases(bases, p, R, visited, 0.3, 0.15)
    scoring.score_poses(bases[0], p, R, 0.15)

    model = capsules.model()
    q = np.zeros((5, 6))
    q[:, 2] = 0.1
    model.segments(q, bases[0], 0.15)
    model.segments(q, bases[:5], 0.15, jaw=0.3)
    clearance.flagged_rows(model, q, bases[0], 0.15, False)
    clearance.flagged(model, q, bases[:5], 0.15, False)
    from app import _clearance_kernels

    scoring.score_bases(bases, p, R, visited, 0.3, 0.15, dtype=np.float32)
    for module, names in ((_kernels, ("pose_terms",)),
                          (_clearance_kernels, ("pair_clearance", "sample_clearance", "capsule_segments",
                                                "port_rows"))):
        for name in names:
            assert len(getattr(module, name).signatures) == 1, (name, getattr(module, name).signatures)
    # score_parts: one signature per precision (float64, the screens' float32)
    assert len(_kernels.score_parts.signatures) == 2, _kernels.score_parts.signatures


@pytest.mark.skipif(not scoring.HAVE_NUMBA, reason="numba not installed")
def test_kernels_run_on_their_own_thread_with_the_callers_thread_count():
    import numba

    seen = []

    def probe():
        seen.append((threading.current_thread().name, numba.get_num_threads()))

    scoring.launch(probe)
    before = numba.get_num_threads()
    numba.set_num_threads(1)  # what a study's worker process does
    try:
        scoring.launch(probe)
    finally:
        numba.set_num_threads(before)
    assert seen[0] == (seen[0][0], before) and seen[1][1] == 1
    assert all(name.startswith("baseplace-kernels") for name, _ in seen)


@pytest.mark.parametrize("backend", BACKENDS)
def test_pose_weights_scale_each_pose_in_its_part(backend):
    bases, p, R, visited = _scene(n_poses=90, n_bases=25, seed=13)
    weights = np.random.default_rng(3).uniform(0.0, 3.0, len(p))
    parts = scoring.score_bases(bases, p, R, visited, 0.0, 0.15, parts=True, weights=weights, backend=backend)
    per_pose = np.stack([scoring.score_poses(b, p, R, 0.15, backend="numpy").total for b in bases])
    assert np.abs(parts[:, 0] - per_pose[:, visited] @ weights[visited]).max() < 1e-9
    assert np.abs(parts[:, 1] - per_pose[:, ~visited] @ weights[~visited]).max() < 1e-9
    assert parts[:, 0].max() > 0 and parts[:, 1].max() > 0
    one_base = scoring.score_poses(bases[0], p, R, 0.15, backend=backend)
    assert one_base.final(visited, 0.4, weights) == pytest.approx(scoring.combine(parts[0], 0.4), rel=1e-12)
    unit = scoring.score_bases(bases, p, R, visited, 0.4, 0.15, weights=np.ones(len(p)), backend=backend)
    assert np.abs(unit - scoring.score_bases(bases, p, R, visited, 0.4, 0.15, backend=backend)).max() < 1e-12


@pytest.mark.parametrize("weights, message", [(np.ones(3), "weights must be 90"), (np.full(90, -1.0), "≥ 0"),
                                              (np.full(90, np.nan), "finite")])
def test_bad_pose_weights_are_refused(weights, message):
    bases, p, R, visited = _scene(n_poses=90, n_bases=2, seed=13)
    with pytest.raises(ValueError, match=message):
        scoring.score_bases(bases, p, R, visited, 0.5, 0.15, weights=weights)


def test_a_settings_tilt_round_trips_and_bad_ones_are_refused_naming_the_arm():
    from app import pattern
    from app.settings import Settings

    s = Settings(base_tilt={"left": TILT.tolist()})
    assert Settings.from_dict(s.to_dict()) == s
    np.testing.assert_allclose(s.tilt("left"), TILT)
    assert s.tilt("right") is None
    for bad, msg in (({"middle": np.eye(3).tolist()}, "unknown arm"), ({"left": (2 * np.eye(3)).tolist()},
                     r"base_tilt.left: not a rotation"), ({"left": [[1, 0], [0, 1]]}, "base_tilt.left: must be"),
                     ({"right": Rotation.from_euler("z", 10, degrees=True).as_matrix().tolist()}, "turns the heading")):
        with pytest.raises(ValueError, match=msg):
            Settings(base_tilt=bad)
    _, p, R, _ = _scene(n_poses=20, n_bases=1)
    wp = pattern.analyze(p, R, s.workspace)
    with pytest.raises(ValueError, match="say which arm"):  # a tilted arm's score is never guessed upright
        Scorer(wp, s)
