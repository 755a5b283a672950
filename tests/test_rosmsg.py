"""The dVRK's messages decoded and encoded many at a time, against rosbags' own serialisation:
every frame-id length (CDR aligns what follows it), both CDR byte orders in one buffer, ROS 1,
and damaged messages flagged rather than read past their end."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from app.logs import rosmsg

POSE, TF, JS = "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/TransformStamped", rosmsg.JOINT_STATE
NAMES = ["yaw", "pitch", "insertion", "roll", "wrist_pitch", "wrist_yaw"]


def _messages(ros1: bool, n: int = 24, seed: int = 3):
    """(serialised messages per type, their values, their stamps [ns]): frame ids of every
    length, and, for CDR, every third message big-endian."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = store.types
    rng = np.random.default_rng(seed)
    raw = {POSE: [], TF: [], JS: []}
    values, stamps = rng.normal(size=(n, 7)), []
    for k in range(n):
        v = values[k]
        stamp = T["builtin_interfaces/msg/Time"](sec=1_765_000_123 + k, nanosec=int(rng.integers(0, 10**9)))
        stamps.append(stamp.sec * 10**9 + stamp.nanosec)
        header = T["std_msgs/msg/Header"](stamp=stamp, frame_id="f" * (k % 11), **({"seq": k} if ros1 else {}))
        quat = T["geometry_msgs/msg/Quaternion"](x=v[3], y=v[4], z=v[5], w=v[6])
        msgs = {
            POSE: T[POSE](header=header, pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=v[0], y=v[1], z=v[2]), orientation=quat)),
            TF: T[TF](header=header, child_frame_id="c" * (k % 7), transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2]), rotation=quat)),
            JS: T[JS](header=header, name=NAMES, position=v[:6].copy(), velocity=v[:6].copy(), effort=np.zeros(0)),
        }
        for mt, msg in msgs.items():
            if ros1:
                raw[mt].append(bytes(store.serialize_ros1(msg, mt)))
            else:
                raw[mt].append(bytes(store.serialize_cdr(msg, mt, little_endian=k % 3 != 2)))
    return raw, values, np.array(stamps)


def _buffer(messages):
    sizes = np.array([len(m) for m in messages])
    return np.frombuffer(b"".join(messages), np.uint8), np.cumsum(sizes) - sizes, sizes


@pytest.mark.parametrize("ros1", [False, True], ids=["ros2-cdr", "ros1"])
def test_messages_decode_exactly_in_one_call(ros1):
    raw, values, stamps = _messages(ros1)
    for mt, width in ((POSE, 7), (TF, 7), (JS, 6)):
        d = rosmsg.decode(mt, ros1, *_buffer(raw[mt]))
        assert d.ok.all(), mt
        np.testing.assert_array_equal(d.stamp_ns, stamps)
        np.testing.assert_array_equal(d.values, values[:, :width])  # bytes decoded, not computed: the same
    d = rosmsg.decode(JS, ros1, *_buffer(raw[JS]))
    assert d.names == tuple(NAMES) and not d.other_names.any()


@pytest.mark.parametrize("ros1", [False, True], ids=["ros2-cdr", "ros1"])
def test_damaged_messages_are_flagged_and_other_names_found(ros1):
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = store.types
    raw, values, _ = _messages(ros1, n=6)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="",
                                      **({"seq": 0} if ros1 else {}))
    swapped = bytes(serialize(T[JS](header=header, name=NAMES[::-1], position=values[0, :6].copy(),
                                    velocity=np.zeros(0), effort=np.zeros(0)), JS))
    messages = raw[JS][:3] + [swapped, raw[JS][3][:-30], raw[JS][4][:20]] + raw[JS][5:]
    d = rosmsg.decode(JS, ros1, *_buffer(messages))
    assert d.ok.tolist() == [True, True, True, True, False, False, True]
    assert d.other_names.tolist() == [False, False, False, True, False, False, False]
    np.testing.assert_array_equal(d.values[[0, 1, 2, 6]], values[[0, 1, 2, 5], :6])
    # A pose whose frame id claims more bytes than the message has: flagged, nothing read past it.
    cut = bytearray(raw[POSE][1])
    cut[12:16] = (10**6).to_bytes(4, "little")  # the frame id's length, in either layout
    d = rosmsg.decode(POSE, ros1, *_buffer([raw[POSE][0], bytes(cut), raw[POSE][2]]))
    assert d.ok.tolist() == [True, False, True]


@pytest.mark.parametrize("ros1", [False, True], ids=["ros2-cdr", "ros1"])
def test_encoding_gives_rosbags_bytes(ros1):
    """Messages encoded from a template are byte for byte what rosbags serialises."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    raw, values, stamps = _messages(ros1, n=33)
    for mt, width in ((POSE, 7), (TF, 7), (JS, 6)):
        same = [k for k in range(33) if k % 11 == 0 and (mt != TF or k % 7 == 0) and (ros1 or k % 3 != 2)]
        template = raw[mt][same[0]]
        if mt == JS:  # the writer's JointState has no velocities
            T = store.types
            header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                              frame_id="", **({"seq": 0} if ros1 else {}))
            msg = T[JS](header=header, name=NAMES, position=np.zeros(6), velocity=np.zeros(0), effort=np.zeros(0))
            template = bytes((store.serialize_ros1 if ros1 else store.serialize_cdr)(msg, JS))
        enc = rosmsg.encode(template, mt, ros1, stamps[same], values[same, :width])
        d = rosmsg.decode(mt, ros1, enc.ravel(), np.arange(len(same)) * enc.shape[1], np.full(len(same), enc.shape[1]))
        np.testing.assert_array_equal(d.values, values[same, :width])
        np.testing.assert_array_equal(d.stamp_ns, stamps[same])
        if mt != JS:
            assert [row.tobytes() for row in enc] == [raw[mt][k] if not ros1 else _seq0(raw[mt][k]) for k in same]


def _seq0(message: bytes) -> bytes:
    """A ROS 1 message with its header's sequence number zeroed (the template's)."""
    return bytes(4) + message[4:]
