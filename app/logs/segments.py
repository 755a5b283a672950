"""One recording as segments, one per set-up (:func:`split`): where the set-up joints moved an
arm's remote centre, or an arm's instrument changed (a bag's ``tool_type``), the recording is
cut, so that each segment has one recorded set-up and one instrument per arm.

A set-up ends when an arm's remote centre leaves it by more than RCM_MOVED_M or
RCM_MOVED_DEG; the next one starts when that centre has been still
again (within STILL_M and STILL_DEG) for SETTLE_S. The samples in between, while the arm was
being moved, belong to no set-up: they are left out of every segment and counted.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from app.logs import instruments as logs_instruments
from app.logs.recording import Recording, Trajectory

#: The RCM moving more than this from where a set-up started: the set-up joints moved.
RCM_MOVED_M = 0.005
RCM_MOVED_DEG = 2.0
STILL_M = 0.001
STILL_DEG = 0.5
SETTLE_S = 0.5
MIN_SAMPLES = 10  # a segment with fewer samples of every arm is no set-up worth scoring


def _angle_deg(z: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(z @ ref, -1.0, 1.0)))


def setups(t: np.ndarray, T_rcm: np.ndarray) -> list[tuple[int, int]]:
    """The set-ups of one arm: [(first sample, end sample)] with the samples while the arm was
    moved between them left out."""
    p, z = T_rcm[:, :3, 3], T_rcm[:, :3, 2]
    out, i, n = [], 0, len(t)
    while i < n:
        moved = (np.linalg.norm(p[i:] - p[i], axis=1) > RCM_MOVED_M) | (_angle_deg(z[i:], z[i]) > RCM_MOVED_DEG)
        if not moved.any():
            out.append((i, n))
            break
        j = i + int(np.argmax(moved))
        out.append((i, max(_still_until(t, p, z, i, j), i + 1)))
        i = _settled(t, p, z, j)
    return out


def _off(p, z, window: slice, k: int) -> np.ndarray:
    """Which samples of the window lie further than STILL_M / STILL_DEG from sample k's RCM."""
    return (np.linalg.norm(p[window] - p[k], axis=1) > STILL_M) | (_angle_deg(z[window], z[k]) > STILL_DEG)


def _settled(t, p, z, k: int) -> int:
    """The first sample from k on where the remote centre stays still for SETTLE_S after it
    (len(t) if it never does)."""
    n = len(t)
    while k < n:
        end = int(np.searchsorted(t, t[k] + SETTLE_S, side="right"))
        if end >= n and t[-1] - t[k] < SETTLE_S:
            return n
        off = _off(p, z, slice(k, end), k)
        if not off.any():
            return k
        k += max(1, int(np.argmax(off)))
    return n


def _still_until(t, p, z, start: int, j: int) -> int:
    """Where the set-up that left its place at sample j ended: one past the last sample before
    j whose remote centre had been still for SETTLE_S before it (or since start)."""
    k = j - 1
    while k > start:
        begin = max(int(np.searchsorted(t, t[k] - SETTLE_S, side="left")), start)
        off = _off(p, z, slice(begin, k + 1), k)
        if not off.any():
            return k + 1
        k = begin + int(np.flatnonzero(off)[-1]) - 1  # before the last sample that was elsewhere
    return start + 1


def split(rec: Recording) -> list[Recording]:
    """The recording's segments, one per set-up and instrument (see the module); the recording
    itself (as the only one) when it has one set-up. Each keeps the recording's frame and its
    times; its source names the segment, and a note says what was left out."""
    cuts, moving = set(), {}
    for arm, T in rec.rcm.items():
        t = rec.arms[arm].t
        spans = setups(t, T)
        cuts.update(float(t[a]) for a, _ in spans[1:])
        moving[arm] = [(float(t[b - 1]), float(t[a])) for (_, b), (a, _) in zip(spans[:-1], spans[1:])]
    for changes in rec.instruments.values():
        cuts.update(t0 for t0, _ in changes[1:])
    if not cuts:
        return [rec]
    edges = [-np.inf, *sorted(cuts), np.inf]
    pieces, skipped = [], 0
    for a, b in zip(edges[:-1], edges[1:]):
        arms, rcm, keep_of = {}, {}, {}
        for arm, traj in rec.arms.items():
            keep = (traj.t >= a) & (traj.t < b)
            for lo, hi in moving.get(arm, ()):
                keep &= ~((traj.t > lo) & (traj.t < hi))
            keep_of[arm] = keep
            if keep.any():
                arms[arm] = _part(traj, keep)
                if arm in rec.rcm:
                    rcm[arm] = rec.rcm[arm][keep]
        if not arms or min(len(v) for v in arms.values()) < MIN_SAMPLES:
            skipped += sum(int(k.sum()) for k in keep_of.values())
            continue
        pieces.append((arms, rcm))
    left_out = sum(len(traj) for traj in rec.arms.values()) - sum(len(v) for arms, _ in pieces for v in arms.values())
    out = []
    for k, (arms, rcm) in enumerate(pieces):
        t0 = min(float(v.t[0]) for v in arms.values())
        t1 = max(float(v.t[-1]) for v in arms.values())
        instruments = {arm: _instruments_in(rec.instruments[arm], t0, t1) for arm in rec.instruments if arm in arms}
        note = (f"set-up {k + 1} of {len(pieces)} of {rec.source}, {t0:.1f}–{t1:.1f} s"
                + (f"; {left_out} samples of the recording (while the set-up joints moved, or in pieces of fewer "
                   f"than {MIN_SAMPLES} samples) are in no segment" if left_out else ""))
        warnings = [w for w in rec.warnings if not any(  # what the split settles, said again per segment below
            w.startswith(f"{arm} arm: {what}") for arm in rec.arms
            for what in ("its remote centre moves", "the instrument changes"))]
        models, notes = dict(rec.models), list(rec.notes) + [note]
        for arm, tools in instruments.items():
            warnings += logs_instruments.lines(arm, tools)[1]
            if arm in models:
                models[arm], said = logs_instruments.for_segment(arm, tools, models[arm])
                notes += said
        out.append(replace(rec, arms=arms, rcm=rcm, instruments=instruments, source=f"{rec.source} [set-up {k + 1}]",
                           notes=notes, warnings=warnings, models=models,
                           samples={arm: (len(v), len(v)) for arm, v in arms.items()}))
    return out


def _part(traj: Trajectory, keep: np.ndarray) -> Trajectory:
    """The samples of a trajectory where keep is True, its breaks (and the cuts) kept."""
    idx = np.flatnonzero(keep)
    cut = np.flatnonzero(np.diff(idx) > 1) + 1  # samples left out between: the motion breaks there
    inner = np.searchsorted(idx, traj.breaks)
    inner = inner[(inner > 0) & (inner < len(idx)) & np.isin(traj.breaks, idx)]
    return Trajectory(traj.t[idx], traj.positions[idx], traj.rotations[idx],
                      np.unique(np.concatenate([cut, inner]).astype(int)))


def _instruments_in(changes: list, t0: float, t1: float) -> list:
    """The instrument changes [(from t, name)] that apply within [t0, t1]."""
    out = []
    for i, (c0, name) in enumerate(changes):
        until = changes[i + 1][0] if i + 1 < len(changes) else np.inf
        if c0 <= t1 and until > t0:
            out.append((max(c0, t0), name))
    return out
