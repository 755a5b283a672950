"""Command line: readable output, one-line errors with exit status 2, no tracebacks."""

import json

from app import cli
from app.resources import SAMPLE_LOGS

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
