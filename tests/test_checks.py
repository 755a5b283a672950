"""The plausibility checks: each one speaks up when it should, and only then."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from app import checks, cli, logs
from app.base_pose import BasePose, ScoredBase
from app.resources import SAMPLE_LOGS
from app.settings import Settings
from tests.helpers import camera_pose, in_camera_frame

S = Settings()


def _result(x=-0.02, y=0.03, theta_deg=-30.0, reach=0.99, test_reach=0.98, improvement=8.0):
    random = None if test_reach is None else {"reachability": test_reach, "improvement_pct": improvement}
    refined = ScoredBase(BasePose(x, y, np.radians(theta_deg)), 0.0)
    return SimpleNamespace(refined=refined, reachability=reach, random=random)


def test_a_sound_result_has_no_warning():
    assert checks.result_warnings("left", _result(), S) == []
    assert checks.result_warnings("left", _result(test_reach=None), S) == []


@pytest.mark.parametrize("reach, test_reach, which", [(0.5, 0.98, "training"), (0.99, 0.6, "test")])
def test_low_reachability_at_the_optimum(reach, test_reach, which):
    w = checks.result_warnings("left", _result(reach=reach, test_reach=test_reach), S)
    assert any(f"of the {which} recording are reachable" in x and "not trustworthy" in x for x in w), w
    assert any("improvement over random placement (+8.0 %) is not meaningful" in x for x in w), w


@pytest.mark.parametrize("field, value, text", [
    ("x", 0.06, "X (0.060 m) is at the upper limit"),
    ("y", -0.05 + 0.001, "Y (-0.049 m) is at the lower limit"),
    ("theta_deg", 0.0, "Θ (0.0°) is at the upper limit"),
])
def test_an_optimum_on_a_range_limit_is_named(field, value, text):
    w = checks.result_warnings("left", _result(**{field: value}), S)
    assert len(w) == 1 and text in w[0] and f"ranges.left.{field}" in w[0], w
    step = (S.ranges["left"].x[1] - S.ranges["left"].x[0]) / (S.grid - 1)
    inside = checks.result_warnings("left", _result(x=0.06 - 1.5 * step), S)
    assert inside == []


def test_recording_checks_speak_up_only_for_a_wrong_frame(tmp_path):
    rec = logs.load(SAMPLE_LOGS / "operator_a" / "test")
    assert rec.warnings == []
    cam = logs.write_baseplace_csv(tmp_path / "cam.csv", in_camera_frame(rec, camera_pose(35, -60)))
    assert logs.load(cam).warnings == []  # auto puts it right
    assert any("camera-frame log" in w for w in logs.load(cam, frame="world").warnings)


@pytest.mark.slow
def test_a_camera_log_forced_into_the_world_frame_gets_a_report_that_warns_first(tmp_path, capsys):
    """What the issue saw: optima on the range limits, low reachability and a big 'improvement'."""
    train = logs.load(SAMPLE_LOGS / "operator_b" / "train")
    test = logs.load(SAMPLE_LOGS / "operator_b" / "test")
    R_cam = camera_pose(30, 20)
    paths = [logs.write_baseplace_csv(tmp_path / f"{n}.csv", in_camera_frame(r, R_cam)) for n, r in
             (("train", train), ("test", test))]
    tiny = tmp_path / "tiny.json"
    tiny.write_text(json.dumps(Settings(samples=300, grid=8, mlp_epochs=3, svr_max_train=100, n_random=40,
                                        contour_resolution=10, robust_radius=0.0, robust_theta_deg=0.0).to_dict()))
    assert cli.main(["optimize", str(paths[0]), "--test", str(paths[1]), "--arm", "left", "--frame", "world",
                     "--settings", str(tiny), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "camera-frame log: try --frame auto" in err
    assert "reachable at the optimum" in err or "limit of its range" in err
    data = json.loads((tmp_path / "out" / "result.json").read_text())
    assert data["warnings"] and any("camera-frame" in w for w in data["warnings"])
    assert data["frames"]["train"][0]["frame"] == "world"
    page = (tmp_path / "out" / "report.html").read_text()
    assert page.index("Warnings: read these") < page.index("Where to put each arm")
    assert "<details>" in page and page.index("<details>") > page.index("Score maps")
    # the same files with the default (auto): no warning
    assert cli.main(["optimize", str(paths[0]), "--test", str(paths[1]), "--arm", "left", "--settings", str(tiny),
                     "--out", str(tmp_path / "auto")]) == 0
    data = json.loads((tmp_path / "auto" / "result.json").read_text())
    assert data["warnings"] == [], data["warnings"]
    assert data["frames"]["train"][0]["frame"] == "auto" and data["frames"]["test"][0]["frame"].startswith("frame of")
    assert "reachability at the optimum 100%" in capsys.readouterr().out
    assert np.array(data["frames"]["train"][0]["T_world_log"]).shape == (4, 4)
