"""Helpers shared by several test modules (fixtures live in conftest.py)."""

import socket

import numpy as np
from scipy.spatial.transform import Rotation

from app import kinematics as kin
from app import logs
from app.arm_model import ArmModel

CLASSIC = ArmModel.classic()


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def T_world_base(x, y, theta, z):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", theta).as_matrix()
    T[:3, 3] = [x, y, z]
    return T


def scoring_scene(n_poses=120, n_bases=60, seed=0):
    """Poses reachable from a nominal base; bases scattered around it: (bases (M, 3), positions (N, 3),
    rotations (N, 3, 3), visited (N,)) for the scorers."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(CLASSIC.q_min, CLASSIC.q_max, size=(n_poses, 6))
    q[:, 2] = rng.uniform(0.07, 0.2, n_poses)
    T_world = T_world_base(0.05, -0.02, 0.3, 0.15) @ kin.fk(q)
    bases = np.column_stack([
        0.05 + rng.uniform(-0.08, 0.08, n_bases),
        -0.02 + rng.uniform(-0.08, 0.08, n_bases),
        0.3 + rng.uniform(-0.6, 0.6, n_bases),
    ])
    visited = rng.random(n_poses) < 0.6
    return bases, T_world[:, :3, 3], T_world[:, :3, :3], visited


def camera_pose(tilt_deg: float, yaw_deg: float) -> np.ndarray:
    """R_camera_world of an endoscope looking down into the scene, tilted from the vertical."""
    R_world_camera = (Rotation.from_euler("z", yaw_deg, degrees=True)
                      * Rotation.from_euler("x", 180.0 - tilt_deg, degrees=True)).as_matrix()
    return R_world_camera.T


def in_camera_frame(rec: logs.Recording, R_cam_world, offset=(0.02, -0.05, 0.3)) -> dict:
    return {arm: logs.Trajectory(t.t, t.positions @ R_cam_world.T + np.asarray(offset), R_cam_world @ t.rotations)
            for arm, t in rec.arms.items()}
