"""Shared fixtures and settings."""

import pytest

from app import scoring
from app.dashboard import views

#: The smallest optimisation budget that still asserts real things (dashboard and worker tests).
TINY_BUDGET = dict(samples=300, grid=8, mlp_epochs=3, svr_max_train=100, n_random=20, contour_resolution=10)


@pytest.fixture(scope="session", autouse=True)
def pattern_cache_folder(tmp_path_factory):
    """The disk cache of working patterns (app.pattern_cache) in a folder of this run's, never
    the user's: every run starts empty, and its child processes inherit the variable."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BASEPLACE_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        yield


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Every numba kernel compiled (or loaded from numba's cache) before the first test: a first
    run after install compiles for seconds, and no test's wait should have to absorb that."""
    scoring.wait_for_kernels(kernels=scoring.KERNEL_SETS)


@pytest.fixture(scope="module")
def tiny_budget():
    """The name of a "tiny" entry (TINY_BUDGET) in the dashboard's budgets, for this module."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(views.BUDGETS, "tiny", TINY_BUDGET)
        yield "tiny"


@pytest.fixture(scope="session")
def motion50():
    """600 samples per arm at 50 Hz (operator_a's motion, re-timed), each reachable from its
    placement: (arm → Trajectory in the world frame, arm → (X, Y, Θ, height)), for writing bags."""
    import numpy as np

    from app import kinematics as kin
    from app import logs
    from app.base_pose import base_transform
    from app.logs.recording import Trajectory
    from app.resources import SAMPLE_LOGS

    placements = {"left": (-0.02, 0.03, np.radians(-30.0), 0.13), "right": (-0.02, -0.03, np.radians(210.0), 0.13)}
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "train")
    arms = {}
    for arm, t in rec.arms.items():
        T = np.tile(np.eye(4), (len(t), 1, 1))
        T[:, :3, :3], T[:, :3, 3] = t.rotations, t.positions
        x, y, theta, z = placements[arm]
        _, ok = kin.ik(np.linalg.inv(base_transform(np.array([x, y, theta]), z)) @ T)
        idx = np.flatnonzero(ok)[:600]
        arms[arm] = Trajectory(np.arange(600) / 50.0, t.positions[idx], t.rotations[idx])
    return arms, placements
