"""A topic's faults cleaned and counted, and topics put onto an arm's samples: each fault built
into a series whose right answer is known."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from app.logs import timeline
from app.logs.timeline import Series

MS = 1_000_000  # ns


def _series(n=200, rate_hz=100.0, seed=0):
    """A pose topic at rate_hz whose receive times run 2 ms behind its stamps."""
    rng = np.random.default_rng(seed)
    t = 1_765_000_000 * 10**9 + np.round(np.arange(n) / rate_hz * 1e9).astype(np.int64)
    q = Rotation.random(n, random_state=seed).as_quat()
    values = np.column_stack([rng.normal(size=(n, 3)), q])
    return Series("/PSM1/measured_cp", t, t + 2 * MS, values)


def test_a_clean_topic_passes_unchanged():
    s = _series()
    c = timeline.clean(s, pose=True)
    np.testing.assert_array_equal(c.t_ns, s.t_ns)
    np.testing.assert_array_equal(c.values, s.values)
    assert c.dropped == {} and c.notes == [] and c.read == len(s)


def test_messages_out_of_order_are_sorted_into_place():
    s = _series()
    order = np.arange(len(s))
    order[[10, 11]], order[[50, 53]] = order[[11, 10]], order[[53, 50]]  # two arrived late
    late = Series(s.topic, s.t_ns[order], s.recv_ns, s.values[order])
    c = timeline.clean(late, pose=True)
    np.testing.assert_array_equal(c.t_ns, s.t_ns)
    np.testing.assert_array_equal(c.values, s.values)
    assert c.dropped == {} and any("4 messages out of stamp order, sorted" in n for n in c.notes), c.notes


def test_duplicates_are_dropped_and_counted():
    s = _series()
    idx = np.sort(np.r_[np.arange(len(s)), [5, 5, 80]])  # message 5 three times, 80 twice
    dup = Series(s.topic, s.t_ns[idx], s.recv_ns[idx] + np.arange(len(idx)), s.values[idx].copy())
    dup.values[np.flatnonzero(idx == 80)[1], 0] += 1.0  # the second 80: the same stamp, other values
    c = timeline.clean(dup, pose=True)
    np.testing.assert_array_equal(c.t_ns, s.t_ns)
    np.testing.assert_array_equal(c.values, s.values)  # the first of each is kept
    assert c.dropped == {"a duplicate (the same stamp and values as the one before)": 2,
                         "the stamp of the message before it, with other values": 1}
    assert c.duplicates == 3


def test_a_stamp_clock_that_jumps_follows_the_receive_times():
    s = _series()
    jumped = s.t_ns.copy()
    jumped[120:] += 3600 * 10**9  # the robot PC's clock stepped an hour; the recorder's did not
    jumped[60:70] -= 5 * 10**9  # and once five seconds back, for ten messages
    c = timeline.clean(Series(s.topic, jumped, s.recv_ns, s.values), pose=True)
    np.testing.assert_array_equal(c.t_ns, s.t_ns)
    assert sum("jump by" in n for n in c.notes) == 3, c.notes  # out and back, and the hour
    assert c.dropped == {}


def test_both_clocks_jumping_back_together_move_the_later_messages_on():
    s = _series()
    back = 7 * 10**9
    t, recv = s.t_ns.copy(), s.recv_ns.copy()
    t[100:] -= back
    recv[100:] -= back
    c = timeline.clean(Series(s.topic, t, recv, s.values), pose=True)
    np.testing.assert_array_equal(np.diff(c.t_ns), np.diff(s.t_ns))  # the steps are the recording's: nothing lost
    np.testing.assert_array_equal(c.values, s.values)
    assert any("jump back 7.000 s" in n and "one clock for both" in n for n in c.notes), c.notes


def test_zero_stamps_take_the_receive_times():
    s = _series()
    c = timeline.clean(Series(s.topic, np.zeros_like(s.t_ns), s.recv_ns, s.values), pose=True)
    np.testing.assert_array_equal(c.t_ns, s.recv_ns)


def test_nan_and_non_unit_quaternions_are_dropped_and_counted():
    s = _series()
    bad = s.values.copy()
    bad[3, 1] = np.nan
    bad[4, 2] = np.inf
    bad[7, 3:] *= 2.0  # norm 2: not a rotation
    bad[8, 3:] *= 1.005  # within the tolerance: normalised later, kept
    c = timeline.clean(Series(s.topic, s.t_ns, s.recv_ns, bad), pose=True)
    assert len(c.t_ns) == len(s) - 3
    assert c.dropped["a NaN or infinite value"] == 2
    assert [n for r, n in c.dropped.items() if r.startswith("a quaternion of norm far from 1")] == [1]
    joints = Series("/PSM1/measured_js", s.t_ns, s.recv_ns, bad[:, :6], ("yaw",) * 6)
    assert timeline.clean(joints, pose=False).dropped == {"a NaN or infinite value": 2}  # no quaternion there


def test_match_hold_and_interpolate():
    t_arm = np.arange(0, 1000, 10)  # ms
    assert timeline.match(np.array([0, 12, 40]), np.array([0, 10, 20, 31, 55]), 5).tolist() == [0, 1, -1, -1, -1]
    assert timeline.match(np.array([0, 12, 40]), np.array([0, 10, 20, 31, 55]), 10).tolist() == [0, 1, 1, 2, -1]
    texts_at = np.array([50, 500])
    assert timeline.hold(texts_at, np.array([0, 50, 499, 500, 900])).tolist() == [0, 0, 0, 1, 1]
    # Set-up joints at 5 Hz turning 90° about z and moving 1 m: halfway, half of each; held beyond.
    t_suj = np.array([100, 300])
    rows = np.array([[0.0, 0, 0, 0, 0, 0, 1], [1.0, 0, 0, *Rotation.from_euler("z", 90, degrees=True).as_quat()]])
    T = timeline.interpolate_poses(t_suj, rows, np.array([0, 100, 200, 300, 900]))
    np.testing.assert_allclose(T[:, 0, 3], [0, 0, 0.5, 1, 1], atol=1e-15)
    yaw = np.degrees(np.arctan2(T[:, 1, 0], T[:, 0, 0]))
    np.testing.assert_allclose(yaw, [0, 0, 45, 90, 90], atol=1e-12)
    one = timeline.interpolate_poses(t_suj[:1], rows[:1], t_arm)  # a single message: held throughout
    np.testing.assert_allclose(one, np.tile(np.eye(4), (len(t_arm), 1, 1)), atol=1e-15)


@pytest.mark.parametrize("samples", [5, 10, 11])
def test_gaps_are_steps_longer_than_ten_samples(samples):
    t = np.r_[np.arange(100), 99 + samples + np.arange(100)] * 0.01
    assert timeline.gaps(t).tolist() == ([100] if samples > 10 else [])
