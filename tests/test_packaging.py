"""The wheel carries everything the product needs, and the code finds it through the package.

A full install of the wheel into a fresh virtual environment (with its dependencies) is in
.ci/run; here the wheel is built and unpacked, and run from outside the checkout.
"""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out),
                    str(ROOT)], check=True, capture_output=True, text=True)
    (path,) = out.glob("baseplace-*.whl")
    return path


@pytest.mark.slow
def test_wheel_holds_every_module_and_data_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {f"app/{p.relative_to(ROOT / 'app')}" for p in (ROOT / "app").rglob("*.py")}
    data = {"robots": ["psm.urdf"], "static": ["report_template.html", "report.css"], "sample_logs": ["README.md"]}
    for folder, files in data.items():
        expected |= {f"app/{folder}/{f}" for f in files}
    logs = sorted((ROOT / "sample_logs").rglob("*.csv.gz"))
    assert len(logs) >= 48
    expected |= {f"app/sample_logs/{p.relative_to(ROOT / 'sample_logs')}" for p in logs}
    missing = sorted(expected - names)
    assert not missing, f"missing from the wheel: {missing[:10]}"
    assert "app/dashboard/server.py" in names


@pytest.mark.slow
def test_unpacked_wheel_runs_from_another_directory(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    # PYTHONPATH comes before the editable install's finder, so this imports the unpacked wheel.
    env = {**os.environ, "PYTHONPATH": str(site)}
    probe = subprocess.run(
        [sys.executable, "-c", "import app, app.resources as r; print(app.__file__); print(r.URDF_PATH); "
                               "print(r.SAMPLE_LOGS)"],
        cwd=elsewhere, env=env, capture_output=True, text=True, check=True)
    lines = probe.stdout.split()
    assert all(line.startswith(str(site)) for line in lines), probe.stdout
    assert Path(lines[1]).is_file()
    run = subprocess.run([sys.executable, "-m", "app.cli", "score", "--x", "-0.02", "--y", "0.03",
                          "--theta-deg", "-30"], cwd=elsewhere, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "reachable:" in run.stdout and "score (α = 0.5):" in run.stdout
