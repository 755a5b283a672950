"""Shared fixtures."""

import pytest

from app import scoring


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Every numba kernel compiled (or loaded from numba's cache) before the first test: a first
    run after install compiles for seconds, and no test's wait should have to absorb that."""
    scoring.wait_for_kernels()
