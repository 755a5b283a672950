"""Recording frames: the rigid transform that takes a log's poses into the world frame.

The world frame W (README: "Your own recordings"): z up; the PSM tools enter the patient from above, so their
approach axes (tool z, from the port towards the jaws) point down; the left arm enters from
+y. Researchers' logs come in their own frame, dVRK and JIGSAWS exports usually in the
endoscope (camera) frame, where z looks into the scene. The frame of a recording is one of:

- ``"world"``: the log is in W already (files marked ``# frame: world``); nothing moves.
- ``"camera"``: the endoscope convention: world up = −z_camera; the yaw about it is chosen
  so the arm labelled left enters from +y (from the side its shafts come from).
- ``"auto"``: up and yaw both estimated from the approach axes (:func:`estimate`): up is
  minus the mean approach axis of the arms, the left/right axis the direction from which
  each arm's shafts come. The estimate reports its spread; when it is ambiguous the log's
  own orientation is kept and :attr:`FrameEstimate.reasons` says why.
- ``"exact"``: from what a ROS bag records (app.logs.rosbag): up is the arms' remote-centre
  z axis (or the patient cart's up, with set-up joints), the left/right axis the direction
  from the right port to the left one (:func:`exact`). Nothing is estimated.
- custom: rotations about named world axes (``"x=-90,z=90"``, :func:`parse_rotations`), or
  a 4 × 4 matrix (:func:`read_transform`).

Except for ``"world"`` and a given 4 × 4 matrix, the data centre (mean position) is then
translated onto the world origin. Pure functions of arrays: ``arms`` maps ``"left"`` /
``"right"`` to objects with ``positions`` (n, 3) [m] and ``rotations`` (n, 3, 3).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.files import read_json

FRAMES = ("world", "camera", "auto", "exact")
#: The approach axes of a recording spread over more than this around their mean [deg]:
#: "tools come from above" says nothing reliable about up.
MAX_APPROACH_SPREAD_DEG = 60.0
#: The two arms' shafts come from horizontal directions closer than this [deg]: left and
#: right cannot be told apart. With one arm: its shafts are nearly vertical.
MIN_SIDE_SEPARATION_DEG = 10.0
_AXES = {"x": 0, "y": 1, "z": 2}


class FrameError(ValueError):
    """A frame option that cannot be used; the message says which and why."""


def rotation_about(axis: str, angle_deg: float) -> np.ndarray:
    """(3, 3) rotation about a named axis (``"x"``, ``"y"``, ``"z"``) by an angle [deg]."""
    i = _AXES[axis]
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    j, k = (i + 1) % 3, (i + 2) % 3
    R = np.eye(3)
    R[j, j], R[j, k], R[k, j], R[k, k] = c, -s, s, c
    return R


def parse_rotations(spec: str) -> np.ndarray:
    """``"x=-90,z=90"`` → (3, 3) R_world_log: the rotations applied in the order written,
    each about the fixed world axis named (so ``x=-90,z=90`` is Rz(90°) · Rx(−90°))."""
    if not isinstance(spec, str) or not spec.strip():
        raise FrameError("rotation spec must be like 'x=-90,z=90' (axis=degrees, comma-separated)")
    R = np.eye(3)
    for item in spec.split(","):
        m = re.fullmatch(r"\s*([xyzXYZ])\s*=\s*([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\s*", item)
        if m is None:
            raise FrameError(f"rotation spec {spec!r}: {item.strip()!r} is not axis=degrees with axis x, y or z")
        R = rotation_about(m.group(1).lower(), float(m.group(2))) @ R
    return R


def _finite_matrix(M, n: int, where: str) -> np.ndarray:
    try:
        M = np.asarray(M, dtype=float)
    except (TypeError, ValueError):
        raise FrameError(f"{where}: must be a {n}x{n} matrix of numbers") from None
    if M.shape != (n, n) or not np.all(np.isfinite(M)):
        raise FrameError(f"{where}: must be a finite {n}x{n} matrix, got shape {M.shape}")
    return M


def _proper(R) -> bool:
    return bool(np.abs(R.T @ R - np.eye(3)).max() <= 1e-6 and np.linalg.det(R) > 0)


def check_rotation(R, where: str = "rotation") -> np.ndarray:
    """A finite (3, 3) proper rotation (orthonormal to 1e-6, det +1) as float64, or FrameError."""
    R = _finite_matrix(R, 3, where)
    if not _proper(R):
        raise FrameError(f"{where}: not a rotation (|RᵀR − I| = {np.abs(R.T @ R - np.eye(3)).max():.1e}, "
                         f"det {np.linalg.det(R):+.3f})")
    return R


def check_rigid(T, where: str = "transform") -> np.ndarray:
    """A finite (4, 4) rigid transform (proper rotation + translation) as float64, or FrameError."""
    T = _finite_matrix(T, 4, where)
    if not _proper(T[:3, :3]) or np.abs(T[3] - [0, 0, 0, 1]).max() > 0:
        raise FrameError(f"{where}: not a rigid transform (an orthonormal rotation with det +1, a translation, "
                         "and a last row 0 0 0 1)")
    return T


def read_transform(path) -> np.ndarray:
    """A 4 × 4 log → world transform from a JSON file: a bare 4 × 4 list, or an object with
    ``"T_world_log"`` (or ``"matrix"``) holding one. Translations in metres."""
    path = Path(path)
    try:
        data = read_json(path, "the transform")
    except ValueError as exc:
        raise FrameError(str(exc)) from None
    if isinstance(data, dict):
        key = next((k for k in ("T_world_log", "matrix") if k in data), None)
        if key is None:
            raise FrameError(f"{path}: expected a 4x4 list, or an object with 'T_world_log' or 'matrix'")
        data = data[key]
    return check_rigid(data, str(path))


@dataclass(frozen=True)
class Approach:
    """Statistics of one arm's approach axes (tool z) in some frame."""

    mean: np.ndarray  # (3,) unit mean direction
    resultant: float  # length of the mean of the unit axes: 1 = all parallel, 0 = spread evenly
    n: int

    @property
    def spread_deg(self) -> float:
        return float(np.degrees(np.arccos(np.clip(self.resultant, -1.0, 1.0))))


def approach(arms) -> dict[str, Approach]:
    """Per arm: the mean approach axis (tool z) and its spread."""
    out = {}
    for name, traj in arms.items():
        z = np.asarray(traj.rotations)[:, :, 2]
        m = z.mean(axis=0)
        r = float(np.linalg.norm(m))
        out[name] = Approach(m / r if r > 0 else np.array([0.0, 0.0, -1.0]), r, len(z))
    return out


def side_axis(stats: dict[str, Approach], up: np.ndarray) -> tuple[np.ndarray | None, float]:
    """The world y axis (towards the left arm's side) from where each arm's shafts come, and
    how far apart the arms' shafts lean along it [deg]. Shafts run from the port to the jaws,
    so their horizontal part points away from the side the arm enters from: the left arm's
    towards −y. The tool tips may cross; the shafts' sides do not."""
    def horizontal(v):
        return v - (v @ up) * up

    if "left" in stats and "right" in stats:
        d = horizontal(stats["right"].mean) - horizontal(stats["left"].mean)
    elif "left" in stats:
        d = -horizontal(stats["left"].mean)
    else:
        d = horizontal(stats["right"].mean)
    size = float(np.linalg.norm(d))
    return (d / size if size > 0 else None), float(np.degrees(np.arcsin(min(1.0, size))))


@dataclass(frozen=True)
class FrameEstimate:
    """An estimated rotation R_world_log and how far to trust it."""

    R_world_log: np.ndarray  # (3, 3)
    up_log: np.ndarray  # (3,) world up in log coordinates
    spread_deg: float  # spread of the approach axes around their mean (all arms)
    side_deg: float  # how far apart the arms' shaft sides are
    reasons: tuple[str, ...] = field(default=())  # why it is ambiguous; empty when it is not

    @property
    def ambiguous(self) -> bool:
        return bool(self.reasons)

    def note(self) -> str:
        if self.ambiguous:
            return "frame estimate ambiguous (" + "; ".join(self.reasons) + "): the log's orientation is kept"
        return (
            f"estimated from the tool approach axes: world up = log ({', '.join(f'{v:+.3f}' for v in self.up_log)}), "
            f"approach spread {self.spread_deg:.0f}°, shaft sides {self.side_deg:.0f}° apart"
        )

    def to_dict(self) -> dict:
        return {"R_world_log": np.round(self.R_world_log, 9).tolist(), "up_log": np.round(self.up_log, 9).tolist(),
                "spread_deg": round(self.spread_deg, 3), "side_deg": round(self.side_deg, 3),
                "ambiguous": self.ambiguous, "reasons": list(self.reasons)}


def _frame_from(up: np.ndarray, y: np.ndarray) -> np.ndarray:
    """R_world_log whose rows are the world axes in log coordinates: z = up, y ⊥ up."""
    y = y - (y @ up) * up
    y /= np.linalg.norm(y)
    return np.stack([np.cross(y, up), y, up])


def estimate(arms, up_log=None) -> FrameEstimate:
    """Estimate R_world_log from the approach axes (``up_log`` given: only the yaw).

    Up is minus the mean of the arms' mean approach axes (each arm weighs the same); the
    left/right axis comes from :func:`side_axis`. Rotation-equivariant: rotating the log
    rotates the estimate with it, so any camera pose gives the same world frame.
    """
    stats = approach(arms)
    if not stats:
        raise FrameError("no arm to estimate the frame from")
    pooled = np.concatenate([np.asarray(t.rotations)[:, :, 2] for t in arms.values()])
    spread = float(np.degrees(np.arccos(np.clip(np.linalg.norm(pooled.mean(axis=0)), -1.0, 1.0))))
    reasons = []
    if up_log is None:
        down = sum(s.mean for s in stats.values())
        if np.linalg.norm(down) < 1e-9:
            down = np.array([0.0, 0.0, -1.0])
            reasons.append("the arms' approach axes cancel out")
        up = -down / np.linalg.norm(down)
        if spread > MAX_APPROACH_SPREAD_DEG:
            reasons.append(f"the approach axes spread {spread:.0f}° around their mean (more than "
                           f"{MAX_APPROACH_SPREAD_DEG:.0f}°): no clear 'tools come from above'")
    else:
        up = np.asarray(up_log, dtype=float) / np.linalg.norm(up_log)
    y, side = side_axis(stats, up)
    if y is None or side < MIN_SIDE_SEPARATION_DEG:
        what = "the two arms' shafts come from" if len(stats) == 2 else "the arm's shafts come from"
        reasons.append(f"{what} horizontal sides only {side:.0f}° apart (less than {MIN_SIDE_SEPARATION_DEG:.0f}°): "
                       "left and right are not clear")
        helper = np.array([0.0, 1.0, 0.0]) if abs(up[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
        y = helper
    return FrameEstimate(_frame_from(up, y), up, spread, side, tuple(reasons))


def exact(up_log: np.ndarray, ports_log: dict, arms) -> np.ndarray:
    """R_world_log from a known up (3,) and the ports (arm → RCM position (3,), log frame): y
    runs from the right port to the left one; with one arm, the yaw comes from its shafts'
    side (:func:`side_axis`). Raises FrameError when the ports are one above the other."""
    up = np.asarray(up_log, dtype=float) / np.linalg.norm(up_log)
    if "left" in ports_log and "right" in ports_log:
        y = np.asarray(ports_log["left"]) - np.asarray(ports_log["right"])
        y = y - (y @ up) * up
        if np.linalg.norm(y) < 1e-3:
            raise FrameError("the two ports lie one above the other: left and right are not clear")
    else:
        y, side = side_axis(approach(arms), up)
        if y is None or side < MIN_SIDE_SEPARATION_DEG:
            raise FrameError(f"one arm whose shafts come from a side only {side:.0f}° from vertical: its side, "
                             "hence the yaw, is not clear")
    return _frame_from(up, y)


def camera(arms) -> FrameEstimate:
    """The endoscope convention: up = −z_camera, the yaw from the arms' shaft sides."""
    return estimate(arms, up_log=np.array([0.0, 0.0, -1.0]))


def centred(R: np.ndarray, arms) -> np.ndarray:
    """4 × 4 log → world transform: rotation R about the data centre, which lands on the origin."""
    centre = np.concatenate([np.asarray(t.positions) for t in arms.values()]).mean(axis=0)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ centre
    return T
