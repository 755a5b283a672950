"""The README's Python example runs as printed, from outside the checkout."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


@pytest.mark.slow
def test_the_readme_python_example_runs_and_prints_both_arms(tmp_path):
    code = re.search(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S).group(1)
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    for arm in ("left", "right"):
        assert re.search(rf"^{arm}: X -?\d+\.\d cm, Y -?\d+\.\d cm, Θ -?\d+\.\d°$", out.stdout, re.M), out.stdout
