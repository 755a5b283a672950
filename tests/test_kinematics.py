"""PSM kinematics against independent references, on thousands of random configurations."""

import numpy as np
import pytest

from app import kinematics as kin
from app.arm_model import ArmModel

CLASSIC = ArmModel.classic()


def _reference_fk(q):
    """Modified-DH product written out from the DH table (docs/api.md: "app.kinematics"), one
    configuration at a time."""
    table = [  # alpha, a, theta, d
        (np.pi / 2, 0.0, q[0] + np.pi / 2, 0.0),
        (-np.pi / 2, 0.0, q[1] - np.pi / 2, 0.0),
        (np.pi / 2, 0.0, 0.0, q[2] - 0.4318),
        (0.0, 0.0, q[3], 0.4162),
        (-np.pi / 2, 0.0, q[4] - np.pi / 2, 0.0),
        (-np.pi / 2, 0.0091, q[5] - np.pi / 2, 0.0),
    ]

    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def trans(x, z):
        T = np.eye(4)
        T[0, 3], T[2, 3] = x, z
        return T

    T = np.eye(4)
    for alpha, a, theta, d in table:
        T = T @ rx(alpha) @ trans(a, 0) @ rz(theta) @ trans(0, d)
    tool = np.eye(4)
    tool[:3, :3] = [[0, -1, 0], [0, 0, 1], [-1, 0, 0]]
    return T @ tool


def _random_q(n, rng, roll_below_pi=True, wrist_beyond_safety=True):
    q = rng.uniform(CLASSIC.q_min, CLASSIC.q_max, size=(n, 6))
    if roll_below_pi:
        q[:, 3] = rng.uniform(-np.pi + 1e-9, np.pi - 1e-9, size=n)
    if wrist_beyond_safety:
        lo = kin.DEFAULT_MIN_SHAFT_DISTANCE + CLASSIC.shaft_offset + 1e-6
        q[:, 2] = rng.uniform(lo, CLASSIC.q_max[2], size=n)
    return q


def test_fk_matches_reference_dh_product():
    rng = np.random.default_rng(0)
    q = rng.uniform(CLASSIC.q_min - 0.3, CLASSIC.q_max + 0.3, size=(2000, 6))
    T = kin.fk(q)
    ref = np.stack([_reference_fk(qi) for qi in q])
    assert np.abs(T - ref).max() < 1e-12


def test_fk_at_zero_matches_design_facts():
    T = kin.fk(np.zeros(6))[0]
    np.testing.assert_allclose(T[:3, 3], [0, 0, 0.0065], atol=1e-15)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-15)  # tool z down the shaft


def test_ik_inverts_fk_everywhere_in_limits():
    rng = np.random.default_rng(1)
    q = _random_q(20000, rng)
    q_ik, ok = kin.ik(kin.fk(q))
    assert ok.all()
    assert np.abs(q_ik - q).max() < 1e-9


def test_ik_roll_beyond_pi_returns_equivalent_roll_nearest_middle():
    rng = np.random.default_rng(2)
    q = _random_q(2000, rng, roll_below_pi=False)
    q[:, 3] = rng.choice([-1, 1], 2000) * rng.uniform(np.pi + 1e-6, CLASSIC.q_max[3], 2000)
    q_ik, ok = kin.ik(kin.fk(q))
    assert ok.all()
    assert np.all(np.abs(q_ik[:, 3]) <= np.pi)
    wrapped = np.angle(np.exp(1j * (q_ik[:, 3] - q[:, 3])))
    assert np.abs(wrapped).max() < 1e-9
    np.testing.assert_allclose(kin.fk(q_ik), kin.fk(q), atol=1e-12)


def test_ik_of_random_poses_is_consistent_or_rejected():
    """Arbitrary poses: every pose reported reachable really is reached, within limits."""
    rng = np.random.default_rng(3)
    from scipy.spatial.transform import Rotation

    n = 20000
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=4).as_matrix()
    T[:, :3, 3] = rng.uniform(-0.3, 0.3, size=(n, 3))
    q, ok = kin.ik(T)
    assert np.isfinite(q).all()
    assert 0.001 < ok.mean() < 0.9
    assert np.abs(kin.fk(q[ok]) - T[ok]).max() < 1e-12
    assert np.all((q[ok] >= CLASSIC.q_min) & (q[ok] <= CLASSIC.q_max))


def test_ik_reports_out_of_reach_and_limits():
    q = np.zeros((5, 6))
    q[:, 2] = 0.15
    q[1, 0] = 1.7  # yaw beyond 91°
    q[2, 1] = -1.0  # pitch beyond 53°
    q[3, 2] = 0.30  # insertion beyond 0.24 m
    q[4, 2] = 0.05  # wrist 34 mm from the RCM: inside the 45 mm safety distance
    _, ok = kin.ik(kin.fk(q))
    assert ok.tolist() == [True, False, False, False, False]
    _, ok = kin.ik(kin.fk(q[4:]), min_shaft_distance=0.02)
    assert ok.all()
    far = np.eye(4)
    far[:3, 3] = [0, 0, -1.0]  # beyond the insertion range
    q_far, ok_far = kin.ik(far)
    assert not ok_far[0] and np.isfinite(q_far).all()
    at_rcm = np.eye(4)  # tool point at the RCM: no solution
    assert not kin.ik(at_rcm)[1][0]


def test_jacobian_matches_central_differences():
    rng = np.random.default_rng(5)
    q = _random_q(500, rng)
    J = kin.jacobian(q)
    h = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        Tp, Tm = kin.fk(q + dq), kin.fk(q - dq)
        v = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        dR = (Tp[:, :3, :3] - Tm[:, :3, :3]) / (2 * h)
        W = dR @ kin.fk(q)[:, :3, :3].transpose(0, 2, 1)  # skew(ω)
        omega = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
        assert np.abs(J[:, :3, j] - v).max() < 1e-8
        assert np.abs(J[:, 3:, j] - omega).max() < 1e-8


def test_joint_margin_definition():
    assert kin.joint_margin(CLASSIC.q_mid)[0] == pytest.approx(1.0)
    assert kin.joint_margin(CLASSIC.q_max)[0] == pytest.approx(0.0)
    q = CLASSIC.q_mid.copy()
    q[0] = CLASSIC.q_max[0]  # one joint at its limit: mean of (0, 1, 1, 1, 1, 1)
    assert kin.joint_margin(q)[0] == pytest.approx(5 / 6)
    w = np.array([6.0, 0, 0, 0, 0, 0])
    assert kin.joint_margin(q, w)[0] == pytest.approx(0.0)


def test_shapes_are_validated():
    with pytest.raises(ValueError, match="shape"):
        kin.fk(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="shape"):
        kin.ik(np.zeros((3, 3)))
