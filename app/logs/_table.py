"""What the text readers share: decoding a (gzipped) file, a CSV table, numeric columns with
bad-cell bookkeeping, rotations checked in any of three forms, and :class:`FileRead`."""

from __future__ import annotations

import gzip
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from app.logs.recording import LogFormatError, Trajectory

QUATERNION_TOLERANCE = 0.01  # |‖q‖ - 1| above this is an error; below, normalised
#: What baseplace reads, as a refusal says it (app.logs's formats).
FORMATS_IN_WORDS = ("baseplace CSV (t, arm, x, y, z and an orientation), a dVRK CSV export (*_position_x … "
                    "columns), JIGSAWS kinematics (.txt), a CSV export of dVRK topics (PlotJuggler's), and ROS bags "
                    "(.mcap, .db3, .bag, or a bag folder); CSV and text may be gzipped")
#: The first bytes of files people upload by mistake.
_BINARY_KINDS = ((b"\x89PNG", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"), (b"%PDF", "a PDF document"),
                 (b"PK\x03\x04", "a zip archive (unzip it first)"), (b"GIF8", "a GIF image"))
ROTATION_TOLERANCE = 1e-3  # max |RᵀR - I| accepted for rotation matrices


@dataclass
class FileRead:
    """What a reader got from one file, in the log's own frame."""

    arms: dict[str, Trajectory]
    rows_read: int
    drop_reasons: dict[str, int]
    notes: list[str] = field(default_factory=list)
    format: str = ""
    world_frame: bool = False  # the file starts with '# frame: world'


def read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, gzip.BadGzipFile) as exc:
            raise LogFormatError(f"{path}: corrupt gzip data ({exc})") from exc
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        kind = next((what for magic, what in _BINARY_KINDS if raw.startswith(magic)), None)
        why = f"it is {kind}" if kind else f"it is not text: byte {exc.start} is not UTF-8"
        raise LogFormatError(f"{path}: not a recording baseplace reads ({why}). It reads {FORMATS_IN_WORDS}") \
            from exc


def declares_world_frame(text: str) -> bool:
    """A leading ``# frame: world`` comment says the poses are already in the world frame."""
    for line in text.splitlines():
        if not line.lstrip().startswith("#"):
            return False
        if line.lstrip("# ").strip().lower() == "frame: world":
            return True
    return False


def is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


class Rows:
    """Numeric columns of one file with bad-cell bookkeeping (line numbers are 1-based)."""

    def __init__(self, path: Path, frame: pd.DataFrame, line_numbers: np.ndarray, on_bad_row: str):
        self.path, self.frame, self.line_numbers, self.on_bad_row = path, frame, line_numbers, on_bad_row
        self.keep = np.ones(len(frame), dtype=bool)
        self.drop_reasons: dict[str, int] = {}

    def numbers(self, columns: list[str]) -> np.ndarray:
        out = np.empty((len(self.frame), len(columns)))
        for j, col in enumerate(columns):
            raw = self.frame[col]
            vals = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
            bad_text = np.isnan(vals) & ~raw.astype(str).str.strip().str.lower().isin(["nan", "+nan", "-nan"])
            self.reject(bad_text, f"non-numeric value in column {col!r}", lambda i: f"{raw.iloc[i]!r}")  # noqa: B023 (called at once)
            self.reject(~np.isfinite(vals) & ~bad_text, f"NaN or infinite value in column {col!r}",
                        lambda i: f"{raw.iloc[i]!r}")  # noqa: B023 (called at once)
            out[:, j] = np.where(np.isfinite(vals), vals, 0.0)
        return out

    def reject(self, bad: np.ndarray, reason: str, show=None) -> None:
        bad = bad & self.keep
        if not bad.any():
            return
        i = int(np.argmax(bad))
        if self.on_bad_row == "error":
            detail = f" ({show(i)})" if show else ""
            raise LogFormatError(f"{self.path}: line {self.line_numbers[i]}: {reason}{detail}")
        self.keep &= ~bad
        self.drop_reasons[reason] = self.drop_reasons.get(reason, 0) + int(bad.sum())


def csv_frame(path: Path, text: str) -> tuple[pd.DataFrame, int]:
    lines = text.splitlines()
    skip = 0
    while skip < len(lines) and (not lines[skip].strip() or lines[skip].lstrip().startswith("#")):
        skip += 1
    try:
        frame = pd.read_csv(io.StringIO("\n".join(lines[skip:])), dtype=str, keep_default_na=False,
                            skipinitialspace=True, on_bad_lines="error", engine="c")
    except pd.errors.ParserError as exc:
        raise LogFormatError(f"{path}: wrong number of columns ({exc})") from exc
    except pd.errors.EmptyDataError as exc:
        raise LogFormatError(f"{path}: empty file") from exc
    frame.columns = [str(c).strip() for c in frame.columns]
    if len(frame) == 0:
        raise LogFormatError(f"{path}: header only, no data rows")
    return frame, skip + 2  # the first data row's line number


def rotations(rows: Rows, kind: str, values: np.ndarray, columns: list[str]) -> np.ndarray:
    n = len(values)
    if kind == "quaternion":
        norm = np.linalg.norm(values, axis=1)
        rows.reject(np.abs(norm - 1.0) > QUATERNION_TOLERANCE,
                    f"quaternion ({', '.join(columns)}) is not unit norm", lambda i: f"norm {norm[i]:.4f}")
        q = values / np.where(norm > 0, norm, 1.0)[:, None]
        q[~rows.keep] = [0, 0, 0, 1]
        return Rotation.from_quat(q).as_matrix()
    if kind == "matrix":
        R = values.reshape(n, 3, 3)
        err = np.abs(R.transpose(0, 2, 1) @ R - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(R)
        rows.reject(det < 0, f"rotation matrix ({columns[0]} … {columns[-1]}) is a reflection (det < 0)",
                    lambda i: f"det {det[i]:.4f}")
        rows.reject(err > ROTATION_TOLERANCE, f"rotation matrix ({columns[0]} … {columns[-1]}) is not orthonormal",
                    lambda i: f"|RᵀR - I| = {err[i]:.2e}")
        R = R.copy()
        R[~rows.keep] = np.eye(3)
        return Rotation.from_matrix(R).as_matrix()  # projects away rounding in the log
    return Rotation.from_rotvec(values).as_matrix()
