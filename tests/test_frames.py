"""Recording frames: camera-frame logs are turned into the world frame, or the user is told."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app import checks, frames, logs
from app.resources import SAMPLE_LOGS
from tests.helpers import camera_pose, in_camera_frame

OPERATORS = ("operator_a", "operator_b", "operator_c", "operator_d")


def _angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def _rotation_angle_deg(R) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


@pytest.fixture(scope="module")
def world():
    return {op: logs.load(SAMPLE_LOGS / op / "train") for op in OPERATORS}


def test_rotation_specs_and_transform_files(tmp_path):
    R = frames.parse_rotations("x=-90, z=90")
    np.testing.assert_allclose(R, frames.rotation_about("z", 90) @ frames.rotation_about("x", -90), atol=1e-12)
    np.testing.assert_allclose(R @ [0, 0, 1], [-1, 0, 0], atol=1e-12)  # log z → (x=-90) y → (z=90) −x
    for bad in ("x=ninety", "w=10", "", "x=10;z=5"):
        with pytest.raises(frames.FrameError, match="axis"):
            frames.parse_rotations(bad)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [0.1, 0, -0.2]
    (tmp_path / "t.json").write_text(json.dumps({"T_world_log": T.tolist()}))
    np.testing.assert_allclose(frames.read_transform(tmp_path / "t.json"), T)
    (tmp_path / "bare.json").write_text(json.dumps(T.tolist()))
    np.testing.assert_allclose(frames.read_transform(tmp_path / "bare.json"), T)
    T[0, 0] = 2.0
    (tmp_path / "bad.json").write_text(json.dumps(T.tolist()))
    with pytest.raises(frames.FrameError, match="not a rigid transform"):
        frames.read_transform(tmp_path / "bad.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(frames.FrameError, match="not valid JSON"):
        frames.read_transform(tmp_path / "broken.json")


@pytest.mark.parametrize("op", OPERATORS)
def test_auto_removes_any_camera_pose_and_finds_the_sides(world, op):
    """Tilted 20–60° and yawed at random, the camera pose is removed exactly: auto gives the
    same world frame as on the world-frame file, and the left arm comes from +y."""
    rec = world[op]
    reference = frames.estimate(rec.arms)
    assert not reference.ambiguous
    rng = np.random.default_rng(OPERATORS.index(op))
    for _ in range(3):
        R_cam = camera_pose(rng.uniform(20, 60), rng.uniform(-180, 180))
        est = frames.estimate(in_camera_frame(rec, R_cam))
        assert not est.ambiguous
        # the estimate rotates with the data: estimate(camera) · R_cam == estimate(world), to rounding
        # (compared entrywise: arccos of the trace would turn 1e-16 rounding into 1e-6°)
        assert np.abs(est.R_world_log @ R_cam - reference.R_world_log).max() < 1e-9
        y_world = est.R_world_log[1] @ R_cam  # the estimated left/right axis, in world coordinates
        assert y_world[1] > 0.7 and abs(y_world[0]) < 0.1  # towards +y: the side the left arm enters from
        # The estimated up leans from the true one by the operator's mean wrist bend: the mean
        # approach axis is the shaft turned by the wrist habit (measured 20–40°, README).
        assert _angle_deg(est.up_log @ R_cam, [0, 0, 1]) < 45


# One operator in the quick check, every one in the whole suite.
@pytest.mark.parametrize("op", [OPERATORS[0], *(pytest.param(op, marks=pytest.mark.slow) for op in OPERATORS[1:])])
def test_camera_frame_files_give_the_same_world_frame_as_auto(world, op, tmp_path):
    """A camera-frame copy written to disk: loaded with the default (auto) it lands exactly where
    auto puts the world-frame file; forced to --frame world it prints the camera-frame warning."""
    rec = world[op]
    R_cam = camera_pose(40.0, 75.0)
    path = logs.write_baseplace_csv(tmp_path / "camera.csv", in_camera_frame(rec, R_cam), decimals=7)
    cam = logs.load(path)  # no frame mark: auto
    assert cam.frame == "auto" and not cam.warnings
    ref = logs.load(SAMPLE_LOGS / op / "train", frame="auto")
    for arm in ("left", "right"):
        assert np.abs(cam.arm(arm).positions - ref.arm(arm).positions).max() < 1e-5
        assert np.abs(cam.arm(arm).rotations - ref.arm(arm).rotations).max() < 1e-5
    forced = logs.load(path, frame="world")
    assert any("looks like a camera-frame log: try --frame auto" in w for w in forced.warnings), forced.warnings


def test_camera_convention_takes_up_from_the_camera_and_yaw_from_the_shafts(world):
    rec = world["operator_b"]
    R_cam = camera_pose(0.0, 130.0)  # looking straight down: camera z = world −z
    est = frames.camera(in_camera_frame(rec, R_cam))
    np.testing.assert_allclose(est.up_log, [0, 0, -1])
    D = est.R_world_log @ R_cam  # world → estimated world: a yaw only, small
    assert _rotation_angle_deg(D) < 10 and abs(D[2, 2] - 1) < 1e-12


def test_ambiguous_estimates_keep_the_log_orientation_and_say_why():
    rng = np.random.default_rng(3)
    R = Rotation.random(500, random_state=4).as_matrix()  # approach axes all over the sphere
    arms = {"left": logs.Trajectory(np.arange(500.0), rng.normal(0, 0.02, (500, 3)), R)}
    est = frames.estimate(arms)
    assert est.ambiguous and any("spread" in r for r in est.reasons)
    # the same tool direction for both arms: the sides cannot be told apart
    R1 = np.tile(Rotation.from_rotvec([3.0, 0, 0]).as_matrix(), (200, 1, 1))
    same = {a: logs.Trajectory(np.arange(200.0), rng.normal(0, 0.02, (200, 3)), R1) for a in ("left", "right")}
    est = frames.estimate(same)
    assert est.ambiguous and any("left and right are not clear" in r for r in est.reasons)


def test_plausibility_of_a_world_frame_recording(world):
    rec = world["operator_c"]
    assert checks.recording_warnings(rec) == []
    upside_down = logs.Recording(in_camera_frame(rec, frames.rotation_about("x", 180), offset=(0, 0, 0)), "flipped",
                                 "baseplace", np.eye(4), "", 1, frame="world")
    w = checks.recording_warnings(upside_down)
    assert any("point upward" in x for x in w)
    swapped = logs.Recording({"left": rec.arm("right"), "right": rec.arm("left")}, "swapped", "baseplace", np.eye(4),
                             "", 1, frame="world")
    w = checks.recording_warnings(swapped)
    assert any("the left arm enters from the right" in x for x in w) and not any("upward" in x for x in w)
