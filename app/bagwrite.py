"""Writing dVRK bags of a known motion and set-up, as a lab's recorder would: for the tests,
the benchmarks and the bundled example (:func:`write`). :func:`motion_topics` computes the
topics; :func:`write_topics` writes any topics, so a test can damage them first (reorder,
duplicate, shift a clock) and check what the reader makes of it.

Messages are serialised many at a time (:func:`app.logs.rosmsg.encode`) into copies of one
message rosbags serialised; rosbags' writers write the containers.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from app import kinematics as kin
from app.base_pose import base_transform
from app.logs import rosmsg
from app.logs.rosbag import DEFAULT_ARM_MAP, JOINT_NAMES, SUJ, TOOL

EPOCH_NS = 1_765_000_000 * 10**9  # written bags' clock starts here (2025-12-06), as a recorder's would


@dataclass
class Topic:
    """One topic to write: its name and type (``pkg/msg/Type``); per message the header stamp
    [ns] (0: unset), the receive time [ns], and the values (a pose: x, y, z, qx, qy, qz, qw;
    joint values in the order of ``names``), ``texts`` (std_msgs/String), or one serialised
    ``payload`` for every message (a topic the reader skips); ``order`` sorts the messages into
    the file as they reached the recorder (default: their receive times)."""

    name: str
    msgtype: str
    stamp_ns: np.ndarray
    recv_ns: np.ndarray
    values: np.ndarray | None = None
    names: tuple | None = None
    texts: list | None = None
    payload: bytes | None = None
    order: np.ndarray | None = None


def write(path, arms: dict, placements: dict, *, T_camera_world=None, T_cart_world=None,
          topics=("measured_cp", "local/measured_cp", "measured_js", SUJ), ros1: bool = False,
          storage: str = "mcap", pose_type: str = "PoseStamped", joint_names: str = "2.3", prefix: str = "",
          namespaces: dict | None = None, zero_stamps: bool = False, tilts: dict | None = None,
          suj_rate_hz: float | None = None, tools: dict | None = None, compression: str | None = None,
          models: dict | None = None) -> dict:
    """Write a dVRK bag of a recorded motion: :func:`motion_topics`, then :func:`write_topics`.
    Returns arm → (q (n, 6), t (n,)) as written."""
    written, out = motion_topics(arms, placements, T_camera_world=T_camera_world, T_cart_world=T_cart_world,
                                 topics=topics, pose_type=pose_type, joint_names=joint_names, prefix=prefix,
                                 namespaces=namespaces, zero_stamps=zero_stamps, tilts=tilts,
                                 suj_rate_hz=suj_rate_hz, tools=tools, models=models)
    write_topics(path, written, ros1=ros1, storage=storage, compression=compression)
    return out


def motion_topics(arms: dict, placements: dict, *, T_camera_world=None, T_cart_world=None,
                  topics=("measured_cp", "local/measured_cp", "measured_js", SUJ), pose_type: str = "PoseStamped",
                  joint_names: str = "2.3", prefix: str = "", namespaces: dict | None = None,
                  zero_stamps: bool = False, tilts: dict | None = None, suj_rate_hz: float | None = None,
                  tools: dict | None = None, models: dict | None = None) -> tuple[list[Topic], dict]:
    """The dVRK topics of a motion: ([Topic], arm → (q (n, 6), t (n,)) as written).

    arms: arm → Trajectory in the world frame (the dVRK tool point; t [s] from 0); placements:
    arm → (X [m], Y [m], Θ [rad], height [m]), or (n, 4) of them per sample (set-up joints that
    move), each RCM at ``Trans(X, Y, height) · Rz(Θ)``, times R_tilt for the arms of ``tilts``
    (arm → (3, 3)). ``measured_cp`` is in the camera frame ``T_camera_world`` (default
    identity), the set-up joints' RCM in the cart frame ``T_cart_world`` (default identity).
    Samples the arm cannot reach from its placement are left out. The arm's own topics share
    each sample's stamp; the set-up joints are published at ``suj_rate_hz`` (default: with
    every sample) from the first sample on; ``tools``: arm → a ``tool_type`` value, or
    [(t [s], value)] changes, published (latched) at the first sample and at each change.
    pose_type ``"PoseStamped"`` or ``"TransformStamped"``; joint_names ``"2.3"`` or ``"2.2"``;
    namespaces: arm → namespace (default PSM2 = left, PSM1 = right) under ``prefix``;
    zero_stamps: header stamps left at zero; models: arm → the app.arm_model.ArmModel its joint
    values and local poses are of (default: Classic + 400006).
    """
    T_cw = np.eye(4) if T_camera_world is None else np.asarray(T_camera_world, dtype=float)
    T_kw = np.eye(4) if T_cart_world is None else np.asarray(T_cart_world, dtype=float)
    names = namespaces or {arm: ns for ns, arm in DEFAULT_ARM_MAP.items()}
    pose_msg = f"geometry_msgs/msg/{pose_type}"
    out, written = {}, []
    for arm, traj in arms.items():
        t_all = np.asarray(traj.t, dtype=float)
        where_all = np.broadcast_to(np.asarray(placements[arm], dtype=float), (len(traj), 4))
        tilt = (tilts or {}).get(arm)
        T_wr = _rcm(base_transform, where_all, tilt)
        T_wt = np.tile(np.eye(4), (len(traj), 1, 1))
        T_wt[:, :3, :3], T_wt[:, :3, 3] = traj.rotations, traj.positions
        model = (models or {}).get(arm)
        q, ok = kin.ik(np.linalg.inv(T_wr) @ T_wt, model=model)
        q, t, T_wt, T_wr = q[ok], t_all[ok], T_wt[ok], T_wr[ok]
        out[arm] = (q, t)
        ns = f"{prefix}/{names[arm]}"
        stamp = EPOCH_NS + np.round(t * 1e9).astype(np.int64)
        head = np.zeros_like(stamp) if zero_stamps else stamp
        values = {"measured_cp": _rows(T_cw @ T_wt), "local/measured_cp": _rows(kin.fk(q, model)), "measured_js": q}
        for topic in topics:
            if topic == SUJ:
                continue
            written.append(Topic(f"{ns}/{topic}", rosmsg.JOINT_STATE if topic == "measured_js" else pose_msg,
                                 head, stamp, values[topic],
                                 JOINT_NAMES[joint_names] if topic == "measured_js" else None))
        if SUJ in topics:
            t_suj = t if suj_rate_hz is None else np.arange(t_all[0], t_all[-1] + 1e-9, 1.0 / suj_rate_hz)
            where = np.column_stack([np.interp(t_suj, t_all, where_all[:, k]) for k in range(4)])
            s_stamp = EPOCH_NS + np.round(t_suj * 1e9).astype(np.int64)
            written.append(Topic(f"{prefix}/SUJ/{names[arm]}/local/measured_cp", pose_msg,
                                 np.zeros_like(s_stamp) if zero_stamps else s_stamp, s_stamp,
                                 _rows(T_kw @ _rcm(base_transform, where, tilt))))
        if tools and arm in tools:
            changes = tools[arm] if isinstance(tools[arm], list) else [(t_all[0], tools[arm])]
            t_tool = np.array([max(tc, t_all[0]) for tc, _ in changes]) - 1e-4  # just before the samples it names
            recv = EPOCH_NS + np.round(t_tool * 1e9).astype(np.int64)
            written.append(Topic(f"{ns}/{TOOL}", rosmsg.STRING, np.zeros_like(recv), recv,
                                 texts=[text for _, text in changes]))
    return written, out


def _rcm(base_transform, where: np.ndarray, tilt) -> np.ndarray:
    """(n, 4, 4) T_world_rcm at (X, Y, Θ, height) rows."""
    T = base_transform(where[:, :3], 0.0, tilt)
    T[:, 2, 3] = where[:, 3]
    return T


def _rows(T: np.ndarray) -> np.ndarray:
    """(n, 7) x, y, z, qx, qy, qz, qw of (n, 4, 4) poses."""
    return np.column_stack([T[:, :3, 3], Rotation.from_matrix(T[:, :3, :3]).as_quat()])


def write_topics(path, topics: list[Topic], *, ros1: bool = False, storage: str = "mcap",
                 compression: str | None = None) -> None:
    """Write topics as one bag: ros1, a ROS 1 ``.bag`` (path is the file; compression None,
    ``"bz2"`` or ``"lz4"``), else ROS 2 (path is the folder; storage ``"mcap"`` or
    ``"sqlite3"``; compression None or ``"zstd"`` chunks for MCAP). Messages go into the file
    in the order of their topics' ``order`` (receive times by default)."""
    from rosbags import rosbag1, rosbag2
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:
        writer = rosbag1.Writer(Path(path))
        if compression:
            writer.set_compression(rosbag1.Writer.CompressionFormat[compression.upper()])
    else:
        writer = rosbag2.Writer(Path(path), version=9, storage_plugin=rosbag2.StoragePlugin[storage.upper()])
        if compression:
            writer.set_compression(rosbag2.CompressionMode.STORAGE, rosbag2.CompressionFormat.ZSTD)
    rows, keys, recv = [], [], []
    for k, topic in enumerate(topics):
        rows.append(_serialised(topic, store, ros1))
        n = len(topic.recv_ns)
        keys.append(np.asarray(topic.recv_ns if topic.order is None else topic.order, dtype=float))
        recv.append(np.column_stack([np.full(n, k), np.arange(n), np.asarray(topic.recv_ns, np.int64)]))
    order = np.argsort(np.concatenate(keys), kind="stable")
    which = np.concatenate(recv)[order]
    with writer:
        connections = [writer.add_connection(t.name, t.msgtype, typestore=store) for t in topics]
        for k, i, t_ns in which:
            writer.write(connections[k], int(t_ns), rows[k][i])


def _serialised(topic: Topic, store, ros1: bool) -> list:
    """Each message of the topic as bytes."""
    T = store.types
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    if topic.payload is not None:
        return [topic.payload] * len(topic.recv_ns)
    if topic.msgtype == rosmsg.STRING:
        return [bytes(serialize(T[rosmsg.STRING](data=text), rosmsg.STRING)) for text in topic.texts]
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="",
                                      **({"seq": 0} if ros1 else {}))
    if topic.msgtype == rosmsg.JOINT_STATE:
        msg = T[rosmsg.JOINT_STATE](header=header, name=list(topic.names), position=np.zeros(len(topic.names)),
                                    velocity=np.zeros(0), effort=np.zeros(0))
    elif topic.msgtype.endswith("TransformStamped"):
        msg = T[topic.msgtype](header=header, child_frame_id="", transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
    else:
        msg = T[topic.msgtype](header=header, pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
    template = bytes(serialize(msg, topic.msgtype))
    encoded = rosmsg.encode(template, topic.msgtype, ros1, topic.stamp_ns, topic.values)
    return [row.tobytes() for row in encoded]
