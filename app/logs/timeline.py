"""A recording's topics in time: each topic's faults found and counted (:func:`clean`), then
the topics put onto one arm's samples (:func:`match`, :func:`interpolate_poses`,
:func:`hold`) and the gaps in them found (:func:`gaps`).

What a recorder leaves behind: messages that are not numbers, duplicated messages, stamps
out of order, a clock that jumps. ``clean`` drops only what cannot be used (counted by
reason), sorts what came out of order, and takes a jumping stamp clock back onto the bag's
receive times; everything it did is said in its notes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from app.logs._table import QUATERNION_TOLERANCE

MATCH_TOLERANCE_S = 0.02  # an arm's own topics: a message further than this from the sample is not its match
GAP_SAMPLES = 10  # a step longer than this many median sample intervals is a gap in the recording
CLOCK_JUMP_S = 1.0  # a stamp step this far from the receive times' step is a clock jump, not transport delay


@dataclass
class Series:
    """One topic's messages as read, in file order: stamps t_ns (n,) [ns] (the header's; zero
    where the publisher left it unset), receive times recv_ns (n,) [ns], values (n, k) (a pose:
    x, y, z, qx, qy, qz, qw; joint values in the order of ``names``), texts (strings, e.g.
    ``tool_type``), and counts of messages the decoder could not read, by reason."""

    topic: str
    t_ns: np.ndarray
    recv_ns: np.ndarray
    values: np.ndarray
    names: tuple | None = None
    texts: list | None = None
    unreadable: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t_ns)


@dataclass
class Cleaned:
    """A topic after :func:`clean`: t_ns (n,) strictly increasing, values (n, k), texts,
    dropped (reason → messages), duplicates among them, and notes of what was mended."""

    topic: str
    t_ns: np.ndarray
    values: np.ndarray
    texts: list | None
    names: tuple | None
    read: int
    dropped: dict
    duplicates: int
    notes: list


def clean(s: Series, pose: bool) -> Cleaned:
    """Usable messages of a topic, in time order.

    Dropped (counted by reason): what the decoder could not read; a NaN or infinite number;
    for poses, a quaternion whose norm is off 1 by more than QUATERNION_TOLERANCE (normalised
    otherwise); a message whose stamp another had before it (a duplicate, or a second message
    with one stamp). Mended (said in a note): zero stamps take the receive time; a stamp clock
    that jumps while the receive times run on follows the receive times; a backward jump of
    both (one clock) moves the later messages on by the jump; stamps out of order are sorted.
    """
    dropped = dict(s.unreadable)
    notes: list[str] = []
    t, recv, values = s.t_ns.astype(np.int64), s.recv_ns.astype(np.int64), np.asarray(s.values, dtype=float)
    texts = s.texts
    keep = np.ones(len(t), bool)
    if values.size:
        finite = np.isfinite(values).all(axis=1)
        _count(dropped, "a NaN or infinite value", ~finite)
        keep &= finite
        if pose:
            norm = np.linalg.norm(values[:, 3:], axis=1)
            off = finite & (np.abs(norm - 1.0) > QUATERNION_TOLERANCE)
            if off.any():
                worst = norm[off][np.argmax(np.abs(norm[off] - 1.0))]
                _count(dropped, f"a quaternion of norm far from 1 (up to {worst:.3g}): not a rotation", off)
            keep &= ~off
    # A long bag's numbers are large: each step copies them only where it changes something.
    if not keep.all():
        t, recv, values = t[keep], recv[keep], values[keep]
        texts = [x for x, k in zip(texts, keep) if k] if texts is not None else None
    zero = t == 0
    if zero.any():
        t = np.where(zero, recv, t)
    t = _mend_clock(s.topic, t, recv, notes)
    if np.any(np.diff(t) < 0):
        order = np.argsort(t, kind="stable")
        late = int(np.count_nonzero(order != np.arange(len(t))))  # the messages that move
        notes.append(f"{s.topic}: {late} message{'s' * (late != 1)} out of stamp order, sorted into place")
        t, values = t[order], values[order]
        texts = [texts[i] for i in order] if texts is not None else None
    repeat = np.r_[False, np.diff(t) == 0]
    if repeat.any():
        same = repeat.copy()
        same[1:] &= (values[1:] == values[:-1]).all(axis=1) if values.size else True
        if texts is not None:
            same[1:] &= np.array([a == b for a, b in zip(texts[1:], texts[:-1])])
        _count(dropped, "a duplicate (the same stamp and values as the one before)", same)
        _count(dropped, "the stamp of the message before it, with other values", repeat & ~same)
        t, values = t[~repeat], values[~repeat]
        texts = [x for x, r in zip(texts, repeat) if not r] if texts is not None else None
    return Cleaned(s.topic, t, values, texts, s.names, len(s), dropped, int(repeat.sum()), notes)


def _count(counts: dict, reason: str, mask) -> None:
    n = int(np.count_nonzero(mask))
    if n:
        counts[reason] = counts.get(reason, 0) + n


def _mend_clock(topic: str, t: np.ndarray, recv: np.ndarray, notes: list) -> np.ndarray:
    """Stamps with their clock jumps taken out (see :func:`clean`), in file order."""
    if len(t) < 2:
        return t
    jump = int(CLOCK_JUMP_S * 1e9)
    ds, dr = np.diff(t), np.diff(recv)
    alone = (np.abs(ds - dr) > jump) & (np.abs(dr) <= jump)  # the stamp clock jumped, the receive clock did not
    back = ds < -jump
    if not alone.any() and not back.any():
        return t
    shift = np.where(alone, dr - ds, 0)
    for k in np.flatnonzero(alone)[:3]:
        notes.append(f"{topic}: its stamps jump by {(ds[k] - dr[k]) / 1e9:+.3f} s after {(t[k] - t[0]) / 1e9:.2f} s "
                     "while the bag's receive times run on: the later stamps follow the receive times")
    if alone.sum() > 3:
        notes.append(f"{topic}: {int(alone.sum()) - 3} more such jumps, mended the same way")
    t = t + np.r_[0, np.cumsum(shift)]
    ds = np.diff(t)
    back = ds < -jump  # both clocks went back together: one clock, which jumped
    if back.any():
        step = int(np.median(ds[ds > 0])) if (ds > 0).any() else 0
        for k in np.flatnonzero(back)[:3]:
            notes.append(f"{topic}: its stamps and the receive times jump back {(step - ds[k]) / 1e9:.3f} s after "
                         f"{(t[k] - t[0]) / 1e9:.2f} s (one clock for both): the later messages are moved on by the "
                         "jump")
        t = t + np.r_[0, np.cumsum(np.where(back, step - ds, 0))]
    return t


def match(t_from: np.ndarray, t_to: np.ndarray, tolerance: float) -> np.ndarray:
    """For each time of t_to, the index of the nearest time of t_from (increasing), −1 where
    it lies further than ``tolerance`` (same units)."""
    if not len(t_from):
        return np.full(len(t_to), -1)
    i = np.clip(np.searchsorted(t_from, t_to), 1, max(len(t_from) - 1, 1)) if len(t_from) > 1 else \
        np.zeros(len(t_to), int)
    if len(t_from) > 1:
        i = np.where(np.abs(t_from[i - 1] - t_to) <= np.abs(t_from[i] - t_to), i - 1, i)
    return np.where(np.abs(t_from[i] - t_to) <= tolerance, i, -1)


def hold(t_from: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """For each time of t_to, the index of the last time of t_from at or before it (the first
    one before t_from starts): an event-like topic's value held until the next one."""
    return np.clip(np.searchsorted(t_from, t_to, side="right") - 1, 0, len(t_from) - 1)


def interpolate_poses(t_from: np.ndarray, rows: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """(n, 4, 4) poses at t_to from a slower pose topic (rows x, y, z, qx, qy, qz, qw at the
    increasing times t_from): positions linear and rotations spherical (slerp) between its
    samples, held before its first and after its last."""
    q = rows[:, 3:] / np.linalg.norm(rows[:, 3:], axis=1, keepdims=True)
    i = np.clip(np.searchsorted(t_from, t_to, side="right") - 1, 0, max(len(t_from) - 2, 0))
    j = np.minimum(i + 1, len(t_from) - 1)
    span = (t_from[j] - t_from[i]).astype(float)
    a = np.clip(np.divide(t_to - t_from[i], span, out=np.zeros(len(t_to)), where=span > 0), 0.0, 1.0)[:, None]
    q0, q1 = q[i], q[j]
    dot = np.sum(q0 * q1, axis=1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)  # the shorter way round
    angle = np.arccos(np.clip(np.abs(dot), 0.0, 1.0))
    sin = np.sin(angle)
    near = sin < 1e-9  # (nearly) the same rotation: linear weights are exact enough
    safe = np.where(near, 1.0, sin)
    w0 = np.where(near, 1.0 - a, np.sin((1.0 - a) * angle) / safe)
    w1 = np.where(near, a, np.sin(a * angle) / safe)
    qt = w0 * q0 + w1 * q1
    T = np.zeros((len(t_to), 4, 4))
    T[:, 3, 3] = 1.0
    T[:, :3, :3] = Rotation.from_quat(qt / np.linalg.norm(qt, axis=1, keepdims=True)).as_matrix()
    T[:, :3, 3] = (1.0 - a) * rows[i, :3] + a * rows[j, :3]
    return T


def gaps(t: np.ndarray, samples: int = GAP_SAMPLES) -> np.ndarray:
    """Indices of the samples that follow a gap: a step longer than ``samples`` median steps."""
    if len(t) < 3:
        return np.zeros(0, int)
    d = np.diff(t)
    return np.flatnonzero(d > samples * np.median(d)) + 1
