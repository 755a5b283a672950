"""dVRK ROS bags: ROS 2 (MCAP or sqlite3 ``.db3``, a folder or the file) and ROS 1 ``.bag``.

Per arm namespace ``[<prefix>/]PSM1`` … (``arm_map``, default the dVRK's usual PSM1 = right,
PSM2 = left), the topics read are:

- ``measured_cp``: the tool point (the dVRK's, which baseplace models) in the arm's reference
  frame, usually the endoscope camera's (``geometry_msgs/PoseStamped`` since dVRK 2.2,
  ``TransformStamped`` in 2.0/2.1);
- ``local/measured_cp``: the same from the arm's own remote centre of motion (RCM);
- ``measured_js``: the joint values (``sensor_msgs/JointState``; names ``outer_yaw`` … up to
  dVRK 2.2.1, ``yaw`` … from 2.3.0);
- ``[<prefix>/]SUJ/PSM1/local/measured_cp``: the RCM on the patient cart (set-up joints).

Messages are matched by header stamp (the bag's receive time where a stamp is zero) to the
arm's own timeline, its first of ``measured_cp``, ``local/measured_cp``, ``measured_js``.
Reading streams: only the numbers kept are held, whatever the bag's size.

What :func:`read` gives, in the log frame (the camera's, or the cart's with set-up joints):
the tool poses of each arm, the RCM of each arm where the bag says where it is (``T_log_rcm``,
:class:`~app.logs.recording.Recording`), world up where the bag fixes it, and which source
fixed it, for :func:`app.logs.placement.place`.
"""

from __future__ import annotations

import re
import struct
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from app import kinematics as kin
from app.logs._table import FileRead
from app.logs.recording import ARMS, LogFormatError, Trajectory

DEFAULT_ARM_MAP = {"PSM1": "right", "PSM2": "left"}
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
KINDS = ("measured_cp", "local/measured_cp", "measured_js")
JOINT_NAMES = {"2.3": ("yaw", "pitch", "insertion", "roll", "wrist_pitch", "wrist_yaw"),
               "2.2": kin.JOINT_NAMES}
#: A message more than this far in time from the arm's own sample is not its match [s].
MATCH_TOLERANCE_S = 0.02
#: The RCM moving more than this over the recording: the set-up joints moved.
RCM_MOVED_M = 0.005
RCM_MOVED_DEG = 2.0
#: Our PSM model against the robot's own forward kinematics: above this it is not their PSM.
MODEL_TOLERANCE_M = 0.001
MODEL_TOLERANCE_DEG = 1.0
_EPOCH_NS = 1_765_000_000 * 10**9  # written bags' clock starts here (2025-12-06), as a recorder's would

#: A topic baseplace reads: ``[<namespace>]/[SUJ/]<ARM>/<kind>``.
TOPIC = re.compile(r"^(?P<prefix>.*?)/(?P<suj>SUJ/)?(?P<arm>PSM\d+|ECM)/(?P<kind>local/measured_cp|measured_cp|"
                   r"measured_js)$")


def checked_arm_map(arm_map: dict | None) -> dict:
    """arm_map (namespace → arm; None: DEFAULT_ARM_MAP), checked: every arm left or right."""
    arm_map = dict(arm_map or DEFAULT_ARM_MAP)
    for name, arm in arm_map.items():
        if arm not in ARMS:
            raise LogFormatError(f"arm_map: {name} maps to {arm!r}, expected 'left' or 'right'")
    return arm_map


def feed(topic: str, arm_map: dict) -> tuple[str, str] | None:
    """(arm, kind) that a topic feeds, kind as in KINDS with an ``SUJ/`` prefix for the set-up
    joints; None for a topic baseplace does not read or of a namespace not in arm_map."""
    m = TOPIC.match(topic)
    if m is None or m["arm"] not in arm_map:
        return None
    return arm_map[m["arm"]], ("SUJ/" if m["suj"] else "") + m["kind"]


def no_topics_error(path: Path, arm_map: dict, holds: str) -> LogFormatError:
    """The error for a source without any topic baseplace reads; holds: what it has, in words."""
    return LogFormatError(f"{path}: none of the topics baseplace reads: it looks for <namespace>/{{measured_cp, "
                          f"local/measured_cp, measured_js}} of {', '.join(arm_map)} (arm_map {arm_map}); {holds}")


def is_bag(path: Path) -> bool:
    """A ROS bag file, or a ROS 2 bag folder (it holds metadata.yaml)."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() in BAG_SUFFIXES


@dataclass
class BagRead(FileRead):
    """A bag's FileRead, plus what fixes its frame: arm → (n, 4, 4) T_log_rcm per sample, world
    up in log coordinates (None: not fixed), and the source (``"setup joints"``, ``"local
    poses"``, ``"joint values"``, or ``""``)."""

    rcm: dict = field(default_factory=dict)
    up_log: np.ndarray | None = None
    source: str = ""
    warnings: list = field(default_factory=list)


@dataclass
class Series:
    """One topic's samples as read: stamps [s] and rows of numbers (a pose: x, y, z, qx, qy,
    qz, qw; joint values: in the order of names)."""

    t: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    names: tuple | None = None  # joint names (measured_js)


def read(path: Path, arm_map: dict | None = None, progress: bool | None = None) -> BagRead:
    """Read a dVRK bag. arm_map: namespace → arm (default DEFAULT_ARM_MAP); progress: a bar on
    stderr (None: when stderr is a terminal). Raises LogFormatError naming the file and what
    it holds when the needed topics are missing, or when the bag cannot be read."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    arm_map = checked_arm_map(arm_map)
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            wanted, found = {}, sorted({c.topic for c in reader.connections})
            for c in reader.connections:
                if (fed := feed(c.topic, arm_map)) is not None:
                    wanted[c.id] = fed
            if not any(kind in KINDS for _, kind in wanted.values()):
                raise no_topics_error(path, arm_map, "the bag holds " + (", ".join(found) if found else "no topics"))
            series = _stream(reader, [c for c in reader.connections if c.id in wanted], wanted, path, progress)
    except LogFormatError:
        raise
    except Exception as exc:  # rosbags' errors for corrupt, truncated or unknown bags
        raise LogFormatError(f"{path}: not a readable ROS bag ({type(exc).__name__}: {exc})") from None
    return assemble(path, series)


def _stream(reader, connections, wanted, path, progress) -> dict:
    from tqdm import tqdm

    series: dict = {}
    total = sum(c.msgcount for c in connections)
    bar = tqdm(total=total, desc=f"reading {path.name}", unit=" messages", file=sys.stderr, leave=False,
               disable=(not sys.stderr.isatty()) if progress is None else not progress)
    try:
        for con, bag_ns, raw in reader.messages(connections=connections):
            arm, kind = wanted[con.id]
            s = series.setdefault((arm, kind), Series())
            # The dVRK's messages are decoded from their bytes: message objects cost 10× more.
            if con.msgtype in _POSE_TYPES:
                t_ns, row = _decode_pose(raw, reader.is2, _POSE_TYPES[con.msgtype])
            elif con.msgtype in _JOINT_STATE:
                t_ns, names, row = _decode_joints(raw, reader.is2)
                if s.names is None:
                    s.names = names
                elif names != s.names:
                    raise LogFormatError(f"{path}: {con.topic} changes its joint names mid-bag ({s.names} → {names})")
            else:
                t_ns, row = _deserialized(reader, raw, con, path)
            s.t.append((t_ns or bag_ns) * 1e-9)
            s.rows.append(row)
            bar.update()
    finally:
        bar.close()
    return series


def _deserialized(reader, raw, con, path) -> tuple[int, np.ndarray]:
    """(stamp [ns], row) of a pose of another type than the dVRK's, through rosbags' messages."""
    msg = reader.deserialize(raw, con.msgtype)
    stamp = msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec, _pose_row(msg, con, path)


#: The pose messages decoded from their bytes: type → whether a child_frame_id string follows the header.
_POSE_TYPES = {f"geometry_msgs/{p}PoseStamped": False for p in ("msg/", "")}
_POSE_TYPES.update({f"geometry_msgs/{p}TransformStamped": True for p in ("msg/", "")})
_SEVEN = {"<": struct.Struct("<7d"), ">": struct.Struct(">7d")}
_JOINT_STATE = {"sensor_msgs/msg/JointState", "sensor_msgs/JointState"}


def _decode_joints(raw, ros2: bool) -> tuple[int, tuple, tuple]:
    """(stamp [ns], names, positions) of a JointState message's bytes (layouts as _decode_pose:
    header, the names as a sequence of strings, then the positions as a sequence of float64)."""
    raw = memoryview(raw)
    if ros2:
        end, body = (">" if raw[1] == 0 else "<"), raw[4:]
        sec, nsec, n = struct.unpack_from(end + "iII", body, 0)
        pos = (12 + n + 3) & ~3
    else:
        end, body = "<", raw
        _, sec, nsec, n = struct.unpack_from("<IIII", body, 0)
        pos = 16 + n
    count = struct.unpack_from(end + "I", body, pos)[0]
    pos += 4
    names = []
    for _ in range(count):
        if ros2:
            pos = (pos + 3) & ~3
        size = struct.unpack_from(end + "I", body, pos)[0]
        text = bytes(body[pos + 4 : pos + 4 + size])
        names.append((text[:-1] if ros2 else text).decode())  # CDR strings carry their NUL
        pos += 4 + size
    if ros2:
        pos = (pos + 3) & ~3
    count = struct.unpack_from(end + "I", body, pos)[0]
    pos += 4
    if ros2 and count:
        pos = (pos + 7) & ~7
    return sec * 1_000_000_000 + nsec, tuple(names), struct.unpack_from(f"{end}{count}d", body, pos)


def _decode_pose(raw, ros2: bool, child: bool) -> tuple[int, tuple]:
    """(stamp [ns], (x, y, z, qx, qy, qz, qw)) of a PoseStamped or TransformStamped message's bytes:
    ROS 2 CDR (a 4-byte encapsulation header, then fields aligned to their size from there) or
    ROS 1 (packed, little-endian). Both layouts are header, strings, then seven float64."""
    raw = memoryview(raw)
    if ros2:
        end = ">" if raw[1] == 0 else "<"
        body = raw[4:]
        sec, nsec, n = struct.unpack_from(end + "iII", body, 0)
        pos = 12 + n
        if child:
            pos = (pos + 3) & ~3
            pos += 4 + struct.unpack_from(end + "I", body, pos)[0]
        pos = (pos + 7) & ~7
    else:
        end, body = "<", raw
        _, sec, nsec, n = struct.unpack_from("<IIII", body, 0)
        pos = 16 + n
        if child:
            pos += 4 + struct.unpack_from("<I", body, pos)[0]
    return sec * 1_000_000_000 + nsec, _SEVEN[end].unpack_from(body, pos)


def _pose_row(msg, con, path) -> np.ndarray:
    """[x, y, z, qx, qy, qz, qw] of a PoseStamped or TransformStamped."""
    if hasattr(msg, "pose"):
        p, q = msg.pose.position, msg.pose.orientation
    elif hasattr(msg, "transform"):
        p, q = msg.transform.translation, msg.transform.rotation
    else:
        raise LogFormatError(f"{path}: {con.topic} is {con.msgtype}, expected geometry_msgs PoseStamped or "
                             "TransformStamped (poses), sensor_msgs JointState (joint values)")
    return np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w], dtype=float)


def _poses(rows: np.ndarray, what: str) -> np.ndarray:
    """(n, 4, 4) from rows [x, y, z, qx, qy, qz, qw]."""
    q = rows[:, 3:]
    norm = np.linalg.norm(q, axis=1)
    if not np.all(np.isfinite(rows)) or np.any(np.abs(norm - 1.0) > 0.01):
        bad = int(np.flatnonzero(~np.isfinite(rows).all(axis=1) | (np.abs(norm - 1.0) > 0.01))[0])
        raise LogFormatError(f"{what}: message {bad + 1} is not a pose (a non-finite value or a quaternion of norm "
                             f"{norm[bad]:.3f})")
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :3] = Rotation.from_quat(q / norm[:, None]).as_matrix()
    T[:, :3, 3] = rows[:, :3]
    return T


def _joints(s: Series, what: str) -> np.ndarray:
    """(n, 6) joint values in kinematics order, from either dVRK naming scheme."""
    for scheme in JOINT_NAMES.values():
        if set(scheme) <= set(s.names):
            idx = [s.names.index(n) for n in scheme]
            if any(len(row) != len(s.names) for row in s.rows):
                raise LogFormatError(f"{what}: a message has {len(s.names)} names but another number of positions")
            return np.asarray(s.rows, dtype=float)[:, idx]
    raise LogFormatError(f"{what}: joint names {', '.join(s.names)}; expected the dVRK's "
                         f"{', '.join(JOINT_NAMES['2.3'])} (from 2.3.0) or {', '.join(JOINT_NAMES['2.2'])}")


def _match(t_from: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """For each time of t_to, the index of the nearest sample of t_from (sorted), −1 beyond
    MATCH_TOLERANCE_S."""
    i = np.clip(np.searchsorted(t_from, t_to), 1, len(t_from) - 1) if len(t_from) > 1 else np.zeros(len(t_to), int)
    if len(t_from) > 1:
        i = np.where(np.abs(t_from[i - 1] - t_to) <= np.abs(t_from[i] - t_to), i - 1, i)
    return np.where(np.abs(t_from[i] - t_to) <= MATCH_TOLERANCE_S, i, -1)


def assemble(path: Path, series: dict) -> BagRead:
    """The recording from each (arm, kind) → Series: the topics time-aligned on the arm's own
    samples, and the frame fixed from what they hold (SUJ poses, local poses or joint values)."""
    arms, rcm, notes, warnings, sources, dropped, own = {}, {}, [], [], set(), {}, set()
    if not any(s.t for s in series.values()):
        raise LogFormatError(f"{path}: the bag has the topics baseplace reads, but no message on them")
    start = min(min(s.t) for s in series.values() if s.t)  # the recording's clock starts at 0 s, one for all arms
    for arm in ARMS:
        have = {kind: s for (a, kind), s in series.items() if a == arm and s.t}
        if not any(k in have for k in KINDS):
            continue
        kind0 = next(k for k in KINDS if k in have)
        t = np.asarray(have[kind0].t) - start
        order = np.argsort(t, kind="stable")
        t = t[order]
        keep = np.ones(len(t), dtype=bool)
        data = {}
        for kind, s in have.items():
            ts = np.asarray(s.t) - start
            o = np.argsort(ts, kind="stable")
            what = f"{path}: {arm} arm {kind}"
            values = _joints(s, what) if kind.endswith("measured_js") else _poses(np.asarray(s.rows), what)
            idx = _match(ts[o], t)
            keep &= idx >= 0
            data[kind] = values[o][np.maximum(idx, 0)]
        if not keep.any():
            raise LogFormatError(f"{path}: {arm} arm: no message of {', '.join(have)} lies within "
                                 f"{MATCH_TOLERANCE_S * 1000:.0f} ms of another")
        if not keep.all():
            dropped[f"{arm} arm samples without a match on every topic"] = int((~keep).sum())
        data = {k: v[keep] for k, v in data.items()}
        t = t[keep]
        local = data.get("local/measured_cp")
        if "measured_js" in data:
            T_fk = kin.fk(data["measured_js"])
            if local is not None:
                notes.append(_model_check(arm, T_fk, local, warnings))
            else:
                local = T_fk
        cp = data.get("measured_cp")
        suj = data.get("SUJ/local/measured_cp")
        if suj is not None and local is not None:  # the cart frame: RCM on the cart, tool from the RCM
            T_log_tip, T_log_rcm, source = suj @ local, suj, "setup joints"
        elif cp is not None and local is not None:  # the camera frame: RCM = measured_cp · local⁻¹
            T_log_tip, T_log_rcm = cp, cp @ np.linalg.inv(local)
            source = "local poses" if "local/measured_cp" in data else "joint values"
        elif cp is not None:
            T_log_tip, T_log_rcm, source = cp, None, ""
        else:  # the arm's own RCM frame
            T_log_tip, T_log_rcm = local, np.tile(np.eye(4), (len(local), 1, 1))
            source = "local poses" if "local/measured_cp" in data else "joint values"
            own.add(arm)
        sources.add(source)
        arms[arm] = Trajectory(t, T_log_tip[:, :3, 3].copy(), T_log_tip[:, :3, :3].copy())
        if T_log_rcm is not None:
            rcm[arm] = T_log_rcm
            _check_rcm(arm, t, T_log_rcm, notes, warnings)
    if not arms:
        raise LogFormatError(f"{path}: no arm has samples")
    if len(sources) > 1:  # one frame for both arms, or none
        raise LogFormatError(f"{path}: the arms' frames come from different sources ({', '.join(sorted(sources))}); "
                             "both arms need the same topics")
    source = sources.pop()
    if own and len(arms) == 2:
        raise LogFormatError(f"{path}: two arms, each in its own RCM frame (no measured_cp, no set-up joints): "
                             "their relative placement is unknown")
    up = None
    if source == "setup joints":
        up = np.array([0.0, 0.0, 1.0])  # the cart: its first set-up joint is a vertical slide
    elif rcm:
        z = sum(np.median(T[:, :3, 2], axis=0) for T in rcm.values())
        up = z / np.linalg.norm(z)
    rows = sum(len(s.t) for s in series.values())
    return BagRead(arms, rows, dropped, notes, "rosbag", False, rcm=rcm, up_log=up, source=source, warnings=warnings)


def _model_check(arm: str, T_fk: np.ndarray, T_local: np.ndarray, warnings: list) -> str:
    """fk(measured_js) against local/measured_cp: a note, and a warning when they disagree."""
    dp = np.linalg.norm(T_fk[:, :3, 3] - T_local[:, :3, 3], axis=1) * 1000
    R = np.einsum("nji,njk->nik", T_fk[:, :3, :3], T_local[:, :3, :3])
    dr = np.degrees(np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)))
    med, p99 = (np.median(dp), np.median(dr)), (np.percentile(dp, 99), np.percentile(dr, 99))
    text = (f"{arm} arm: our PSM model against the robot's (fk(measured_js) vs local/measured_cp): "
            f"{med[0]:.2f} mm / {med[1]:.2f}° median, {p99[0]:.2f} mm / {p99[1]:.2f}° 99th percentile")
    if p99[0] > MODEL_TOLERANCE_M * 1000 or p99[1] > MODEL_TOLERANCE_DEG:
        warnings.append(text + f": more than {MODEL_TOLERANCE_M * 1000:g} mm / {MODEL_TOLERANCE_DEG:g}°. Another "
                        "tool than the large needle driver, another tool-point convention or other kinematics: "
                        "baseplace's PSM is not this PSM, and its scores do not describe it")
    return text


def _check_rcm(arm: str, t: np.ndarray, T_log_rcm: np.ndarray, notes: list, warnings: list) -> None:
    """The spread of the RCM over the recording (a note), and a warning when it moves (the
    set-up joints were moved)."""
    p = T_log_rcm[:, :3, 3]
    dp = np.linalg.norm(p - np.median(p, axis=0), axis=1)
    z = T_log_rcm[:, :3, 2]
    z_med = np.median(z, axis=0)
    dz = np.degrees(np.arccos(np.clip(z @ (z_med / np.linalg.norm(z_med)), -1.0, 1.0)))
    notes.append(f"{arm} arm: remote centre within {dp.max() * 1000:.2f} mm and {dz.max():.2f}° of its median over "
                 "the recording")
    moved = (dp > RCM_MOVED_M) | (dz > RCM_MOVED_DEG)
    if moved.any():
        at = float(t[int(np.argmax(moved))] - t[0])
        warnings.append(f"{arm} arm: its remote centre moves {dp.max() * 1000:.1f} mm / {dz.max():.1f}° over the "
                        f"recording (first at {at:.1f} s): the set-up joints were moved; the recorded set-up is "
                        "their median, split the recording where they moved")


def write(path, arms: dict, placements: dict, *, T_camera_world=None, T_cart_world=None,
          topics=("measured_cp", "local/measured_cp", "measured_js", "SUJ/local/measured_cp"), ros1: bool = False,
          storage: str = "mcap", pose_type: str = "PoseStamped", joint_names: str = "2.3", prefix: str = "",
          namespaces: dict | None = None, zero_stamps: bool = False, tilts: dict | None = None) -> dict:
    """Write a dVRK bag of a recorded motion, for tests, benchmarks and the bundled example.

    arms: arm → Trajectory in the world frame (the dVRK tool point); placements: arm → (X [m],
    Y [m], Θ [rad], height [m]), or (n, 4) of them per sample (set-up joints that move), each
    RCM at ``Trans(X, Y, height) · Rz(Θ)``, times R_tilt for the arms of ``tilts`` (arm → (3, 3)). ``measured_cp`` is
    in the camera frame ``T_camera_world`` (default identity), the set-up joints' RCM in the cart
    frame ``T_cart_world`` (default identity). Samples the arm cannot reach from its placement
    are left out. ros1: a ROS 1 ``.bag`` (path is the file), else ROS 2 (path is the folder,
    storage ``"mcap"`` or ``"sqlite3"``); pose_type ``"PoseStamped"`` or ``"TransformStamped"``;
    joint_names ``"2.3"`` or ``"2.2"``; namespaces: arm → namespace (default PSM2 = left, PSM1 =
    right) under ``prefix``; zero_stamps: header stamps left at zero. Returns arm → (q (n, 6),
    t (n,)) as written.
    """
    from rosbags.typesys import Stores, get_typestore

    from app.base_pose import base_transform

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T_cw = np.eye(4) if T_camera_world is None else np.asarray(T_camera_world, dtype=float)
    T_kw = np.eye(4) if T_cart_world is None else np.asarray(T_cart_world, dtype=float)
    names = namespaces or {arm: ns for ns, arm in DEFAULT_ARM_MAP.items()}
    out, messages = {}, []
    for arm, traj in arms.items():
        where = np.broadcast_to(np.asarray(placements[arm], dtype=float), (len(traj), 4))
        T_wr = base_transform(where[:, :3], 0.0, (tilts or {}).get(arm))
        T_wr[:, 2, 3] = where[:, 3]
        T_wt = np.tile(np.eye(4), (len(traj), 1, 1))
        T_wt[:, :3, :3], T_wt[:, :3, 3] = traj.rotations, traj.positions
        q, ok = kin.ik(np.linalg.inv(T_wr) @ T_wt)
        q, t, T_wt, T_wr = q[ok], np.asarray(traj.t)[ok], T_wt[ok], T_wr[ok]
        out[arm] = (q, t)
        ns = f"{prefix}/{names[arm]}"
        per_topic = {"measured_cp": T_cw @ T_wt, "local/measured_cp": kin.fk(q), "SUJ/local/measured_cp": T_kw @ T_wr}
        for topic in topics:
            full = f"{prefix}/SUJ/{names[arm]}/local/measured_cp" if topic.startswith("SUJ/") else f"{ns}/{topic}"
            messages += [(ti, full, "js" if topic == "measured_js" else "pose",
                          q[k] if topic == "measured_js" else per_topic[topic][k]) for k, ti in enumerate(t)]
    messages.sort(key=lambda m: m[0])
    _write_messages(Path(path), messages, store, ros1, storage, pose_type, JOINT_NAMES[joint_names], zero_stamps)
    return out


def _write_messages(path: Path, messages, store, ros1, storage, pose_type, joint_names, zero_stamps) -> None:
    from rosbags import rosbag1, rosbag2

    T = store.types
    pkg = "/msg"  # rosbags names ROS 1 types as ROS 2 does
    Header, Time = T[f"std_msgs{pkg}/Header"], T["builtin_interfaces/msg/Time"]
    Pose, PoseStamped = T[f"geometry_msgs{pkg}/Pose"], T[f"geometry_msgs{pkg}/PoseStamped"]
    Point, Quaternion = T[f"geometry_msgs{pkg}/Point"], T[f"geometry_msgs{pkg}/Quaternion"]
    Transform, TransformStamped = T[f"geometry_msgs{pkg}/Transform"], T[f"geometry_msgs{pkg}/TransformStamped"]
    Vector3, JointState = T[f"geometry_msgs{pkg}/Vector3"], T[f"sensor_msgs{pkg}/JointState"]
    pose_msg = PoseStamped if pose_type == "PoseStamped" else TransformStamped

    def header(t_s):
        ns = 0 if zero_stamps else _EPOCH_NS + int(round(t_s * 1e9))
        kw = {"seq": 0} if ros1 else {}
        return Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id="", **kw)

    def message(t_s, kind, value):
        if kind == "js":
            return JointState(header=header(t_s), name=list(joint_names), position=np.asarray(value, dtype=float),
                              velocity=np.zeros(0), effort=np.zeros(0))
        qx, qy, qz, qw = Rotation.from_matrix(value[:3, :3]).as_quat()
        p = value[:3, 3]
        if pose_msg is PoseStamped:
            return PoseStamped(header=header(t_s), pose=Pose(position=Point(x=p[0], y=p[1], z=p[2]),
                                                              orientation=Quaternion(x=qx, y=qy, z=qz, w=qw)))
        return TransformStamped(header=header(t_s), child_frame_id="", transform=Transform(
            translation=Vector3(x=p[0], y=p[1], z=p[2]), rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)))

    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    writer = (rosbag1.Writer(path) if ros1 else
              rosbag2.Writer(path, version=9, storage_plugin=rosbag2.StoragePlugin[storage.upper()]))
    with writer:
        connections = {}
        for t_s, topic, kind, value in messages:
            msgtype = JointState.__msgtype__ if kind == "js" else pose_msg.__msgtype__
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(connections[topic], _EPOCH_NS + int(round(t_s * 1e9)),
                         serialize(message(t_s, kind, value), msgtype))
