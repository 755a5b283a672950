"""The product's own files: written so that a crash never leaves a truncated file that
looks complete, and JSON read with errors that say where.

Every file the product writes (result.json, PNGs, report.html, CSVs, the URDF) goes through
:func:`write_atomic`: the data goes to a temporary file in the same folder, is flushed to
disk, and is then renamed over the target (``os.replace`` is atomic on POSIX and Windows).
Readers see the old file or the new one, never half of one.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path


def write_atomic(path, data: bytes | str) -> Path:
    """Write ``data`` (bytes, or text as UTF-8) to ``path`` atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    # Same folder, so the rename never crosses file systems; a hidden name, so a folder
    # listing during the write shows no half-written file under a real name.
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        with open(tmp, "xb") as f:  # "x": never clobber; permissions follow the umask
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_json(path, what: str):
    """The JSON in ``path``, or a ValueError naming the file, and the line and column."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None


def json_default(o):
    """json.dumps ``default`` for numpy arrays and scalars."""
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
