"""dVRK ROS bags: ROS 2 (MCAP or sqlite3 ``.db3``, a folder or the file) and ROS 1 ``.bag``.

Per arm namespace ``[<prefix>/]PSM1`` … (``arm_map``, default the dVRK's usual PSM1 = right,
PSM2 = left), the topics read are:

- the arm's own, published together at its rate: ``measured_cp``, the tool point (the
  dVRK's, which baseplace models) in the arm's reference frame, usually the endoscope
  camera's (``geometry_msgs/PoseStamped`` since dVRK 2.2, ``TransformStamped`` in 2.0/2.1);
  ``local/measured_cp``, the same from the arm's own remote centre of motion (RCM);
  ``measured_js``, the joint values (``sensor_msgs/JointState``; names ``outer_yaw`` … up
  to dVRK 2.2.1, ``yaw`` … from 2.3.0);
- slower ones: ``[<prefix>/]SUJ/PSM1/local/measured_cp``, the RCM on the patient cart (the
  set-up joints, published at their own rate, on the Si over Bluetooth), and ``tool_type``
  (``std_msgs/String``, latched: the instrument, e.g. ``LARGE_NEEDLE_DRIVER:400006[..]``).

The arm's samples are those of its first own topic (in that order); its other own topics
are matched to them by stamp (within :data:`~app.logs.timeline.MATCH_TOLERANCE_S` and half
a sample interval, so no message stands in for a missing neighbour); the
set-up joints are interpolated onto them and ``tool_type`` held, so neither ever thins the
arm's samples. Each topic is cleaned first (:func:`app.logs.timeline.clean`: duplicates,
stamps out of order, clock jumps, NaN and non-unit quaternions). Whatever is dropped is
counted by topic and reason, and a recording that loses more than :data:`LOST_WARNING` of
an arm's samples is warned about. Gaps longer than ten samples are noted and break the
trajectory (a replay never bridges one). A file that ends early (a killed recorder) is read
up to where it ends, with a warning that says where (:mod:`app.logs.bagfile`).

What :func:`read` gives, in the log frame (the camera's, or the cart's with set-up joints):
the tool poses of each arm, the RCM of each arm where the bag says where it is (``T_log_rcm``,
:class:`~app.logs.recording.Recording`), world up where the bag fixes it, which source fixed
it, and each arm's instruments over time, for :func:`app.logs.placement.place`. Writing bags
(tests, benchmarks, the bundled example) is :mod:`app.bagwrite`.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from app import kinematics as kin
from app.logs import bag_blocks, bagfile, instruments, rosmsg, segments, timeline
from app.logs._table import FileRead
from app.logs.recording import ARMS, LogFormatError, Trajectory
from app.logs.timeline import MATCH_TOLERANCE_S, Series

DEFAULT_ARM_MAP = {"PSM1": "right", "PSM2": "left"}
KINDS = ("measured_cp", "local/measured_cp", "measured_js")  # an arm's own topics
SUJ = "SUJ/local/measured_cp"
TOOL = "tool_type"
JOINT_NAMES = {"2.3": ("yaw", "pitch", "insertion", "roll", "wrist_pitch", "wrist_yaw"),
               "2.2": kin.JOINT_NAMES}
#: Our PSM model against the robot's own forward kinematics: above this it is not their PSM.
FK_BATCH = 50_000  # samples to a batch of poses (FK's per-joint frames take 900 bytes a sample)
LOST_WARNING = 0.01  # an arm losing more than this share of its samples is warned about

#: A topic baseplace reads: ``[<namespace>]/<ARM>/<kind>`` or ``[<namespace>]/SUJ/<ARM>/local/measured_cp``.
TOPIC = re.compile(r"^(?P<prefix>.*?)/(?:(?P<suj>SUJ/)(?P<suj_arm>PSM\d+|ECM)/local/measured_cp|"
                   r"(?P<arm>PSM\d+|ECM)/(?P<kind>local/measured_cp|measured_cp|measured_js|tool_type))$")


def checked_arm_map(arm_map: dict | None) -> dict:
    """arm_map (namespace → arm; None: DEFAULT_ARM_MAP), checked: every arm left or right."""
    arm_map = dict(arm_map or DEFAULT_ARM_MAP)
    for name, arm in arm_map.items():
        if arm not in ARMS:
            raise LogFormatError(f"arm_map: {name} maps to {arm!r}, expected 'left' or 'right'")
    return arm_map


def feed(topic: str, arm_map: dict) -> tuple[str, str] | None:
    """(arm, kind) that a topic feeds, kind one of KINDS, SUJ or TOOL; None for a topic
    baseplace does not read or of a namespace not in arm_map."""
    m = TOPIC.match(topic)
    if m is None:
        return None
    name = m["suj_arm"] or m["arm"]
    if name not in arm_map:
        return None
    return arm_map[name], SUJ if m["suj"] else m["kind"]


def no_topics_error(path: Path, arm_map: dict, holds: str) -> LogFormatError:
    """The error for a source without any topic baseplace reads; holds: what it has, in words."""
    return LogFormatError(f"{path}: none of the topics baseplace reads: it looks for <namespace>/{{measured_cp, "
                          f"local/measured_cp, measured_js}} of {', '.join(arm_map)} (arm_map {arm_map}); {holds}")


is_bag = bagfile.is_bag


@dataclass
class BagRead(FileRead):
    """A bag's FileRead, plus what fixes its frame: arm → (n, 4, 4) T_log_rcm per sample, world
    up in log coordinates (None: not fixed), and the source (``"setup joints"``, ``"local
    poses"``, ``"joint values"``, or ``""``); each arm's instruments as ``tool_type`` names
    them, arm → [(from t [s], name)] in time order; each arm's samples, arm → (kept, of); and the
    arm and instrument each arm is scored with, arm → app.arm_model.ArmModel (app.logs.instruments.choose)."""

    rcm: dict = field(default_factory=dict)
    up_log: np.ndarray | None = None
    source: str = ""
    warnings: list = field(default_factory=list)
    instruments: dict = field(default_factory=dict)
    samples: dict = field(default_factory=dict)
    models: dict = field(default_factory=dict)


def read(path: Path, arm_map: dict | None = None, progress=None, arm_models: dict | None = None) -> BagRead:
    """Read a dVRK bag. arm_map: namespace → arm (default DEFAULT_ARM_MAP); progress: a
    callable given the fraction read (0 … 1), or None for a bar on stderr when it is a
    terminal; arm_models: arm → the app.arm_model.ArmModel the user gave (it wins over what the
    bag tells, and is checked against it). Raises LogFormatError naming the file and what it
    holds when the needed topics are missing, or when the bag cannot be read at all."""
    path = Path(path)
    arm_map = checked_arm_map(arm_map)
    bag = bagfile.open_bag(path)
    bar = None
    if progress is None and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=100, desc=f"reading {path.name}", unit="%", file=sys.stderr, leave=False,
                   bar_format="{desc} {percentage:3.0f}%|{bar:20}| {elapsed}<{remaining}")
        progress = lambda f: bar.update(round(100 * f) - bar.n)  # noqa: E731
    topics: dict[int, _Topic] = {}  # channel key → its messages so far
    skipped: list[str] = []

    def wanted(ch: bag_blocks.Channel) -> bool:
        fed = feed(ch.topic, arm_map)
        if fed is not None and fed[1] == TOOL and ch.msgtype != rosmsg.STRING:  # the instrument is a nicety
            skipped.append(f"{ch.topic} is {ch.msgtype}, not std_msgs/String: the instrument is not read from it")
            return False
        return fed is not None

    try:
        for block in bag.blocks(wanted, progress):
            for key in np.unique(block.channel).tolist():
                m = block.channel == key
                topic = topics.setdefault(key, _Topic(bag.channels[key]))
                topic.add(block.t_ns[m], _decode(path, bag.channels[key], block, m, topic.like))
    except LogFormatError:
        raise
    except Exception as exc:  # a container too damaged to read at all
        raise LogFormatError(f"{path}: not a readable ROS bag ({type(exc).__name__}: {exc})") from None
    finally:
        if bar is not None:
            bar.close()
    series = {feed(topic.channel.topic, arm_map): topic.series() for topic in topics.values()}
    del topics
    if not any(kind in KINDS for _, kind in series):
        found = sorted({ch.topic for ch in bag.channels.values()})
        raise no_topics_error(path, arm_map, "the bag holds " + (", ".join(found) if found else "no topics"))
    out = assemble(path, series, arm_models)
    out.notes = bag.notes + list(dict.fromkeys(skipped)) + out.notes
    for d in bag.damage:
        held = (bag.last_ns - bag.first_ns) / 1e9 if bag.first_ns is not None else 0.0
        out.warnings.insert(0, f"{d.file.name}: the file ends early, at byte {d.at_byte:,} of {d.size:,} ({d.why}): "
                            f"read what it holds, the recording's first {held:.1f} s")
    return out


def _decode(path: Path, ch: bag_blocks.Channel, block: bag_blocks.Block, m: np.ndarray, like) -> rosmsg.Decoded:
    if ch.msgtype not in rosmsg.POSE_TYPES and ch.msgtype not in (rosmsg.JOINT_STATE, rosmsg.STRING):
        raise LogFormatError(f"{path}: {ch.topic} is {ch.msgtype}, expected geometry_msgs PoseStamped or "
                             "TransformStamped (poses), sensor_msgs JointState (joint values), std_msgs String "
                             "(tool_type)")
    return rosmsg.decode(ch.msgtype, ch.ros1, block.buf, block.start[m], block.size[m], like)


class _Topic:
    """One topic's messages, gathered block by block into arrays that grow by a quarter as they
    fill: a long bag's numbers are never held twice, nor in many pieces. The messages the
    decoder could not read (a JointState naming other joints than the topic's first message
    too) are dropped as they come, and counted."""

    def __init__(self, channel: bag_blocks.Channel):
        self.channel = channel
        self.like: rosmsg.Decoded | None = None  # the first block with the topic's joint names
        self.n = 0
        self.t_ns = self.recv_ns = self.values = None
        self.texts = [] if channel.msgtype == rosmsg.STRING else None
        self.unreadable: dict = {}

    def add(self, recv_ns: np.ndarray, d: rosmsg.Decoded) -> None:
        if d.names and self.like is None:
            self.like = d
        keep = d.ok & ~d.other_names if d.other_names is not None else d.ok
        _lost(self.unreadable, "not a readable message of its type", ~d.ok)
        if d.other_names is not None:
            names = ", ".join(self.like.names) if self.like is not None else ""
            _lost(self.unreadable, f"names other joints than its first message ({names})", d.ok & d.other_names)
        if self.texts is not None:
            self.texts += [x for x, k in zip(d.texts, keep) if k]
        m = int(keep.sum())
        if self.t_ns is None or (self.n == 0 and self.values.shape[1] != d.values.shape[1]):
            width = self.like.values.shape[1] if self.like is not None else d.values.shape[1]
            self.t_ns, self.recv_ns, self.values = np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, width))
        if self.n + m > len(self.t_ns):
            cap = max(self.n + m, int(1.25 * len(self.t_ns)), 4096)
            for name in ("t_ns", "recv_ns", "values"):
                old = getattr(self, name)
                new = np.empty((cap, *old.shape[1:]), old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        self.t_ns[self.n: self.n + m] = d.stamp_ns[keep]
        self.recv_ns[self.n: self.n + m] = recv_ns[keep]
        if m:
            self.values[self.n: self.n + m] = d.values[keep]
        self.n += m

    def series(self) -> Series:
        """The topic as a Series (its arrays trimmed to the messages; the buffers let go)."""
        n, names = self.n, self.like.names if self.like is not None else None
        arrays = [a[:n].copy() if a is not None else np.zeros(0) for a in (self.t_ns, self.recv_ns, self.values)]
        self.t_ns = self.recv_ns = self.values = None
        return Series(self.channel.topic, *arrays, names, self.texts, self.unreadable)


def _poses(rows: np.ndarray) -> np.ndarray:
    """(n, 4, 4) from rows [x, y, z, qx, qy, qz, qw] (quaternions checked by timeline.clean)."""
    q = rows[:, 3:]
    T = np.zeros((len(rows), 4, 4))
    T[:, 3, 3] = 1.0
    T[:, :3, :3] = Rotation.from_quat(q / np.linalg.norm(q, axis=1, keepdims=True)).as_matrix()
    T[:, :3, 3] = rows[:, :3]
    return T


def _joints(c: timeline.Cleaned, values: np.ndarray, what: str) -> np.ndarray:
    """(n, 6) joint values in kinematics order, from either dVRK naming scheme."""
    names = tuple(c.names or ())
    for scheme in JOINT_NAMES.values():
        if set(scheme) <= set(names):
            return values[:, [names.index(n) for n in scheme]]
    raise LogFormatError(f"{what}: joint names {', '.join(names) or '(none)'}; expected the dVRK's "
                         f"{', '.join(JOINT_NAMES['2.3'])} (from 2.3.0) or {', '.join(JOINT_NAMES['2.2'])}")


def assemble(path: Path, series: dict, arm_models: dict | None = None) -> BagRead:
    """The recording from each (arm, kind) → Series: every topic cleaned, the arm's own topics
    matched on its samples, the set-up joints and the instrument brought onto them, each arm's
    model chosen (arm_models: the user's, arm → ArmModel; app.logs.instruments.choose), gaps found,
    and the frame fixed from what they hold (SUJ poses, local poses or joint values). Each
    Series is taken out of ``series`` as it is cleaned, so that only one copy is held."""
    cleaned = {}
    for key in list(series):
        cleaned[key] = timeline.clean(series.pop(key), pose=key[1] not in ("measured_js", TOOL))
    if not any(len(c.t_ns) for c in cleaned.values()):
        raise LogFormatError(f"{path}: the bag has the topics baseplace reads, but no usable message on them")
    arm_topics = [c for (_, kind), c in cleaned.items() if kind in KINDS and len(c.t_ns)]
    # One clock for all arms, from 0 s at the arms' first own message (a latched tool_type may come earlier).
    start = min(int(c.t_ns[0]) for c in arm_topics or cleaned.values() if len(c.t_ns))
    arms, rcm, notes, warnings, sources, dropped, own = {}, {}, [], [], set(), {}, set()
    instruments, samples, models = {}, {}, {}
    for c in cleaned.values():
        notes += c.notes
        for reason, n in c.dropped.items():
            dropped[f"{c.topic}: {reason}"] = n
    for arm in ARMS:
        have = {kind: c for (a, kind), c in cleaned.items() if a == arm and len(c.t_ns)}
        kinds = [k for k in KINDS if k in have]
        if not kinds:
            if have:
                notes.append(f"{arm} arm: {', '.join(c.topic for c in have.values())} but none of its own topics "
                             f"({', '.join(KINDS)}): no samples")
            continue
        got = _arm(path, arm, have, kinds, start, notes, warnings, dropped, (arm_models or {}).get(arm))
        for key in [k for k in cleaned if k[0] == arm]:  # its numbers are in the trajectory now
            cleaned[key] = replace(cleaned[key], t_ns=cleaned[key].t_ns[:0], values=cleaned[key].values[:0])
        if got is None:
            continue
        traj, T_log_rcm, source, tools, samples[arm], models[arm] = got
        arms[arm] = traj
        sources.add(source)
        if tools:
            instruments[arm] = tools
        if source in ("local poses", "joint values") and "measured_cp" not in have:
            own.add(arm)
        if T_log_rcm is not None:
            rcm[arm] = T_log_rcm
            _check_rcm(arm, traj.t, T_log_rcm, notes, warnings)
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
    rows = sum(c.read for c in cleaned.values())
    return BagRead(arms, rows, dropped, notes, "rosbag", False, rcm=rcm, up_log=up, source=source, warnings=warnings,
                   instruments=instruments, samples=samples, models=models)


def _arm(path, arm, have, kinds, start, notes, warnings, dropped, forced=None):
    """One arm's trajectory from its cleaned topics: (Trajectory, T_log_rcm (n, 4, 4) or None,
    frame source, instruments [(from t [s], name)], (samples kept, of), its ArmModel), or None
    when no sample is left. forced: the user's model for it, or None."""
    master = have[kinds[0]]
    t_ns = master.t_ns
    lost = {f"{master.topic}: {r}": n for r, n in master.dropped.items()
            if not r.startswith(("a duplicate", "the stamp of"))}  # the messages that were samples
    keep = np.ones(len(t_ns), bool)
    rows = {kinds[0]: master.values}
    # Within half a sample interval at most: a message missing is never stood in for by its neighbour's.
    tol = int(min(MATCH_TOLERANCE_S * 1e9, np.median(np.diff(t_ns)) / 2 if len(t_ns) > 1 else np.inf))
    for kind in kinds[1:]:
        c = have[kind]
        idx = timeline.match(c.t_ns, t_ns, tol)
        _lost(lost, f"{arm} arm samples: no {c.topic} message within {tol / 1e6:.3g} ms", keep & (idx < 0))
        keep &= idx >= 0
        same = len(idx) == len(c.t_ns) and np.array_equal(idx, np.arange(len(idx)))  # one message a sample
        rows[kind] = c.values if same else c.values[np.maximum(idx, 0)]
    tool = None
    if TOOL in have:
        c = have[TOOL]
        at = timeline.hold(c.t_ns, t_ns)
        tool = np.array(c.texts, dtype=object)[at]
        none = np.array([not x.strip() or x.strip().upper() == "ERROR" for x in c.texts], bool)[at]
        _lost(lost, f"{arm} arm samples: no instrument mounted ({c.topic} empty or ERROR)", keep & none)
        keep &= ~none
        if c.t_ns[0] > t_ns[0] + tol:
            notes.append(f"{arm} arm: {c.topic} {c.texts[0]!r} taken as the instrument before its first message, "
                         f"at {(c.t_ns[0] - start) / 1e9:.1f} s (it is latched)")
    dropped.update({r: n for r, n in lost.items() if not r.startswith(master.topic)})
    of = master.read - master.duplicates
    kept = int(keep.sum())
    if of and (of - kept) / of > LOST_WARNING:
        why = "; ".join(f"{n} {r}" for r, n in lost.items())
        warnings.append(f"{arm} arm: {of - kept} of its {of} samples ({(of - kept) / of:.1%}) were dropped ({why}): "
                        "the working pattern, scores and replays are computed on the rest")
    if not kept:
        notes.append(f"{arm} arm: no sample has every one of {', '.join(have[k].topic for k in kinds)} "
                     f"within {tol / 1e6:.3g} ms")
        return None
    t_ns = t_ns[keep]
    t = (t_ns - start) / 1e9
    tools = []
    if tool is not None:
        tool = tool[keep]
        tools = [(float(t[k]), str(tool[k])) for k in np.r_[0, np.flatnonzero(tool[1:] != tool[:-1]) + 1]]
        more_notes, more_warnings = instruments.lines(arm, tools)
        notes += more_notes
        warnings += more_warnings
    if not keep.all():
        rows = {k: v[keep] for k, v in rows.items()}
    q = _joints(have["measured_js"], rows["measured_js"], f"{path}: {arm} arm {have['measured_js'].topic}") \
        if "measured_js" in rows else None
    local = rows.get("local/measured_cp")
    every = slice(None, None, max(1, -(-len(t_ns) // instruments.CHECK_SAMPLES)))
    model, more_notes, more_warnings = instruments.choose(
        arm, tools, None if q is None else q[every], None if q is None or local is None else _poses(local[every]),
        forced)
    notes += more_notes
    warnings += more_warnings
    suj = have.get(SUJ)
    positions, rotations, T_log_rcm, source = _tool_and_rcm(rows, q, suj, t_ns, model)
    if source == "setup joints":
        notes.append(_suj_note(arm, suj, t_ns))
    breaks = timeline.gaps(t)
    if len(breaks):
        notes.append(_gap_note(arm, t, breaks))
    return Trajectory(t, positions, rotations, breaks), T_log_rcm, source, tools, (kept, of), model


def _tool_and_rcm(rows: dict, q, suj, t_ns: np.ndarray, model):
    """(positions (n, 3), rotations (n, 3, 3) of the tool, T_log_rcm (n, 4, 4) or None, the frame
    source) from an arm's aligned rows (kind → (n, k)), its joint values q (n, 6) or None (fk of
    its model: app.arm_model.ArmModel) and its cleaned set-up joints or None; FK_BATCH samples at
    a time, so that no whole (n, 4, 4) but
    T_log_rcm is ever held."""
    n = len(t_ns)
    local = "local/measured_cp" in rows or q is not None
    source = "local poses" if "local/measured_cp" in rows else "joint values"
    if suj is not None and local:  # the cart frame: RCM on the cart, tool from the RCM
        source = "setup joints"
    elif "measured_cp" in rows and not local:
        source = ""
    T_log_rcm = None if source == "" else np.empty((n, 4, 4))
    positions, rotations = np.empty((n, 3)), np.empty((n, 3, 3))
    for begin in range(0, n, FK_BATCH):
        sl = slice(begin, min(n, begin + FK_BATCH))
        T_rcm_tip = (_poses(rows["local/measured_cp"][sl]) if "local/measured_cp" in rows
                     else kin.fk(q[sl], model) if q is not None else None)
        if source == "setup joints":
            T_log_rcm[sl] = timeline.interpolate_poses(suj.t_ns, suj.values, t_ns[sl])
            T_log_tip = T_log_rcm[sl] @ T_rcm_tip
        elif "measured_cp" in rows:  # the camera frame: RCM = measured_cp · local⁻¹
            T_log_tip = _poses(rows["measured_cp"][sl])
            if T_log_rcm is not None:
                T_log_rcm[sl] = T_log_tip @ np.linalg.inv(T_rcm_tip)
        else:  # the arm's own RCM frame
            T_log_tip = T_rcm_tip
            T_log_rcm[sl] = np.eye(4)
        positions[sl], rotations[sl] = T_log_tip[:, :3, 3], T_log_tip[:, :3, :3]
    return positions, rotations, T_log_rcm, source


def _lost(dropped: dict, reason: str, mask) -> None:
    n = int(np.count_nonzero(mask))
    if n:
        dropped[reason] = dropped.get(reason, 0) + n


def _suj_note(arm: str, c: timeline.Cleaned, t_ns: np.ndarray) -> str:
    """How the set-up joints were brought onto the arm's samples."""
    rate = lambda t: 1e9 / np.median(np.diff(t)) if len(t) > 1 else 0.0  # noqa: E731
    text = (f"{arm} arm: set-up joints ({c.topic}, {len(c.t_ns)} messages at {rate(c.t_ns):.3g} Hz) interpolated "
            f"onto the arm's samples at {rate(t_ns):.3g} Hz")
    before, after = (c.t_ns[0] - t_ns[0]) / 1e9, (t_ns[-1] - c.t_ns[-1]) / 1e9
    held = [f"{s:.2f} s {w}" for s, w in ((before, "before their first message"), (after, "after their last"))
            if s > 0]
    return text + (f", held {' and '.join(held)}" if held else "")


def _gap_note(arm: str, t: np.ndarray, breaks: np.ndarray) -> str:
    where = ", ".join(f"{t[b - 1]:.2f}–{t[b]:.2f} s" for b in breaks[:5]) + (" …" if len(breaks) > 5 else "")
    return (f"{arm} arm: {len(breaks)} gap{'s' * (len(breaks) != 1)} longer than {timeline.GAP_SAMPLES} samples "
            f"({where}): no motion is taken across a gap (replays stop at it)")


def _check_rcm(arm: str, t: np.ndarray, T_log_rcm: np.ndarray, notes: list, warnings: list) -> None:
    """The spread of the RCM over the recording (a note), and a warning when it moves (the
    set-up joints were moved: app.logs.segments)."""
    p = T_log_rcm[:, :3, 3]
    dp = np.linalg.norm(p - np.median(p, axis=0), axis=1)
    z = T_log_rcm[:, :3, 2]
    z_med = np.median(z, axis=0)
    dz = np.degrees(np.arccos(np.clip(z @ (z_med / np.linalg.norm(z_med)), -1.0, 1.0)))
    notes.append(f"{arm} arm: remote centre within {dp.max() * 1000:.2f} mm and {dz.max():.2f}° of its median over "
                 "the recording")
    spans = segments.setups(t, T_log_rcm)
    if len(spans) > 1:
        at = ", ".join(f"{t[b - 1]:.1f} s" for _, b in spans[:-1])
        warnings.append(f"{arm} arm: its remote centre moves {dp.max() * 1000:.1f} mm / {dz.max():.1f}° over the "
                        f"recording ({len(spans)} set-ups; moved at {at}): the set-up joints were moved; the recorded "
                        "set-up is their median; --split-at-setup-change reads one segment per set-up")
