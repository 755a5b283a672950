"""The dVRK's messages as arrays: PoseStamped, TransformStamped and JointState decoded many at
a time from their bytes (ROS 2 CDR, either byte order, and ROS 1), and encoded the same way
for the bag writer; std_msgs/String (``tool_type``) one at a time, there are few.

A message's layout is its header (stamp, frame id), strings, then float64 numbers. The layout
functions find, for every message at once, where its stamp and numbers lie; decoding gathers
them, encoding writes them into copies of one template message. A message whose lengths run
past its end is flagged, never read past.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Pose types → whether a child_frame_id string follows the header (TransformStamped).
POSE_TYPES = {"geometry_msgs/msg/PoseStamped": False, "geometry_msgs/msg/TransformStamped": True}
JOINT_STATE = "sensor_msgs/msg/JointState"
STRING = "std_msgs/msg/String"
MAX_NAMES = 64  # a JointState with more names than this is not a dVRK arm's


@dataclass
class Decoded:
    """Messages decoded: stamp_ns (n,) the header stamps [ns], values (n, k) float64 (a pose:
    x, y, z, qx, qy, qz, qw; joint values in the order of ``names``), ok (n,) False where the
    bytes are not such a message, other_names (n,) True where a JointState names other joints
    than the first message (or than ``like``, given to :func:`decode`), texts the strings of a
    String topic."""

    stamp_ns: np.ndarray
    values: np.ndarray
    ok: np.ndarray
    names: tuple | None = None
    other_names: np.ndarray | None = None
    texts: list | None = None


def _take(buf: np.ndarray, at: np.ndarray, width: int, big: np.ndarray | None = None) -> np.ndarray:
    """(n, width) bytes of buf from each offset (clipped into buf: callers mask what lies
    outside a message); with ``big``, each row's bytes reversed where it is True."""
    if len(buf) < width:
        return np.zeros((len(at), width), np.uint8)
    windows = np.lib.stride_tricks.as_strided(buf, (len(buf) - width + 1, width), (1, 1), writeable=False)
    rows = windows[np.clip(at, 0, len(buf) - width)]  # a view of buf: only the rows taken are copied
    if big is not None and big.any():
        rows[big] = rows[big, ::-1]
    return rows


def _uint32(buf, at, big) -> np.ndarray:
    return _take(buf, at, 4, big).view("<u4").ravel().astype(np.int64)


def _float64s(buf, at, count: int, big) -> np.ndarray:
    """(n, count) float64 from each offset; big-endian rows byte-swapped value by value."""
    rows = _take(buf, at, 8 * count).reshape(len(at), count, 8)
    if big is not None and big.any():
        rows[big] = rows[big, :, ::-1]
    return rows.reshape(len(at), 8 * count).view("<f8").copy()


def _header(buf, start, ros1: bool):
    """(body start, big-endian flags, stamp [ns] (n,), position after the header's frame id,
    relative to the body) of each message: a ROS 2 message's 4-byte encapsulation (its second
    byte is 1 for little-endian CDR) comes before its body; a ROS 1 header has a sequence number."""
    head = _take(buf, start, 16).copy()  # ROS 2: encapsulation, sec, nanosec, frame id length; ROS 1: seq first
    if ros1:
        big = np.zeros(len(start), bool)
    else:
        big = (head[:, 1] & 1) == 0
        if big.any():  # each 4-byte field reversed in place
            head[big, 4:] = head[big, 4:].reshape(-1, 3, 4)[:, :, ::-1].reshape(-1, 12)
    fields = head.view("<u4").astype(np.int64)
    sec, nsec, n = fields[:, 1], fields[:, 2], fields[:, 3]
    if ros1:
        return start, big, sec * 1_000_000_000 + nsec, 16 + n
    sec = np.where(sec >= 2**31, sec - 2**32, sec)  # int32
    return start + 4, big, sec * 1_000_000_000 + nsec, 12 + n


def _align(p, k: int, ros1: bool):
    """CDR aligns a field to its size, counted from the body's start; ROS 1 is packed."""
    return p if ros1 else (p + k - 1) // k * k


def pose_layout(buf, start, size, ros1: bool, child: bool):
    """(stamp [ns], body start, where the seven numbers start (relative to the body), big-endian
    flags, ok) of each pose message."""
    body, big, stamp, p = _header(buf, start, ros1)
    if child:
        p = _align(p, 4, ros1)
        p = p + 4 + _uint32(buf, body + p, big)
    p = _align(p, 8, ros1)
    ok = (p > 0) & (body + p + 56 <= start + size) & (p < size)
    return stamp, body, p, big, ok


def joint_layout(buf, start, size, ros1: bool):
    """(stamp [ns], body start, names span (start, end) relative to the body, the positions'
    count and start, big-endian flags, ok) of each JointState message."""
    body, big, stamp, p = _header(buf, start, ros1)
    end = start + size - body
    p = _align(p, 4, ros1)
    count = _uint32(buf, body + p, big)
    p = p + 4
    names_at = p.copy()
    ok = (p <= end) & (count <= MAX_NAMES)
    for k in range(int(count[ok].max()) if ok.any() else 0):
        active = ok & (count > k)
        q = _align(p, 4, ros1)
        length = _uint32(buf, body + q, big)
        p = np.where(active, q + 4 + length, p)
        ok &= p <= end
    names_end = p.copy()
    p = _align(p, 4, ros1)
    n_pos = _uint32(buf, body + p, big)
    p = p + 4
    p = np.where(n_pos > 0, _align(p, 8, ros1), p)
    ok &= (n_pos <= MAX_NAMES) & (p + 8 * n_pos <= end)
    q = p + 8 * n_pos
    for _ in ("velocity", "effort"):  # they follow as positions do: the message must hold them
        q = _align(q, 4, ros1)
        n_more = _uint32(buf, body + q, big)
        q = q + 4
        q = np.where(n_more > 0, _align(q, 8, ros1), q) + 8 * n_more
        ok &= (n_more <= MAX_NAMES) & (q <= end)
    return stamp, body, (names_at, names_end), n_pos, p, big, ok


def _names_span(names: tuple, ros1: bool, big: bool) -> tuple[np.ndarray, np.ndarray]:
    """The bytes the names serialise to after their count (the span starts aligned to 4), and
    which of them are meaningful (not CDR's alignment padding, whose content is unspecified)."""
    out, meaningful = bytearray(), []
    for name in names:
        pad = _align(len(out), 4, ros1) - len(out)
        out += bytes(pad)
        meaningful += [False] * pad
        text = name.encode() + (b"" if ros1 else b"\x00")
        out += len(text).to_bytes(4, "big" if big else "little") + text
        meaningful += [True] * (4 + len(text))
    return np.frombuffer(bytes(out), np.uint8), np.array(meaningful, bool)


def _names(raw: bytes, count: int, ros1: bool) -> tuple[str, ...]:
    """The names of one message's names span (after the count): CDR strings carry a NUL and
    are aligned to 4 from the body's start (the span starts so aligned)."""
    out, p = [], 0
    for _ in range(count):
        p = _align(p, 4, ros1)
        n = int.from_bytes(raw[p: p + 4], "little")
        text = raw[p + 4: p + 4 + n]
        out.append((text if ros1 else text[:-1]).decode("utf-8", "replace"))
        p += 4 + n
    return tuple(out)


def decode(msgtype: str, ros1: bool, buf, start, size, like: Decoded | None = None) -> Decoded:
    """The messages at ``buf[start:start + size]`` of one topic (its type, its serialisation);
    a JointState's names are compared with those of ``like`` (the topic's first block), else
    with its first readable message's."""
    start, size = np.asarray(start, np.int64), np.asarray(size, np.int64)
    n = len(start)
    if msgtype in POSE_TYPES:
        stamp, body, p, big, ok = pose_layout(buf, start, size, ros1, POSE_TYPES[msgtype])
        return Decoded(stamp, _float64s(buf, body + p, 7, big), ok)
    if msgtype == JOINT_STATE:
        stamp, body, (n0, n1), n_pos, p, big, ok = joint_layout(buf, start, size, ros1)
        if like is not None and like.names:
            names = like.names
        elif ok.any():
            first = int(np.argmax(ok))
            at = int(body[first] + n0[first])
            count = int.from_bytes(bytes(buf[at - 4: at]), "big" if big[first] else "little")
            names = _names(bytes(buf[at: body[first] + n1[first]]), count, ros1)
        else:
            return Decoded(stamp, np.zeros((n, 0)), ok, (), np.zeros(n, bool))
        same = ok & (n_pos >= len(names))
        for order in (False, True):
            ref, meaningful = _names_span(names, ros1, order)
            rows = same & (big == order)
            rows &= n1 - n0 == len(ref)
            if len(ref) and rows.any():
                rows[rows] = ((_take(buf, body[rows] + n0[rows], len(ref)) == ref) | ~meaningful).all(axis=1)
            same[big == order] = rows[big == order]
        return Decoded(stamp, _float64s(buf, body + p, len(names), big), ok, names, ok & ~same)
    if msgtype == STRING:
        texts, ok = [], np.ones(n, bool)
        for k in range(n):
            raw = bytes(buf[start[k]: start[k] + size[k]])
            body = raw if ros1 else raw[4:]
            length = int.from_bytes(body[:4], "little" if ros1 or raw[1] & 1 else "big")
            ok[k] = 4 + length <= len(body)
            text = body[4: 4 + length]
            texts.append((text if ros1 else text.rstrip(b"\x00")).decode("utf-8", "replace"))
        return Decoded(np.zeros(n, np.int64), np.zeros((n, 0)), ok, texts=texts)
    raise ValueError(f"no decoder for {msgtype}")


def encode(template: bytes, msgtype: str, ros1: bool, stamp_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(n, len(template)) bytes: copies of one serialised message of the type (its frame ids,
    joint names and number count as every message has them) with each row's stamp and numbers
    written in. Little-endian, as the template is."""
    stamp_ns = np.asarray(stamp_ns, np.int64)
    values = np.asarray(values, np.float64)
    t = np.frombuffer(template, np.uint8)
    one = (np.zeros(1, np.int64), np.array([len(t)], np.int64))
    if msgtype in POSE_TYPES:
        _, body, p, big, ok = pose_layout(t, *one, ros1, POSE_TYPES[msgtype])
    elif msgtype == JOINT_STATE:
        _, body, _, n_pos, p, big, ok = joint_layout(t, *one, ros1)
        if int(n_pos[0]) != values.shape[1]:
            raise ValueError(f"the template has {int(n_pos[0])} positions, the values {values.shape[1]}")
    else:
        raise ValueError(f"no encoder for {msgtype}")
    if not ok[0] or big[0]:
        raise ValueError("the template is not a little-endian message of its type")
    out = np.tile(t, (len(stamp_ns), 1))
    at = int(body[0]) + (4 if ros1 else 0)  # the stamp's seconds (after ROS 1's sequence number)
    out[:, at: at + 4] = (stamp_ns // 1_000_000_000).astype("<u4" if ros1 else "<i4").view(np.uint8).reshape(-1, 4)
    out[:, at + 4: at + 8] = (stamp_ns % 1_000_000_000).astype("<u4").view(np.uint8).reshape(-1, 4)
    v = int(body[0] + p[0])
    out[:, v: v + 8 * values.shape[1]] = np.ascontiguousarray(values).view(np.uint8).reshape(len(values), -1)
    return out
