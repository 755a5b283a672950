"""Synthetic operators: plausible, distinct PSM tool trajectories (README: "Results on the sample operators").

No real surgeon recording with a usable licence ships with baseplace, so the sample logs
come from this simulator. An :class:`Operator` has habits the paper reports surgeons
differing in: a preferred working region, a dominant hand, wrist orientation habits
(grasp and needle-handling styles), speed and tremor. Each task (pick and place, peg on
board, needle threading) places targets by a seeded layout; the tool moves between them
along minimum-jerk segments at 30 Hz, with its shaft pointing from the arm's port (RCM)
to the tool and the wrist bent and rolled by the operator's habit, so every pose is one a
PSM reaches from a sensible base.
"""

from __future__ import annotations

import gzip
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from app import bagwrite
from app.base_pose import base_transform
from app.files import write_atomic
from app.logs import Trajectory, write_baseplace_csv

RATE_HZ = 30.0
TASKS = ("pick_place", "peg_board", "needle_threading")
#: Nominal ports (RCM positions) in the world frame used to orient the shaft [m].
NOMINAL_PORTS = {"left": np.array([-0.02, 0.09, 0.13]), "right": np.array([-0.02, -0.09, 0.13])}


@dataclass(frozen=True)
class Operator:
    name: str
    region: tuple[float, float, float]  # preferred offset of the work from the box centre [m]
    spread: float  # scale of target layouts, 0…1 of the box
    dominant: str  # "left" or "right": the hand that travels most
    wrist_pitch_deg: float  # habitual wrist bend
    wrist_yaw_deg: float
    roll_deg: float  # habitual roll of the grasp
    needle_roll_deg: float  # roll excursion while driving a needle
    speed: float  # m/s along segments
    tremor_mm: float
    seed: int


SAMPLE_OPERATORS = (
    Operator("operator_a", (0.035, 0.010, -0.010), 0.55, "right", 15.0, -10.0, 20.0, 70.0, 0.040, 0.3, 11),
    Operator("operator_b", (-0.040, -0.010, 0.015), 0.70, "right", -20.0, 15.0, -35.0, 110.0, 0.055, 0.6, 22),
    Operator("operator_c", (0.000, 0.020, -0.020), 0.45, "left", 30.0, 5.0, 60.0, 50.0, 0.030, 0.4, 33),
    Operator("operator_d", (-0.010, -0.025, 0.005), 0.85, "left", -5.0, -25.0, -70.0, 90.0, 0.065, 0.9, 44),
)


def _min_jerk(n: int) -> np.ndarray:
    tau = np.linspace(0.0, 1.0, n, endpoint=False)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def _layout_targets(task: str, layout: int, op: Operator, arm: str, rng) -> np.ndarray:
    """Target positions [m] for one arm in one task layout (world frame, box centre at 0)."""
    half = np.array([0.1, 0.05, 0.05]) * op.spread
    side = 1.0 if arm == "left" else -1.0
    lrng = np.random.default_rng([op.seed, layout, TASKS.index(task)])
    if task == "pick_place":
        base = lrng.uniform(-1, 1, size=(6, 3)) * half
    elif task == "peg_board":
        gx, gy = np.meshgrid(np.linspace(-1, 1, 3), np.linspace(-1, 1, 2))
        base = np.column_stack([gx.ravel(), gy.ravel(), np.full(6, -0.6)]) * half
        base += lrng.normal(0, 0.004, size=base.shape)
    else:  # needle threading: a ring and a needle pick-up point close together
        ring = lrng.uniform(-0.5, 0.5, size=3) * half
        base = ring + np.array([[0, 0, 0], [0.015, 0.01, 0.0], [-0.01, 0.012, 0.005]])
    # Each hand favours its own side, the non-dominant one works closer to the centre.
    bias = np.array([0.0, side * (0.02 if arm == op.dominant else 0.012), 0.0])
    return base + np.asarray(op.region) + bias + rng.normal(0, 0.002, size=base.shape)


def _orientation(p: np.ndarray, port: np.ndarray, pitch, yaw, roll) -> np.ndarray:
    """Tool rotations (n, 3, 3): shaft from port to tool, then the wrist habit."""
    z = p - port
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    ref = np.broadcast_to([1.0, 0.0, 0.0], z.shape)
    x = ref - np.sum(ref * z, axis=1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    R_shaft = np.stack([x, np.cross(z, x), z], axis=2)
    wrist = Rotation.from_euler("zxy", np.column_stack([roll, pitch, yaw]))
    return (Rotation.from_matrix(R_shaft) * wrist).as_matrix()


def simulate_task(op: Operator, task: str, layout: int, duration_s: float = 70.0) -> dict[str, Trajectory]:
    """Both arms' trajectories for one task in one target layout."""
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    n_frames = int(round(duration_s * RATE_HZ))
    t = np.arange(n_frames) / RATE_HZ
    out = {}
    for arm in ("left", "right"):
        rng = np.random.default_rng([op.seed, layout, TASKS.index(task), arm == "left"])
        targets = _layout_targets(task, layout, op, arm, rng)
        active = 1.0 if arm == op.dominant else 0.6
        needle = task == "needle_threading"
        pos, pitch, yaw, roll = [], [], [], []
        p_prev = targets[0]
        w_prev = np.radians([op.wrist_pitch_deg, op.wrist_yaw_deg, op.roll_deg])
        count = 0
        while count < n_frames:
            p_next = targets[rng.integers(len(targets))] + rng.normal(0, 0.003, 3)
            lift = np.array([0.0, 0.0, rng.uniform(0.005, 0.02) * (0.3 if needle else 1.0)])
            w_next = np.radians([
                op.wrist_pitch_deg + rng.normal(0, 20 if needle else 8),
                op.wrist_yaw_deg + rng.normal(0, 20 if needle else 8),
                op.roll_deg + (rng.uniform(-1, 1) * op.needle_roll_deg if needle else rng.normal(0, 10)),
            ])
            dist = np.linalg.norm(p_next - p_prev)
            n_move = max(6, int(RATE_HZ * (dist / (op.speed * active) + (0.8 if needle else 0.3))))
            n_dwell = int(RATE_HZ * rng.uniform(0.3, 1.5) * (1.5 if needle else 1.0))
            s = _min_jerk(n_move)[:, None]
            arc = np.sin(np.pi * s) * lift  # lift between targets
            seg_p = p_prev + s * (p_next - p_prev) + arc
            seg_w = w_prev + s * (w_next - w_prev)
            pos += [seg_p, np.repeat(p_next[None], n_dwell, axis=0)]
            wrist = np.vstack([seg_w, np.repeat(w_next[None], n_dwell, axis=0)])
            pitch.append(wrist[:, 0]), yaw.append(wrist[:, 1]), roll.append(wrist[:, 2])
            count += n_move + n_dwell
            p_prev, w_prev = p_next, w_next
        p = np.concatenate(pos)[:n_frames]
        # Physiological tremor: a few mm-scale sinusoids at 8–12 Hz.
        freqs = rng.uniform(8, 12, size=(3, 3))
        phases = rng.uniform(0, 2 * np.pi, size=(3, 3))
        tremor = np.sum(np.sin(2 * np.pi * freqs[None] * t[:, None, None] + phases[None]), axis=2)
        p = p + tremor * op.tremor_mm * 1e-3 / 3
        R = _orientation(p, NOMINAL_PORTS[arm], np.concatenate(pitch)[:n_frames],
                         np.concatenate(yaw)[:n_frames], np.concatenate(roll)[:n_frames])
        out[arm] = Trajectory(t=t.copy(), positions=p, rotations=R)
    return out


def write_operator(op: Operator, out_dir, train_layouts=(0, 1, 2), test_layouts=(3,), duration_s=70.0) -> list[Path]:
    """Training and test recordings of one operator: out_dir/<name>/{train,test}/<task>_layout<k>.csv.gz."""
    written = []
    for split, layouts in (("train", train_layouts), ("test", test_layouts)):
        for task in TASKS:
            for layout in layouts:
                arms = simulate_task(op, task, layout, duration_s)
                path = Path(out_dir) / op.name / split / f"{task}_layout{layout}.csv.gz"
                comments = ("frame: world", f"synthetic operator {op.name}, task {task}, layout {layout} "
                            f"(baseplace simulate, seed {op.seed})")
                written.append(write_baseplace_csv(path, arms, comments=comments))
    return written


#: The camera-frame example: an endoscope 35° from the vertical, yawed 120°, 25 cm above.
CAMERA_EXAMPLE_POSE = {"tilt_deg": 35.0, "yaw_deg": 120.0, "origin_m": (0.03, -0.02, 0.25)}


def write_camera_example(path, op: Operator | None = None) -> Path:
    """One recording as a dVRK user's export would give it: a wide CSV (``PSM1_*`` = right
    arm, ``PSM2_*`` = left arm, as the dVRK names them), positions in millimetres, poses in
    the endoscope frame (z into the scene), no frame mark. README: "Your own recordings"."""
    op = op or SAMPLE_OPERATORS[1]
    arms = simulate_task(op, "pick_place", 3, 40.0)
    pose = CAMERA_EXAMPLE_POSE
    R_world_cam = (Rotation.from_euler("z", pose["yaw_deg"], degrees=True)
                   * Rotation.from_euler("x", 180.0 - pose["tilt_deg"], degrees=True)).as_matrix()
    R_cam_world = R_world_cam.T
    origin = np.asarray(pose["origin_m"])
    columns = {"time": np.round(arms["left"].t, 4)}
    for prefix, arm in (("PSM1", "right"), ("PSM2", "left")):
        traj = arms[arm]
        p_mm = 1000.0 * (traj.positions - origin) @ R_cam_world.T
        q = Rotation.from_matrix(R_cam_world @ traj.rotations).as_quat()
        q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
        for k, a in enumerate("xyz"):
            columns[f"{prefix}_position_{a}"] = np.round(p_mm[:, k], 3)
        for k, a in enumerate("xyzw"):
            columns[f"{prefix}_orientation_{a}"] = np.round(q[:, k], 6)
    text = pd.DataFrame(columns).to_csv(index=False, lineterminator="\n")
    return write_atomic(path, gzip.compress(text.encode(), compresslevel=9, mtime=0))


#: The ROS bag example: operator_c's pick and place (layout 3, 40 s), recorded at a set-up that
#: is deliberately not the best: each arm's RCM at (X [m], Y [m], Θ [°], height [m]) in the
#: world frame, 4–5 % below each arm's exact optimum for this motion, every pose reachable.
BAG_EXAMPLE_SETUP = {"left": (0.01, 0.03, -25.0, 0.13), "right": (0.01, -0.05, 225.0, 0.13)}
#: The patient cart's frame: 0.8 m from the workspace, turned 90° about up, its floor 0.9 m below.
BAG_EXAMPLE_CART = {"yaw_deg": 90.0, "origin_m": (-0.8, 0.0, -0.9)}


def bag_example_motion() -> dict[str, Trajectory]:
    """The bag example's motion in the world frame, its data centre at the origin (the world
    frame a reader of the bag finds: app.frames.exact)."""
    arms = simulate_task(SAMPLE_OPERATORS[2], "pick_place", 3, 40.0)
    centre = np.concatenate([a.positions for a in arms.values()]).mean(axis=0)
    return {arm: Trajectory(t.t, t.positions - centre, t.rotations) for arm, t in arms.items()}


def write_bag_example(path) -> Path:
    """A dVRK ROS 2 bag (MCAP) of :func:`bag_example_motion` at BAG_EXAMPLE_SETUP, as a lab's
    recorder writes it: measured_cp in the tilted endoscope frame of the camera example,
    local/measured_cp, measured_js and the set-up joints' RCM on the cart. README: "ROS bags"."""

    setup = {arm: (x, y, np.radians(t), z) for arm, (x, y, t, z) in BAG_EXAMPLE_SETUP.items()}
    pose = CAMERA_EXAMPLE_POSE
    T_world_cam = np.eye(4)
    T_world_cam[:3, :3] = (Rotation.from_euler("z", pose["yaw_deg"], degrees=True)
                           * Rotation.from_euler("x", 180.0 - pose["tilt_deg"], degrees=True)).as_matrix()
    T_world_cam[:3, 3] = pose["origin_m"]
    T_world_cart = base_transform(np.array([*BAG_EXAMPLE_CART["origin_m"][:2],
                                            np.radians(BAG_EXAMPLE_CART["yaw_deg"])]), BAG_EXAMPLE_CART["origin_m"][2])
    path = Path(path)
    if path.exists():
        import shutil

        shutil.rmtree(path)
    motion = bag_example_motion()
    written = bagwrite.write(path, motion, setup, T_camera_world=np.linalg.inv(T_world_cam),
                           T_cart_world=np.linalg.inv(T_world_cart))
    if any(len(q) != len(motion[arm]) for arm, (q, _) in written.items()):
        raise RuntimeError("the bag example's set-up does not reach every pose")
    return path


def operator_by_name(name: str) -> Operator:
    for op in SAMPLE_OPERATORS:
        if op.name == name:
            return op
    raise ValueError(f"unknown operator {name!r}; known: {', '.join(o.name for o in SAMPLE_OPERATORS)}")
