"""Output files are written atomically, result.json last, and figures without pyplot."""

import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from app import files, logs, report, report_figures, robot
from app.arm_result import ArmResult
from app.base_pose import BasePose, ScoredBase
from app.settings import Settings


def _arm_result(arm="left") -> ArmResult:
    xs, ys = np.linspace(-0.1, 0.06, 12), np.linspace(-0.05, 0.11, 12)
    exact = np.add.outer(-(ys - 0.03) ** 2, -(xs + 0.02) ** 2) * 1e4 + 500.0
    pose = BasePose(-0.02, 0.03, np.radians(-30.0))
    return ArmResult(arm=arm, optimum=ScoredBase(pose, 499.9, predicted=500.2),
                     refined=ScoredBase(pose, 500.0, start="exact grid best"),
                     grid_exact_best=ScoredBase(pose, 499.95), regressors={"mlp": {"rmse": 0.9, "sd": 0.9}},
                     best_model="mlp", reachability=0.99,
                     contour={"theta_deg": -30.0, "x": xs, "y": ys, "exact": exact, "predicted": exact})


def test_write_atomic_replaces_and_leaves_nothing_behind(tmp_path):
    target = tmp_path / "sub" / "a.txt"
    files.write_atomic(target, "first")
    files.write_atomic(target, b"second")
    assert target.read_text() == "second"
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.txt"]


def _crash_on_replace(monkeypatch):
    def crash(src, dst):
        raise OSError("disk full (simulated crash before the rename)")

    monkeypatch.setattr(os, "replace", crash)


@pytest.mark.parametrize("writer", ["csv", "csv.gz", "urdf", "report"])
def test_a_crash_mid_write_keeps_the_old_file_whole(tmp_path, monkeypatch, writer):
    arms = {"left": logs.Trajectory(np.arange(3.0), np.zeros((3, 3)), np.tile(np.eye(3), (3, 1, 1)))}
    write = {
        "csv": lambda: logs.write_baseplace_csv(tmp_path / "rec.csv", arms),
        "csv.gz": lambda: logs.write_baseplace_csv(tmp_path / "rec.csv.gz", arms),
        "urdf": lambda: robot.write_urdf(tmp_path / "psm.urdf"),
        "report": lambda: report.write_outputs(tmp_path, Settings(), {"left": _arm_result()}),
    }[writer]
    written = write()
    paths = list(written.values()) if isinstance(written, dict) else [written]
    before = {p: p.read_bytes() for p in paths}
    for p in paths:  # make the old files recognisable
        p.write_bytes(before[p] + b"<old>")
    _crash_on_replace(monkeypatch)
    with pytest.raises(OSError, match="simulated crash"):
        write()
    for p in paths:
        assert p.read_bytes() == before[p] + b"<old>", f"{p.name} was touched by a failed write"
    assert not [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_result_json_is_written_last(tmp_path, monkeypatch):
    """If the report cannot be made, no result.json claims a finished run."""
    def broken(*args, **kwargs):
        raise RuntimeError("template missing")

    monkeypatch.setattr(report, "report_html", broken)
    with pytest.raises(RuntimeError, match="template missing"):
        report.write_outputs(tmp_path, Settings(), {"left": _arm_result()})
    assert not (tmp_path / "result.json").exists()
    monkeypatch.undo()
    paths = report.write_outputs(tmp_path, Settings(), {"left": _arm_result()})
    assert list(paths)[-1] == "result"
    data = json.loads(paths["result"].read_text())
    assert data["arms"]["left"]["refined"]["x"] == pytest.approx(-0.02)


@pytest.mark.slow
def test_contour_png_is_drawn_without_pyplot_and_from_threads():
    code = ("import sys, app.report as r, tests.test_files as t; png = r.contour_png(t._arm_result()); "
            "assert png[:8] == b'\\x89PNG\\r\\n\\x1a\\n'; print('matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=os.path.dirname(os.path.dirname(__file__)))
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False", "contour_png imported pyplot (global state, unsafe from worker threads)"
    pngs, errors = [], []

    def draw():
        try:
            pngs.append(report_figures.contour_png(_arm_result()))
        except Exception as exc:  # pragma: no cover - the failure being tested for
            errors.append(exc)

    threads = [threading.Thread(target=draw) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(pngs) == 4 and all(p[:4] == b"\x89PNG" for p in pngs)


def test_contour_tick_labels_never_run_together_on_a_narrow_range():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    r = _arm_result()
    r.contour["x"] = np.linspace(0.01234, 0.01301, 12)  # < 1 mm wide
    r.contour["y"] = np.linspace(-0.0412, -0.0405, 12)
    r.refined = ScoredBase(BasePose(0.0127, -0.0409, r.refined.base.theta), r.refined.exact)
    fig = report_figures.contour_figure(r)
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    for axis in (fig.axes[0].xaxis, fig.axes[0].yaxis):
        boxes = [t.get_window_extent(renderer) for t in axis.get_ticklabels() if t.get_text()]
        assert 2 <= len(boxes) <= 6
        assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
