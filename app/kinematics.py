"""Kinematics of a dVRK PSM with a standard-wrist instrument (app.arm_model.ArmModel).

Pure functions of numpy arrays, batched over a leading axis n, float64, SI units
(metres, radians); each takes the arm's model (default: the Classic PSM with the Classic
large needle driver 400006). Frames: modified DH (Craig),
``T_i = Rx(alpha_i) · Tx(a_i) · Rz(theta_i) · Tz(d_i)``, with the base frame's
origin at the remote centre of motion (RCM).

Joint order: outer yaw, outer pitch, insertion, roll, wrist pitch, wrist yaw.
"""

from __future__ import annotations

import numpy as np

from app import arm_model
from app.arm_model import ArmModel

JOINT_NAMES = (
    "outer_yaw",
    "outer_pitch",
    "outer_insertion",
    "outer_roll",
    "outer_wrist_pitch",
    "outer_wrist_yaw",
)
JAW_LENGTH = 0.0102  # m, tool point to jaw tip (drawn; the dVRK files do not give it)
#: Default minimum distance from the RCM to the end of the shaft [m] (dVRK controller).
DEFAULT_MIN_SHAFT_DISTANCE = 0.045


def _model(model: ArmModel | None) -> ArmModel:
    return arm_model.default() if model is None else model


def _as_batch(x: np.ndarray, tail: tuple[int, ...], name: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.shape == tail:
        x = x[None]
    if x.ndim != len(tail) + 1 or x.shape[1:] != tail:
        raise ValueError(f"{name} must have shape (n, {', '.join(map(str, tail))}), got {x.shape}")
    return x


def dh_transforms(q: np.ndarray, model: ArmModel | None = None) -> np.ndarray:
    """Per-joint modified-DH transforms ``T_{i-1,i}`` of the model's rows.

    q: (n, 6) joint values. Returns (n, 6, 4, 4).
    """
    m = _model(model)
    q = _as_batch(q, (6,), "q")
    theta = np.where(m.prismatic, 0.0, q) + m.theta0
    d = np.where(m.prismatic, q, 0.0) + m.d0
    ca, sa = np.cos(m.alpha), np.sin(m.alpha)
    ct, st = np.cos(theta), np.sin(theta)
    T = np.zeros(q.shape + (4, 4))
    # Rx(alpha) Tx(a) Rz(theta) Tz(d), multiplied out.
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st
    T[..., 0, 3] = m.a
    T[..., 1, 0] = ca * st
    T[..., 1, 1] = ca * ct
    T[..., 1, 2] = -sa
    T[..., 1, 3] = -sa * d
    T[..., 2, 0] = sa * st
    T[..., 2, 1] = sa * ct
    T[..., 2, 2] = ca
    T[..., 2, 3] = ca * d
    T[..., 3, 3] = 1.0
    return T


def fk_frames(q: np.ndarray, model: ArmModel | None = None) -> np.ndarray:
    """Base-frame poses of DH frames 1…6 and of the tool point.

    q: (n, 6). Returns (n, 7, 4, 4): ``T_base_i`` for i = 1…6, then ``T_base_tool``.
    """
    m = _model(model)
    T_local = dh_transforms(q, m)
    n = T_local.shape[0]
    frames = np.empty((n, 7, 4, 4))
    T = np.broadcast_to(np.eye(4), (n, 4, 4))
    for i in range(6):
        T = T @ T_local[:, i]
        frames[:, i] = T
    frames[:, 6] = frames[:, 5]
    frames[:, 6, :3, :3] = frames[:, 5, :3, :3] @ m.R6_tool
    return frames


def fk(q: np.ndarray, model: ArmModel | None = None) -> np.ndarray:
    """Tool-point poses ``T_base_tool`` (n, 4, 4) for joint values q (n, 6)."""
    return fk_frames(q, model)[:, 6]


def jacobian(q: np.ndarray, model: ArmModel | None = None) -> np.ndarray:
    """Geometric Jacobian of the tool point, (n, 6, 6).

    Rows are [v; ω] in base coordinates; v in m/s per unit joint rate
    (m/rad for revolute joints, m/m for the insertion).
    """
    m = _model(model)
    frames = fk_frames(q, m)
    p_tool = frames[:, 6, :3, 3]
    z = frames[:, :6, :3, 2]  # joint axes, (n, 6, 3)
    o = frames[:, :6, :3, 3]
    J = np.empty((frames.shape[0], 6, 6))
    lin = np.cross(z, p_tool[:, None, :] - o)
    J[:, :3, :] = np.where(m.prismatic[None, :, None], z, lin).transpose(0, 2, 1)
    J[:, 3:, :] = np.where(m.prismatic[None, :, None], 0.0, z).transpose(0, 2, 1)
    return J


def ik(
    T_base_tool: np.ndarray,
    min_shaft_distance: float = DEFAULT_MIN_SHAFT_DISTANCE,
    model: ArmModel | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form inverse kinematics of the tool point.

    T_base_tool: (n, 4, 4) tool-point poses in the base frame.
    min_shaft_distance: smallest allowed distance [m] from the RCM to the
    wrist-pitch point (the end of the shaft).

    Returns ``(q, ok)``: q (n, 6) joint values and ok (n,) bool. ``ok`` is False
    when the pose has no solution, the wrist is nearer the RCM than
    ``min_shaft_distance`` or any joint leaves the model's limits; q is then still
    finite (zeros where undefined) and never clipped. The roll is returned in
    (-π, π], the in-limit value nearest the middle of its range.
    """
    m = _model(model)
    L = m.wrist_length
    T = _as_batch(T_base_tool, (4, 4), "T_base_tool")
    p = T[:, :3, 3]
    x_tool = T[:, :3, 0]
    # The wrist-yaw axis is the tool x axis; the wrist-pitch point lies in the
    # plane normal to it, along the projection of the tool point (the RCM is the origin).
    proj = p - np.sum(p * x_tool, axis=1, keepdims=True) * x_tool
    proj_norm = np.linalg.norm(proj, axis=1)
    solvable = proj_norm > L
    x5 = proj / np.where(solvable, proj_norm, 1.0)[:, None]
    p_wrist = p - L * x5
    r = np.linalg.norm(p_wrist, axis=1)
    solvable &= r > 0.0
    z3 = p_wrist / np.where(r > 0.0, r, 1.0)[:, None]

    q = np.zeros((T.shape[0], 6))
    q[:, 0] = np.arctan2(z3[:, 0], -z3[:, 2])
    q[:, 1] = -np.arctan2(z3[:, 1], np.hypot(z3[:, 0], z3[:, 2]))
    q[:, 2] = r + m.shaft_offset
    c1, s1 = np.cos(q[:, 0]), np.sin(q[:, 0])
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    R_03 = np.zeros((T.shape[0], 3, 3))
    R_03[:, 0] = np.stack([-s1 * s2, -c1, s1 * c2], axis=1)
    R_03[:, 1] = np.stack([-c2, np.zeros_like(c2), -s2], axis=1)
    R_03[:, 2] = np.stack([c1 * s2, -s1, -c1 * c2], axis=1)
    R_3tool = R_03.transpose(0, 2, 1) @ T[:, :3, :3]
    # First column of R_3tool = (-c4 c5, -s4 c5, s5); last row = (s5, -s6 c5, c6 c5).
    q[:, 3] = np.arctan2(-R_3tool[:, 1, 0], -R_3tool[:, 0, 0])
    q[:, 4] = np.arctan2(R_3tool[:, 2, 0], np.hypot(R_3tool[:, 0, 0], R_3tool[:, 1, 0]))
    q[:, 5] = np.arctan2(-R_3tool[:, 2, 1], R_3tool[:, 2, 2])
    q[~solvable] = 0.0
    ok = solvable & (r >= min_shaft_distance) & np.all((q >= m.q_min) & (q <= m.q_max), axis=1)
    return q, ok


def joint_margin(q: np.ndarray, weights: np.ndarray | None = None, model: ArmModel | None = None) -> np.ndarray:
    """Joint-margin score (n,) in [0, 1]: weighted mean of 1 - |q - q_mid| / half-range of the
    model's limits."""
    m = _model(model)
    q = _as_batch(q, (6,), "q")
    margin = 1.0 - np.abs(q - m.q_mid) / m.q_half_range
    w = np.full(6, 1.0 / 6.0) if weights is None else np.asarray(weights) / np.sum(weights)
    return margin @ w
