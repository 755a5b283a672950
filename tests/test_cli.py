"""Command line: readable output, one-line errors with exit status 2, no tracebacks."""

import io
import json
import re
import time
from pathlib import Path

import numpy as np
import pytest

from app import cli
from app.cli import options as cli_options
from app.cli import progress as cli_progress
from app.progress import Progress
from app.resources import SAMPLE_LOGS
from app.settings import Settings

TEST_LOGS = str(SAMPLE_LOGS / "operator_b" / "test")


def test_analyze_prints_summary_and_writes_json(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert cli.main(["analyze", TEST_LOGS, "--arm", "left", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "visited:" in text and "top voxels by visits: #" in text and "orientation clusters" in text
    data = json.loads(out.read_text())
    assert data["arms"]["left"]["voxels"] and len(data["arms"]["left"]["visit_counts"]) == 250


def test_score_reports_reachability(capsys):
    assert cli.main(["score", TEST_LOGS, "--x", "-0.02", "--y", "0.03", "--theta-deg", "-30"]) == 0
    text = capsys.readouterr().out
    assert "reachable:" in text and "score (α = 0.5):" in text
    assert cli.main(["score", TEST_LOGS, "--x", "-0.02", "--y", "0.03", "--theta-deg", "-30", "--weighting",
                     "time"]) == 0
    timed = capsys.readouterr().out
    by_voxel = [float(v) for v in re.findall(r"score \(α = 0\.5\): ([\d.]+)", text)]
    by_time = [float(v) for v in re.findall(r"score \(α = 0\.5, weighted by time\): ([\d.]+)", timed)]
    assert len(by_time) == len(by_voxel) == 2 and by_time != pytest.approx(by_voxel, rel=1e-6)


def test_the_arm_and_instrument_are_chosen_per_arm_and_named(tmp_path, capsys):
    from app.arm_model import ArmModel

    args = cli.build_parser().parse_args(["score", TEST_LOGS, "--arm-type", "left=si", "--instrument",
                                          "left=420172,right=420006"])
    assert cli_options.models_from_args(args) == {"left": ArmModel.si("420172"), "right": ArmModel.classic("420006")}
    assert cli.main(["score", TEST_LOGS, "--arm", "left", "--arm-type", "si"]) == 0
    si = capsys.readouterr().out
    assert "[left arm] Si PSM + LARGE_NEEDLE_DRIVER 420006:" in si
    assert cli.main(["score", TEST_LOGS, "--arm", "left"]) == 0
    classic = capsys.readouterr().out
    assert "[left arm] Classic PSM + LARGE_NEEDLE_DRIVER 400006:" in classic
    score = lambda out: float(re.search(r"score \(α = 0.5\): ([0-9.]+)", out)[1])  # noqa: E731
    assert score(si) != pytest.approx(score(classic), rel=1e-3)  # the Si's limits give other margins
    arm_json, tool_json = tmp_path / "PSM_Si.json", tmp_path / "LARGE_NEEDLE_DRIVER_420006.json"
    arm_json.write_text(json.dumps({"DH": {"joints": [r for r in ArmModel.si().to_dict()["rows"][:3]]}}))
    tool_json.write_text(json.dumps({"DH": {"joints": ArmModel.si().to_dict()["rows"][3:]},
                                     "jaw": {"qmin": -0.349066, "qmax": 1.39626}}))
    assert cli.main(["score", TEST_LOGS, "--arm", "left", "--dvrk-config", "left", str(arm_json), str(tool_json)]) == 0
    assert capsys.readouterr().out == si
    for argv, why in ((["--instrument", "400117"], "snake-like"), (["--arm-type", "si", "--instrument", "400006"],
                                                                   "does not fit the Si"),
                      (["--instrument", "upper=420006"], "--instrument expects VALUE or left=VALUE"),
                      (["--dvrk-config", str(arm_json)], "--dvrk-config expects")):
        assert cli.main(["score", TEST_LOGS, *argv]) == 2
        err = capsys.readouterr().err
        assert why in err and "Traceback" not in err, err


def test_errors_are_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,arm,x,y,z,qx,qy,qz,qw\n0,left,0,0,zz,0,0,0,1\n")
    cases = [
        ["analyze", str(tmp_path / "missing.csv")],
        ["analyze", str(bad)],
        ["analyze", TEST_LOGS, "--voxel", "0.5"],
        ["score", TEST_LOGS, "--alpha", "3"],
        ["analyze", TEST_LOGS, "--arm-map", "PSM1=middle", "--format", "dvrk"],
    ]
    for argv in cases:
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith(f"baseplace {argv[0]}: error: ") and "Traceback" not in err
        assert err.count("\n") == 1
    assert cli.main(["analyze", str(bad)]) == 2
    assert "line 2" in capsys.readouterr().err


# A tiny budget: these tests check what the CLI does with settings and output, not accuracy.
TINY = dict(samples=300, grid=8, mlp_epochs=3, svr_max_train=100, n_random=20, contour_resolution=10,
            robust_radius=0.0, robust_theta_deg=0.0)  # no cart error: the robust path is tested elsewhere


def _unmarked_copy(tmp_path, shift=(0.31, -0.22, 0.05)) -> Path:
    """A recording without '# frame: world' (like a user's own log), away from the origin."""
    from app import logs

    rec = logs.load(SAMPLE_LOGS / "operator_b" / "test" / "peg_board_layout3.csv.gz")
    for traj in rec.arms.values():
        traj.positions = traj.positions + np.asarray(shift)
    return logs.write_baseplace_csv(tmp_path / "user_log.csv", rec.arms)


@pytest.mark.slow
def test_settings_from_a_result_reproduce_a_run_with_a_workspace_centre(tmp_path):
    log = _unmarked_copy(tmp_path)
    tiny = tmp_path / "tiny.json"
    tiny.write_text(json.dumps(Settings(**TINY).to_dict()))
    assert cli.main(["optimize", str(log), "--arm", "left", "--settings", str(tiny), "--workspace-center",
                     "0.02", "0.01", "0", "--out", str(tmp_path / "first")]) == 0
    assert cli.main(["optimize", str(log), "--arm", "left", "--settings", str(tmp_path / "first" / "result.json"),
                     "--out", str(tmp_path / "again")]) == 0
    first, again = (json.loads((tmp_path / d / "result.json").read_text()) for d in ("first", "again"))
    assert again["settings"]["workspace_center"] == pytest.approx([0.02, 0.01, 0.0])
    for key in ("x", "y", "theta_deg", "exact"):
        assert again["arms"]["left"]["refined"][key] == pytest.approx(first["arms"]["left"]["refined"][key], rel=1e-9)
    assert again["arms"]["left"]["reachability"] == pytest.approx(first["arms"]["left"]["reachability"])


def test_the_workspace_centre_moves_the_box_not_the_data(tmp_path, capsys):
    """One rule for the CLI and the dashboard: the recording's frame fixes the data."""
    log = str(_unmarked_copy(tmp_path))
    assert cli.main(["analyze", log, "--arm", "left"]) == 0
    inside = int(re.search(r"in box: (\d+)", capsys.readouterr().out).group(1))
    assert inside > 1000
    assert cli.main(["analyze", log, "--arm", "left", "--workspace-center", "0.3", "0", "0"]) == 0
    assert re.search(r"in box: 0,", capsys.readouterr().out)


@pytest.mark.slow
def test_progress_in_a_log_is_a_line_per_stage(tmp_path, capsys):
    tiny = tmp_path / "tiny.json"
    tiny.write_text(json.dumps(Settings(**TINY).to_dict()))
    assert cli.main(["compare", str(SAMPLE_LOGS / "operator_a"), "--arm", "left", "--settings", str(tiny),
                     "--out", str(tmp_path / "cmp")]) == 0
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = err.splitlines()
    assert "operator_a left: exact grid: 100% in" in err
    assert len(lines) == len(set(lines)) and len(lines) < 20 and len(err) < 2000


def test_progress_on_a_terminal_is_a_live_bar_with_eta():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term = Terminal()
    bar = cli_progress.ProgressBars(term)
    for k in range(11):
        bar(Progress("left", "exact grid", k / 10))
        time.sleep(0.02)
    bar.close()
    text = term.getvalue()
    assert "left: exact grid" in text and "100%" in text and re.search(r"\d\d:\d\d<\d\d:\d\d", text)


def test_serve_beyond_localhost_warns_that_there_is_no_authentication(monkeypatch, capsys):
    import app.dashboard.server as server

    started = []
    monkeypatch.setattr(server, "main", lambda *a, **k: started.append(k))
    assert cli.main(["serve", "--host", "127.0.0.1"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert cli.main(["serve", "--host", "0.0.0.0", "--port", "8090"]) == 0
    err = capsys.readouterr().err
    assert "0.0.0.0:8090" in err and "no authentication" in err and "reverse proxy" in err
    assert [k["host"] for k in started] == ["127.0.0.1", "0.0.0.0"]


def test_score_defaults_to_both_arms_at_their_own_range_centres(capsys):
    assert cli.main(["score", TEST_LOGS]) == 0
    captured = capsys.readouterr()
    assert "[left arm]" in captured.out and "[right arm]" in captured.out
    assert "Θ = -30.0°" in captured.out and "Θ = 210.0°" in captured.out and "warning" not in captured.err
    assert cli.main(["score", TEST_LOGS, "--theta-deg", "-30"]) == 0  # one Θ does not suit the right arm
    err = capsys.readouterr().err
    assert "right arm: base Θ = -30 ° is outside the arm's range 180 … 240 °" in err and "left arm" not in err


def test_several_logs_share_the_first_ones_frame(capsys):
    a, b = (str(SAMPLE_LOGS / op / "test") for op in ("operator_a", "operator_b"))
    assert cli.main(["analyze", a, b, "--arm", "left", "--frame", "auto"]) == 0
    out = capsys.readouterr().out
    assert "frame: auto: estimated from the tool approach axes" in out
    assert f"frame: the frame of {a} (auto)" in out and "given 4x4" not in out


@pytest.mark.slow
def test_frame_options_are_recorded_and_reproduced_by_settings(tmp_path, capsys):
    tiny = tmp_path / "tiny.json"
    tiny.write_text(json.dumps(Settings(**TINY).to_dict()))
    log = str(SAMPLE_LOGS / "operator_c" / "test")
    assert cli.main(["optimize", log, "--arm", "right", "--settings", str(tiny), "--rotate", "z=15",
                     "--tool-point", "jaw-tip", "--out", str(tmp_path / "first")]) == 0
    first = json.loads((tmp_path / "first" / "result.json").read_text())
    assert first["settings"]["rotate"] == "z=15" and first["settings"]["tool_point"] == "jaw-tip"
    assert first["frames"]["train"][0]["frame"] == "custom"
    assert "Recording frame" in (tmp_path / "first" / "report.html").read_text()
    assert cli.main(["optimize", log, "--arm", "right", "--settings", str(tmp_path / "first" / "result.json"),
                     "--out", str(tmp_path / "again")]) == 0
    again = json.loads((tmp_path / "again" / "result.json").read_text())
    np.testing.assert_allclose(again["frames"]["train"][0]["T_world_log"], first["frames"]["train"][0]["T_world_log"])
    assert again["arms"]["right"]["refined"]["exact"] == pytest.approx(first["arms"]["right"]["refined"]["exact"])
    T = np.array(first["frames"]["train"][0]["T_world_log"])
    (tmp_path / "T.json").write_text(json.dumps({"T_world_log": T.tolist()}))
    assert cli.main(["analyze", log, "--arm", "right", "--transform", str(tmp_path / "T.json"),
                     "--tool-point", "jaw-tip"]) == 0
    assert "frame: the given 4x4 transform" in capsys.readouterr().out
    assert cli.main(["analyze", log, "--frame", "auto", "--rotate", "z=1"]) == 2
    assert "give one of --frame, --rotate, --transform" in capsys.readouterr().err


def test_the_camera_frame_dvrk_example_walks_through_units_arms_and_frames(capsys):
    example = str(SAMPLE_LOGS / "camera_frame" / "dvrk_export.csv.gz")
    assert cli.main(["analyze", example]) == 2
    assert "--arm-map PSM1=right --arm-map PSM2=left" in capsys.readouterr().err
    arms = ["--arm-map", "PSM1=right", "--arm-map", "PSM2=left"]
    assert cli.main(["analyze", example, *arms]) == 2
    assert "--units mm" in capsys.readouterr().err
    assert cli.main(["analyze", example, *arms, "--units", "mm", "--frame", "world"]) == 0
    assert "looks like a camera-frame log: try --frame auto" in capsys.readouterr().err
    assert cli.main(["analyze", example, *arms, "--units", "mm"]) == 0
    captured = capsys.readouterr()
    assert "warning" not in captured.err and "frame: auto: estimated from the tool approach axes" in captured.out
    assert "outside: 0" in captured.out


@pytest.mark.slow
def test_optimize_prints_the_answer_first_and_answer_only_skips_the_surrogates(tmp_path, capsys):
    small = [str(SAMPLE_LOGS / "operator_a" / "train"), "--samples", "300", "--grid", "10", "--epochs", "3",
             "--arm", "left"]
    assert cli.main(["optimize", *small, "--answer-only", "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert out.index("answer (exact, ") < out.index("[left arm] exact answer (surrogates not run)")
    result = json.loads((tmp_path / "a" / "result.json").read_text())
    arm = result["arms"]["left"]
    assert arm["surrogates"] is False and arm["optimum"] is None and arm["regressors"] == {}
    assert "The surrogates were not run" in (tmp_path / "a" / "report.html").read_text()
    assert cli.main(["optimize", *small, "--out", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert out.index("answer (exact, ") < out.index("; the surrogates follow") < out.index("[left arm] best model: ")
    full = json.loads((tmp_path / "b" / "result.json").read_text())["arms"]["left"]
    assert full["surrogates"] is True and full["refined"]["exact"] >= arm["refined"]["exact"] - 1e-9
