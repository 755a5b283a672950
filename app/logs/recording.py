"""The recording types: one arm's poses (:class:`Trajectory`) and a recording of both arms
(:class:`Recording`), with what reading and placing them found."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from app import frames
from app import kinematics as kin

ARMS = ("left", "right")
JIGSAWS_RATE_HZ = 30.0  # JIGSAWS' rate; also what a log without times is taken to be


class LogFormatError(ValueError):
    """A recording that cannot be read; the message says where and why."""


@dataclass
class Trajectory:
    """One arm's tool-point poses: t (n,) [s], positions (n, 3) [m], rotations (n, 3, 3).

    breaks: indices of the samples where a new recording starts (recordings of a folder are
    laid end to end in time): the motion is not continuous across them.
    """

    t: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    breaks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    def __len__(self) -> int:
        return len(self.t)

    def durations(self) -> np.ndarray:
        """(n,) the time each sample stands for [s] (:func:`sample_weights`)."""
        return sample_weights(self.t, self.breaks)

    def digest(self) -> str:
        """SHA-256 (hex) of everything the trajectory holds: what caches of its analyses are keyed
        by (the dashboard's session, app.pattern_cache), content and never a file name."""
        h = hashlib.sha256()
        for a in (self.t, self.positions, self.rotations, self.breaks):
            a = np.ascontiguousarray(a)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        return h.hexdigest()


def sample_weights(t, breaks=()) -> np.ndarray:
    """Time each sample of times t (n,) [s] stands for: half of each neighbouring interval [s].
    Across a break (the index of a sample that starts a new stretch: a new recording, or the
    end of a gap in one) the interval counts as the median one: a gap's length is no sample's."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return np.ones(len(t))
    d = np.diff(t)
    breaks = np.asarray(breaks, dtype=int)
    if len(breaks):
        d[breaks - 1] = np.median(d)
    return np.concatenate([[d[0] / 2], (d[:-1] + d[1:]) / 2, [d[-1] / 2]])


#: Tool-point conventions: how far along the tool z axis [m] the logged point lies beyond the
#: dVRK ``measured_cp`` point, which is on the wrist-yaw axis and is what baseplace models
#: (LARGE_NEEDLE_DRIVER_400006: its tooltip offset is a pure rotation). AMBF-based
#: simulators and some planners log the jaw tip instead, 10.2 mm further along tool z.
TOOL_POINTS = {"dvrk": 0.0, "jaw-tip": kin.JAW_LENGTH}
MIN_EXTENT_M = 0.005  # a recording smaller than this (after units) is not in those units


@dataclass
class Recording:
    """Poses of one or more log files, per arm, in the frame that ``frame`` names.

    ``read`` gives the log's own frame (``frame == "log"``); ``place`` (and ``load``) the
    world frame, with ``transform`` (4 × 4, log → world) as applied and ``transform_note``
    saying how it was chosen. ``notes`` are facts about the reading (e.g. times assumed);
    ``warnings`` plausibility problems (:func:`app.checks.recording_warnings`).
    """

    arms: dict[str, Trajectory]
    source: str
    format: str
    transform: np.ndarray  # (4, 4) log frame → world, as applied
    transform_note: str
    rows_read: int
    rows_dropped: int = 0
    drop_reasons: dict[str, int] = field(default_factory=dict)
    frame: str = "log"  # log, world, camera, auto, custom, transform, or "frame of <source>"
    marked_world: bool = False  # every file starts with '# frame: world'
    estimate: frames.FrameEstimate | None = None
    tool_point: str | float = "dvrk"
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    # Where the recording says each arm's remote centre was (ROS bags): arm → (n, 4, 4)
    # T_frame_rcm per sample, in this recording's frame; world up in the log frame where the
    # recording fixes it, and what fixed it ("setup joints", "local poses", "joint values").
    rcm: dict = field(default_factory=dict)
    up_log: np.ndarray | None = None
    frame_source: str = ""
    # Where the recording says which instrument each arm held (a bag's tool_type): arm →
    # [(from t [s], name)] in time order; and a bag's samples per arm: arm → (kept, of).
    instruments: dict = field(default_factory=dict)
    samples: dict = field(default_factory=dict)
    # The arm and instrument a bag says each arm had (app.logs.instruments.choose): arm →
    # app.arm_model.ArmModel; empty for the CSV formats, which do not say.
    models: dict = field(default_factory=dict)

    @property
    def placements(self) -> dict:
        """The recorded set-up in the world frame (a placed recording): arm → {x, y [m],
        theta_deg, height_m, tilt_deg, R_tilt}, the median of its RCM over the recording. Θ is the
        RCM x axis's heading; tilt the angle of its z axis from world up (0 for the paper's upright
        base, ``T_world_base = Trans(X, Y, height) · Rz(Θ)``); R_tilt (3 × 3 rows) the rest of its
        rotation, ``T_world_rcm = Trans · Rz(Θ) · R_tilt``."""
        if self.frame == "log":
            raise ValueError(f"{self.source}: place the recording first (the placements are in the world frame)")
        out = {}
        for arm, T in self.rcm.items():
            p = np.median(T[:, :3, 3], axis=0)
            x = np.median(T[:, :3, 0], axis=0)
            z = np.median(T[:, :3, 2], axis=0)
            theta = float(np.arctan2(x[1], x[0]))
            # R_tilt = Rz(−Θ) · R_world_rcm, from the median axes made orthonormal (z kept):
            # T_world_rcm = Trans · Rz(Θ) · R_tilt, as app.settings.Settings.base_tilt holds it.
            zn = z / np.linalg.norm(z)
            xn = x - (x @ zn) * zn
            xn /= np.linalg.norm(xn)
            c, s = np.cos(theta), np.sin(theta)
            R_world_rcm = np.column_stack([xn, np.cross(zn, xn), zn])
            R_tilt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_world_rcm
            R_tilt[1, 0] = 0.0  # the heading is Θ's: rounding only
            out[arm] = {"x": float(p[0]), "y": float(p[1]), "theta_deg": float(np.degrees(theta)),
                        "height_m": float(p[2]),
                        "tilt_deg": float(np.degrees(np.arccos(np.clip(zn[2], -1.0, 1.0)))),
                        "R_tilt": np.round(R_tilt, 12).tolist()}
        return out

    def arm(self, name: str) -> Trajectory:
        if name not in ARMS:
            raise ValueError(f"arm must be one of {ARMS}, got {name!r}")
        if name not in self.arms:
            have = ", ".join(self.arms) or "none"
            raise ValueError(f"{self.source} has no {name} arm (it has: {have})")
        return self.arms[name]

    def summary(self) -> str:
        arms = ", ".join(f"{k}: {len(v)} poses" for k, v in self.arms.items())
        dropped = ""
        if self.rows_dropped:
            why = ", ".join(f"{n} {r}" for r, n in self.drop_reasons.items())
            dropped = f"; dropped {self.rows_dropped} rows ({why})"
        notes = "".join(f"; {n}" for n in self.notes)
        return (f"{self.source} [{self.format}]: {self.rows_read} rows read, {arms}{dropped}{notes}; "
                f"frame: {self.transform_note}")

    def frame_info(self) -> dict:
        """What result.json records of the frame: enough to see and redo what was done."""
        info = {"source": self.source, "frame": self.frame, "note": self.transform_note,
                "T_world_log": np.round(self.transform, 9).tolist(), "tool_point": self.tool_point,
                "estimate": self.estimate.to_dict() if self.estimate is not None else None}
        if self.rcm and self.frame != "log":
            info["recorded_placement"] = self.placements
        if self.samples:  # a bag's: what was kept of each arm, and what was dropped why
            info["samples"] = {arm: {"kept": kept, "of": of} for arm, (kept, of) in self.samples.items()}
        if self.drop_reasons:
            info["dropped"] = dict(self.drop_reasons)
        return info


def tool_point_offset(tool_point) -> float:
    """The offset [m] along tool z of a tool-point convention (see ``TOOL_POINTS``)."""
    if isinstance(tool_point, str):
        if tool_point not in TOOL_POINTS:
            raise LogFormatError(f"tool_point must be one of {', '.join(TOOL_POINTS)} or an offset in metres, "
                                 f"got {tool_point!r}")
        return TOOL_POINTS[tool_point]
    if isinstance(tool_point, bool) or not isinstance(tool_point, (int, float)) or not abs(tool_point) <= 0.05:
        raise LogFormatError(f"tool_point offset must be a number of metres within ±0.05, got {tool_point!r}")
    return float(tool_point)


def concatenate(trajectories) -> Trajectory:
    """Trajectories laid end to end in time (t stays increasing, one sample interval between
    them), with a break where each one starts."""
    ts, offset = [], 0.0
    for tr in trajectories:
        t = np.asarray(tr.t, dtype=float)
        if len(t) == 0:
            ts.append(t)
            continue
        shifted = t - t[0] + offset
        ts.append(shifted)
        offset = shifted[-1] + (np.median(np.diff(t)) if len(t) > 1 else 1 / JIGSAWS_RATE_HZ)
    lengths = [len(tr.t) for tr in trajectories]
    starts = np.cumsum([0] + lengths[:-1])
    inner = [np.asarray(tr.breaks, dtype=int) + s for tr, s in zip(trajectories, starts)]
    breaks = np.unique(np.concatenate([*inner, starts[1:]]).astype(int))
    return Trajectory(t=np.concatenate(ts) if ts else np.zeros(0),
                      positions=np.concatenate([tr.positions for tr in trajectories]),
                      rotations=np.concatenate([tr.rotations for tr in trajectories]),
                      breaks=breaks[(breaks > 0) & (breaks < sum(lengths))])
