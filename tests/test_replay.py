"""Replay of a recorded motion: per-sample joints and scores, and the summary's figures."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app import cli, logs, replay, scoring
from app import kinematics as kin
from app.arm_model import ArmModel
from app.resources import SAMPLE_LOGS
from app.settings import Settings

CLASSIC = ArmModel.classic()

BASE, BASE_Z = (0.01, -0.02, np.radians(25.0)), 0.13


def _T_world_base(base, base_z):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", base[2]).as_matrix()
    T[:3, 3] = [base[0], base[1], base_z]
    return T


def _trajectory(q: np.ndarray, t=None, breaks=()) -> logs.Trajectory:
    """The tool poses (world frame) of joint values q (n, 6) from BASE."""
    T = _T_world_base(BASE, BASE_Z) @ kin.fk(q)
    t = np.arange(len(q)) / 30.0 if t is None else np.asarray(t, dtype=float)
    return logs.Trajectory(t, T[:, :3, 3], T[:, :3, :3], np.asarray(breaks, dtype=int))


def test_per_sample_values_are_ik_and_score_poses():
    tr = logs.load(SAMPLE_LOGS / "operator_d" / "test" / "pick_place_layout3.csv.gz").arm("right")
    base = Settings().ranges["right"].center
    r = replay.replay(tr, base, BASE_Z)
    T_base_world = np.linalg.inv(_T_world_base(base, BASE_Z))
    T = np.zeros((len(tr), 4, 4))
    T[:, :3, :3], T[:, :3, 3], T[:, 3, 3] = tr.rotations, tr.positions, 1.0
    q, ok = kin.ik(T_base_world @ T)
    np.testing.assert_array_equal(r.reachable, ok)
    assert np.abs(r.q[ok] - q[ok]).max() < 1e-9
    parts = scoring.score_poses(base, tr.positions, tr.rotations, BASE_Z)
    for name in ("joint_margin", "lm", "am", "total"):
        assert np.abs(getattr(r, name) - getattr(parts, name)).max() < 1e-12
    np.testing.assert_allclose(r.margins, 1 - np.abs(r.q - CLASSIC.q_mid) / CLASSIC.q_half_range)
    assert ok.mean() > 0.9


def test_a_hand_made_motion_gives_the_expected_summary():
    """Five samples 1 s apart; the wrist pitch goes to within 10 % of its range of the upper
    limit at samples 2 and 3 (margins 0.1, 0.05), then back."""
    q = np.tile([0.2, -0.1, 0.12, 0.3, 0.0, 0.1], (5, 1))
    pitch_max = CLASSIC.q_max[4]
    q[:, 4] = [0.0, 0.5, pitch_max * 0.9, pitch_max * 0.95, 0.4]
    r = replay.replay(_trajectory(q, t=[0, 1, 2, 3, 4]), BASE, BASE_Z)
    assert r.reachable.all()
    np.testing.assert_allclose(r.margins[:, 4], 1 - np.abs(q[:, 4]) / pitch_max, atol=1e-9)
    s = r.summary()
    # weights: 0.5, 1, 1, 1, 0.5 s of 4 s; samples 2 and 3 are near the limit: 2 s of 4 s
    assert s["near_limit_share"] == pytest.approx(0.5)
    assert s["near_limit_share_per_joint"]["outer_wrist_pitch"] == pytest.approx(0.5)
    assert s["near_limit_share_per_joint"]["outer_yaw"] == 0.0
    assert s["longest_near_limit"] == {"start_s": 2.0, "duration_s": 2.0, "joints": ["outer_wrist_pitch"]}
    assert s["unreachable_share"] == 0.0 and s["duration_s"] == pytest.approx(4.0)
    worst = s["worst_moments"]
    assert worst[0]["t_s"] == 3.0 and worst[0]["joint"] == "outer_wrist_pitch"
    assert worst[0]["min_margin"] == pytest.approx(0.05, abs=1e-9)
    assert len(worst) == 5 and len({m["t_s"] for m in worst}) == 5


def test_a_joint_faster_than_the_dvrk_allows_is_flagged():
    q = np.tile([0.0, 0.0, 0.12, 0.0, 0.0, 0.0], (31, 1))
    q[:, 0] = np.linspace(-0.5, 0.5, 31)  # outer yaw: 1 rad in 1 s, 57°/s, under the 90°/s limit
    slow = replay.replay(_trajectory(q), BASE, BASE_Z).summary()
    assert slow["max_velocity"]["outer_yaw"] == pytest.approx(1.0, rel=1e-6)
    assert slow["over_velocity_share"] == 0.0
    q[15:, 0] += np.linspace(0, 0.6, 16)  # the second half sweeps faster: 2.2 rad/s
    fast = replay.replay(_trajectory(q), BASE, BASE_Z).summary()
    assert fast["over_velocity_share_per_joint"]["outer_yaw"] == pytest.approx(15 / 30)
    assert fast["over_velocity_share"] == pytest.approx(15 / 30)
    assert fast["max_velocity"]["outer_yaw"] > replay.VELOCITY_LIMITS[0]


def test_no_rate_is_taken_across_a_recording_break_or_a_jump():
    q = np.tile([0.0, 0.0, 0.12, 0.0, 0.0, 0.0], (20, 1))
    q[10:, 0] = 0.8  # a sudden 0.8 rad: a new recording starts at sample 10
    r = replay.replay(_trajectory(q, breaks=[10]), BASE, BASE_Z)
    assert np.isnan(r.velocity[9]).all() and r.jumps == 1
    assert r.summary()["over_velocity_share"] == 0.0
    r = replay.replay(_trajectory(q), BASE, BASE_Z)  # no break: a jump of the tool point, > 1 m/s
    assert np.isnan(r.velocity[9]).all() and r.jumps == 1


def test_comparisons_use_the_optimums_thresholds():
    tr = logs.load(SAMPLE_LOGS / "operator_a" / "test" / "peg_board_layout3.csv.gz").arm("left")
    a = replay.replay(tr, Settings().ranges["left"].center, BASE_Z)
    b = replay.replay(tr, (-0.001, 0.012, np.radians(-18.5)), BASE_Z)
    c = replay.compare_replays(a, b)
    assert list(c) == ["current", "optimum"]
    assert c["optimum"]["low_lm_share"] == pytest.approx(0.1, abs=0.01)
    assert c["current"]["lm_threshold"] == c["optimum"]["lm_threshold"]
    rows = replay.comparison_rows(c)
    assert rows[0] == ("", "current", "optimum") and all(len(r) == 3 for r in rows)


def test_cli_replay_puts_the_optimum_beside_the_given_base(tmp_path, capsys):
    result = {"settings": Settings().to_dict(), "arms": {"left": {"refined": {"x": -0.001, "y": 0.012,
                                                                            "theta_deg": -18.5}}}}
    (tmp_path / "result.json").write_text(json.dumps(result))
    log = str(SAMPLE_LOGS / "operator_a" / "test")
    assert cli.main(["replay", log, "--arm", "left", "--result", str(tmp_path / "result.json")]) == 0
    out = capsys.readouterr().out
    assert "range centre" in out and "optimum" in out and "time with a joint within 10 % of a limit" in out
    assert "worst moments at the optimum" in out
    assert cli.main(["replay", log, "--arm", "left", "--x", "-0.02", "--y", "0.03", "--theta-deg", "-30"]) == 0
    classic = capsys.readouterr().out
    assert "given base" in classic and "[left arm] Classic PSM + LARGE_NEEDLE_DRIVER 400006: " in classic
    # The arm from the command line wins over the result's settings, and its limits give other margins.
    assert cli.main(["replay", log, "--arm", "left", "--x", "-0.02", "--y", "0.03", "--theta-deg", "-30",
                     "--result", str(tmp_path / "result.json"), "--arm-type", "si"]) == 0
    si = capsys.readouterr().out
    assert "[left arm] Si PSM + LARGE_NEEDLE_DRIVER 420006: " in si
    assert cli.main(["replay", log, "--result", str(tmp_path / "missing.json")]) == 2
