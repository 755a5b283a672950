"""Where the package's data files are: the drawn robot, report templates, sample recordings.

They are found through the installed package (importlib.resources), never through the
source tree, so a wheel installed anywhere works from any directory. The folders are the
project's top-level robots/, static/ and sample_logs/, shipped as app.robots, app.static and
app.sample_logs (pyproject.toml maps them); in an editable install they are those folders.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def _folder(package: str) -> Path:
    path = Path(str(resources.files(package)))
    if not path.is_dir():  # e.g. imported from a zip: the readers need real files
        raise RuntimeError(f"baseplace data folder {package} is not a directory on disk ({path}); "
                           "install the package with pip (not as a zip)")
    return path


ROBOTS = _folder("app.robots")
STATIC = _folder("app.static")
SAMPLE_LOGS = _folder("app.sample_logs")
URDF_PATH = ROBOTS / "psm.urdf"
