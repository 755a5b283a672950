"""Shared fixtures and settings."""

import pytest

from app import scoring
from app.dashboard import state

#: The smallest optimisation budget that still asserts real things (dashboard and worker tests).
TINY_BUDGET = dict(samples=300, grid=8, mlp_epochs=3, svr_max_train=100, n_random=20, contour_resolution=10)


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Every numba kernel compiled (or loaded from numba's cache) before the first test: a first
    run after install compiles for seconds, and no test's wait should have to absorb that."""
    scoring.wait_for_kernels()


@pytest.fixture(scope="module")
def tiny_budget():
    """The name of a "tiny" entry (TINY_BUDGET) in the dashboard's budgets, for this module."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(state.BUDGETS, "tiny", TINY_BUDGET)
        yield "tiny"
