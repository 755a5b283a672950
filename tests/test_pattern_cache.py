"""Working patterns on disk (app.pattern_cache): the same pattern back, a miss for anything the
analysis depends on, and a damaged or unwritable cache costing only the analysis."""

import os

import numpy as np
import pytest

from app import logs, pattern, pattern_cache
from app.pattern import Workspace
from app.resources import SAMPLE_LOGS


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("BASEPLACE_CACHE_DIR", str(tmp_path))
    return tmp_path / "patterns"


@pytest.fixture(scope="module")
def trajectory():
    return logs.load(SAMPLE_LOGS / "operator_a" / "train").arm("left")


def _equal(a: pattern.WorkingPattern, b: pattern.WorkingPattern) -> None:
    assert a.workspace == b.workspace and (a.n_samples, a.n_outside) == (b.n_samples, b.n_outside)
    for name in pattern_cache._ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), name
    assert len(a.clusters) == len(b.clusters) > 10
    for c, d in zip(a.clusters, b.clusters):
        assert (c.voxel, c.bandwidth) == (d.voxel, d.bandwidth)
        assert np.array_equal(c.rotations, d.rotations) and np.array_equal(c.sizes, d.sizes)
    assert a.summary() == b.summary() and a.to_dict() == b.to_dict()


def test_a_second_analysis_is_read_back_without_the_mean_shift(folder, trajectory, monkeypatch):
    ws = Workspace()
    first = pattern_cache.analyze(trajectory, ws)
    _equal(first, pattern.analyze(trajectory.positions, trajectory.rotations, ws, durations=trajectory.durations()))
    assert len(list(folder.glob("*.npz"))) == 1
    assert any(c.bandwidth is None for c in first.clusters) and any(c.bandwidth for c in first.clusters)

    def no_analysis(*args, **kwargs):
        raise AssertionError("the mean-shift ran again")

    monkeypatch.setattr(pattern, "analyze", no_analysis)
    _equal(pattern_cache.analyze(trajectory, ws), first)


def test_every_input_of_the_analysis_is_in_the_key(trajectory):
    ws = Workspace()
    keys = {pattern_cache.key(trajectory, ws)}
    t, p, R, breaks = trajectory.t, trajectory.positions, trajectory.rotations, trajectory.breaks
    later = logs.Trajectory(t * 1.5, p, R, breaks)  # other durations
    moved = logs.Trajectory(t, p + 1e-9, R, breaks)
    for traj, w in ((later, ws), (moved, ws), (trajectory, Workspace(voxel=0.01)),
                    (trajectory, Workspace(center=(0.0, 0.0, 0.02)))):
        keys.add(pattern_cache.key(traj, w))
    assert len(keys) == 5
    same = logs.Trajectory(t.copy(), p.copy(), R.copy(), breaks.copy())
    assert pattern_cache.key(same, Workspace()) in keys  # content, not identity


def test_a_damaged_entry_is_recomputed_and_replaced(folder, trajectory):
    ws = Workspace()
    good = pattern_cache.analyze(trajectory, ws)
    (entry,) = folder.glob("*.npz")
    entry.write_bytes(entry.read_bytes()[:500])  # cut short, as by a full disk
    _equal(pattern_cache.analyze(trajectory, ws), good)
    _equal(pattern_cache._read(entry, ws), good)


def test_a_cache_folder_that_is_a_file_only_costs_the_analysis(tmp_path, trajectory, monkeypatch):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    monkeypatch.setenv("BASEPLACE_CACHE_DIR", str(blocker))
    assert pattern_cache.analyze(trajectory, Workspace()).n_samples == len(trajectory)


def test_the_oldest_entries_go_beyond_the_limit(folder, trajectory, monkeypatch):
    monkeypatch.setattr(pattern_cache, "MAX_ENTRIES", 2)
    for i, voxel in enumerate((0.02, 0.025, 0.04)):
        pattern_cache.analyze(trajectory, Workspace(voxel=voxel))
        for p in folder.glob("*.npz"):  # distinct times, oldest first, whatever the clock's resolution
            if p.name.startswith(pattern_cache.key(trajectory, Workspace(voxel=voxel))):
                os.utime(p, (1e9 + i, 1e9 + i))
    names = {p.stem for p in folder.glob("*.npz")}
    assert names == {pattern_cache.key(trajectory, Workspace(voxel=v)) for v in (0.025, 0.04)}
