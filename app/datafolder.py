"""A folder of recordings on the server's disk (``baseplace serve --data DIR``): what it holds,
listed (:meth:`DataFolder.entries`), and a path in it resolved (:meth:`DataFolder.resolve`),
never one that leads outside it: an absolute path, a ``..`` or a link out is refused.

The entries are the recordings :func:`app.logs.read` opens: ROS bags (files, and bag
folders as one entry), CSV and text logs, and folders that hold several logs (read as one
recording, laid end to end). Hidden files and folders are left out, and links whose target
lies outside the folder are neither listed nor followed.
"""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath, PureWindowsPath

from app.logs import bagfile

MAX_ENTRIES = 2000
MAX_DEPTH = 6
LOG_SUFFIXES = (".csv", ".csv.gz", ".txt")


class DataFolderError(ValueError):
    """A path refused or not found in the data folder; the message says which and why."""


class DataFolder:
    """The recordings under one folder. root: an existing folder."""

    def __init__(self, root):
        root = Path(root).expanduser()
        if not root.is_dir():
            raise DataFolderError(f"--data {root}: no such folder")
        self.root = root.resolve()
        self.truncated = False  # the last listing stopped at MAX_ENTRIES

    def entries(self) -> list[str]:
        """Relative paths (``/``-separated; a folder's ends with ``/``) of the recordings, sorted."""
        out: list[str] = []
        self.truncated = False
        for here, dirs, files in os.walk(self.root, followlinks=False):
            rel = Path(here).relative_to(self.root)
            dirs[:] = sorted(d for d in dirs if not d.startswith(".") and len(rel.parts) < MAX_DEPTH)
            here_path = Path(here)
            if here_path != self.root and bagfile.is_bag(here_path):
                out.append(rel.as_posix() + "/")  # a bag folder is one recording: not its storage files
                dirs[:] = []
                continue
            logs = [f for f in sorted(files) if not f.startswith(".") and self._inside(here_path / f)
                    and (f.lower().endswith(LOG_SUFFIXES) or bagfile.is_bag(here_path / f))]
            if here_path != self.root and sum(f.lower().endswith(LOG_SUFFIXES) for f in logs) > 1:
                out.append(rel.as_posix() + "/")  # several logs: read together as one recording
            out += [(rel / f).as_posix() for f in logs]
            if len(out) >= MAX_ENTRIES:
                self.truncated = True
                break
        return sorted(out[:MAX_ENTRIES])

    def _inside(self, path: Path) -> bool:
        try:
            return path.resolve().is_relative_to(self.root)
        except OSError:
            return False

    def resolve(self, relative: str) -> Path:
        """The path of a recording in the folder, given as the entries write it. Raises
        DataFolderError for an absolute path, a ``..`` part, a link out, or nothing there."""
        text = str(relative).strip()
        if not text:
            raise DataFolderError("no path given")
        posix, windows = PurePosixPath(text), PureWindowsPath(text)
        if posix.is_absolute() or windows.is_absolute() or windows.drive or text.startswith(("~", "\\")):
            raise DataFolderError(f"{text}: refused, an absolute path; give a path inside {self.root.name}/")
        if ".." in posix.parts or ".." in windows.parts:
            raise DataFolderError(f"{text}: refused, '..' would lead out of {self.root.name}/")
        path = self.root / posix
        if not self._inside(path):
            raise DataFolderError(f"{text}: refused, it is a link that leads out of {self.root.name}/")
        if not path.exists():
            raise DataFolderError(f"{text}: no such file or folder in {self.root.name}/")
        return path.resolve()
