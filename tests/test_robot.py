"""The drawn URDF reproduces the DH model exactly."""

import numpy as np
import pytest

from app import kinematics as kin
from app import robot
from app.arm_model import ArmModel

CLASSIC = ArmModel.classic()


def test_committed_urdf_is_generated_from_the_kinematics():
    assert robot.URDF_PATH.read_text() == robot.build_urdf()


def test_urdf_text_does_not_depend_on_the_last_bits_of_the_kinematics(monkeypatch):
    """Another BLAS kernel or CPU changes computed floats in their last bits; the generated
    file must not change with them (it is committed and compared as text)."""
    reference = robot.build_urdf()
    for scale in (1 + 4e-16, 1 - 4e-16):
        dh, frames = kin.dh_transforms, kin.fk_frames
        monkeypatch.setattr(kin, "dh_transforms", lambda q, m=None, dh=dh, k=scale: dh(q, m) * k)
        monkeypatch.setattr(kin, "fk_frames", lambda q, m=None, fr=frames, k=scale: fr(q, m) * k + 1e-17)
        assert robot.build_urdf() == reference
        monkeypatch.undo()


def test_urdf_joint_order_and_limits():
    urdf = robot.load_urdf()
    assert list(urdf.actuated_joint_names) == list(kin.JOINT_NAMES) + ["jaw"]
    assert urdf.base_link == "psm_base_link"
    for i, name in enumerate(kin.JOINT_NAMES):
        limit = urdf.joint_map[name].limit
        assert (limit.lower, limit.upper) == pytest.approx((CLASSIC.q_min[i], CLASSIC.q_max[i]), abs=1e-12)
    assert urdf.joint_map["outer_insertion"].type == "prismatic"
    assert (urdf.joint_map["jaw"].limit.lower, urdf.joint_map["jaw"].limit.upper) == pytest.approx(
        CLASSIC.jaw, abs=1e-12
    )
    mimics = {j.name: j.mimic.joint for j in urdf.robot.joints if j.mimic is not None}
    assert mimics == {"outer_pitch_back": "outer_pitch", "outer_pitch_top": "outer_pitch",
                      "jaw_mimic_1": "jaw", "jaw_mimic_2": "jaw"}


def test_urdf_tool_point_equals_fk():
    urdf = robot.load_urdf()
    rng = np.random.default_rng(0)
    q = rng.uniform(CLASSIC.q_min, CLASSIC.q_max, size=(300, 6))
    T_fk = kin.fk(q)
    for qi, Ti in zip(q, T_fk):
        urdf.update_cfg(np.r_[qi, 0.5])
        T_urdf = urdf.get_transform("tool_point_link", "psm_base_link")
        assert np.abs(T_urdf[:3, 3] - Ti[:3, 3]).max() < 1e-9
        # rotation angle of the relative rotation
        dR = T_urdf[:3, :3].T @ Ti[:3, :3]
        assert np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)) < 1e-7  # arccos is coarse
        assert np.abs(T_urdf[:3, :3] - Ti[:3, :3]).max() < 1e-9


def test_urdf_chain_links_are_dh_frames():
    urdf = robot.load_urdf()
    q = np.array([0.3, -0.4, 0.12, 1.0, 0.5, -0.7])
    urdf.update_cfg(np.r_[q, 0.0])
    frames = kin.fk_frames(q)[0]
    for i, (_, link) in enumerate(robot.CHAIN):
        # The file holds 12 significant digits, so frames agree to ~1e-11, not to the last bit.
        np.testing.assert_allclose(urdf.get_transform(link, "psm_base_link"), frames[i], rtol=0, atol=1e-9)


def test_parallelogram_top_link_stays_parallel_to_yaw_axis():
    urdf = robot.load_urdf()
    for pitch in (-0.8, 0.0, 0.6):
        urdf.update_cfg(np.array([0.2, pitch, 0.1, 0, 0, 0, 0]))
        R_top = urdf.get_transform("pitch_top_link", "outer_yaw_link")[:3, :3]
        urdf.update_cfg(np.array([0.2, 0.0, 0.1, 0, 0, 0, 0]))
        R_ref = urdf.get_transform("pitch_top_link", "outer_yaw_link")[:3, :3]
        np.testing.assert_allclose(R_top, R_ref, atol=1e-12)


def test_drawn_robot_reaches_the_scored_poses():
    """What the dashboard draws: the URDF at the base pose, posed with the scorer's joint values,
    puts its tool point exactly on the representative pose that was scored."""
    from scipy.spatial.transform import Rotation

    from app import logs, pattern, scoring
    from app.resources import SAMPLE_LOGS

    tr = logs.load(SAMPLE_LOGS / "operator_a" / "test").arm("left")
    wp = pattern.analyze(tr.positions[:4000], tr.rotations[:4000])
    base, base_z = np.array([-0.02, 0.03, np.radians(-30.0)]), 0.13
    parts = scoring.score_poses(base, wp.rep_positions, wp.rep_rotations, base_z)
    assert parts.reachable.sum() > 50
    T_world_base = np.eye(4)
    T_world_base[:3, :3] = Rotation.from_euler("z", base[2]).as_matrix()
    T_world_base[:3, 3] = [base[0], base[1], base_z]
    urdf = robot.load_urdf()
    for i in np.flatnonzero(parts.reachable)[:60]:
        urdf.update_cfg(np.r_[parts.q[i], 0.0])
        T = T_world_base @ urdf.get_transform("tool_point_link", "psm_base_link")
        assert np.abs(T[:3, 3] - wp.rep_positions[i]).max() < 1e-9
        assert np.abs(T[:3, :3] - wp.rep_rotations[i]).max() < 1e-9
