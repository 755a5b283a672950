"""Reading recorded end-effector poses (DESIGN.md §2, §6).

``load(path)`` reads one file or a folder of files (concatenated, sorted by name) into a
:class:`Recording`: per arm (``"left"``, ``"right"``) the times, tool-point positions [m]
and rotation matrices, in the world frame. Three formats are detected from content:

- ``baseplace``: CSV (optionally .gz) with columns ``t, arm, x, y, z`` and the orientation as
  ``qx, qy, qz, qw`` or ``r11 … r33`` (row-major) or ``rx, ry, rz`` (rotation vector, rad).
- ``dvrk``: wide CSV with per-arm column groups ``PSML_position_x … PSML_orientation_w``
  (``PSMR_`` for the right arm; ``PSM1_``/``PSM2_`` through ``arm_map``).
- ``jigsaws``: JIGSAWS kinematics ``.txt``, 76 numbers per frame, slave blocks = arms, 30 Hz.

Every problem raises :class:`LogFormatError` naming the file and, where it applies, the
line and column.
"""

from __future__ import annotations

import gzip
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from app.files import write_atomic

ARMS = ("left", "right")
FORMATS = ("baseplace", "dvrk", "jigsaws")
QUATERNION_TOLERANCE = 0.01  # |‖q‖ - 1| above this is an error; below, normalised
ROTATION_TOLERANCE = 1e-3  # max |RᵀR - I| accepted for rotation matrices
MAX_EXTENT_M = 2.0  # a recording larger than this is not in metres
JIGSAWS_RATE_HZ = 30.0
_ORIENTATION_COLUMNS = {
    "quaternion": ["qx", "qy", "qz", "qw"],
    "matrix": [f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)],
    "rotvec": ["rx", "ry", "rz"],
}


class LogFormatError(ValueError):
    """A recording that cannot be read; the message says where and why."""


@dataclass
class Trajectory:
    """One arm's tool-point poses: t (n,) [s], positions (n, 3) [m], rotations (n, 3, 3)."""

    t: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class Recording:
    arms: dict[str, Trajectory]
    source: str
    format: str
    transform: np.ndarray  # (4, 4) log frame → world, as applied
    transform_note: str
    rows_read: int
    rows_dropped: int = 0
    drop_reasons: dict[str, int] = field(default_factory=dict)

    def arm(self, name: str) -> Trajectory:
        if name not in ARMS:
            raise ValueError(f"arm must be one of {ARMS}, got {name!r}")
        if name not in self.arms:
            have = ", ".join(self.arms) or "none"
            raise ValueError(f"{self.source} has no {name} arm (it has: {have})")
        return self.arms[name]

    def summary(self) -> str:
        arms = ", ".join(f"{k}: {len(v)} poses" for k, v in self.arms.items())
        dropped = ""
        if self.rows_dropped:
            why = ", ".join(f"{n} {r}" for r, n in self.drop_reasons.items())
            dropped = f"; dropped {self.rows_dropped} rows ({why})"
        return f"{self.source} [{self.format}]: {self.rows_read} rows read, {arms}{dropped}; frame: {self.transform_note}"


# --------------------------------------------------------------------------- entry point


def load(
    path,
    *,
    format: str | None = None,
    units: str = "m",
    transform=None,
    on_bad_row: str = "error",
    arm_map: dict[str, str] | None = None,
) -> Recording:
    """Read a recording (a file, or a folder whose recordings are concatenated).

    format: one of ``FORMATS`` or None to detect. units: ``"m"`` or ``"mm"``.
    transform: None to translate the data centre (mean position) onto the world origin
    (files marked ``# frame: world`` are kept as they are); ``"identity"`` to keep the log
    frame; or a (4, 4) rigid transform log → world. The transform never depends on the
    workspace: moving the workspace box moves the analysed window, not the data, so a
    result's settings reproduce it. on_bad_row: ``"error"`` (default) or ``"drop"`` rows with
    isolated bad values (counted in the result). arm_map: prefix → arm for dVRK
    exports, default ``{"PSML": "left", "PSMR": "right"}``.
    """
    if format is not None and format not in FORMATS:
        raise LogFormatError(f"unknown format {format!r}; expected one of {', '.join(FORMATS)}")
    if units not in ("m", "mm"):
        raise LogFormatError(f"units must be 'm' or 'mm', got {units!r}")
    if on_bad_row not in ("error", "drop"):
        raise LogFormatError(f"on_bad_row must be 'error' or 'drop', got {on_bad_row!r}")
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and _looks_like_log(p))
        if not files:
            raise LogFormatError(f"{path}: folder holds no .csv, .csv.gz or .txt recordings")
        source = str(path)
    elif path.is_file():
        files, source = [path], str(path)
    else:
        raise LogFormatError(f"{path}: no such file or folder")

    parts = [_read_file(f, format, on_bad_row, arm_map) for f in files]
    arms: dict[str, list] = {}
    for part in parts:
        for name, traj in part["arms"].items():
            arms.setdefault(name, []).append(traj)
    merged = {
        name: Trajectory(
            t=_concat_times([tr.t for tr in trs]),
            positions=np.concatenate([tr.positions for tr in trs]),
            rotations=np.concatenate([tr.rotations for tr in trs]),
        )
        for name, trs in arms.items()
    }
    merged = {k: merged[k] for k in ARMS if k in merged and len(merged[k])}
    if not merged:
        raise LogFormatError(f"{source}: no poses left to read")
    scale = 1e-3 if units == "mm" else 1.0
    for traj in merged.values():
        traj.positions = traj.positions * scale
    _check_extent(merged, source)
    if transform is None and all(p["world_frame"] for p in parts):
        transform = "identity"
    T, note = _resolve_transform(transform, merged, source)
    for traj in merged.values():
        traj.positions = traj.positions @ T[:3, :3].T + T[:3, 3]
        traj.rotations = T[:3, :3] @ traj.rotations
    drop_reasons: dict[str, int] = {}
    for part in parts:
        for reason, n in part["drop_reasons"].items():
            drop_reasons[reason] = drop_reasons.get(reason, 0) + n
    return Recording(
        arms=merged,
        source=source,
        format=parts[0]["format"] if len({p["format"] for p in parts}) == 1 else "mixed",
        transform=T,
        transform_note=note,
        rows_read=sum(p["rows_read"] for p in parts),
        rows_dropped=sum(drop_reasons.values()),
        drop_reasons=drop_reasons,
    )


def _looks_like_log(p: Path) -> bool:
    name = p.name.lower()
    return name.endswith((".csv", ".csv.gz", ".txt"))


def _concat_times(ts: list[np.ndarray]) -> np.ndarray:
    """Times of consecutive recordings laid end to end, so t stays increasing."""
    out, offset = [], 0.0
    for t in ts:
        if len(t) == 0:
            continue
        shifted = t - t[0] + offset
        out.append(shifted)
        offset = shifted[-1] + (np.median(np.diff(t)) if len(t) > 1 else 1 / JIGSAWS_RATE_HZ)
    return np.concatenate(out) if out else np.zeros(0)


def _check_extent(arms: dict[str, Trajectory], source: str) -> None:
    allp = np.concatenate([a.positions for a in arms.values()])
    extent = float(np.max(allp.max(axis=0) - allp.min(axis=0)))
    if extent > MAX_EXTENT_M:
        raise LogFormatError(
            f"{source}: positions span {extent:.1f} units, implausible for metres; "
            "if the log is in millimetres, pass units='mm' (CLI: --units mm)"
        )


def _resolve_transform(transform, arms, source):
    if transform is None:
        data_center = np.concatenate([a.positions for a in arms.values()]).mean(axis=0)
        T = np.eye(4)
        T[:3, 3] = -data_center
        return T, "translated by ({:+.4f}, {:+.4f}, {:+.4f}) m so the data centre sits at the world origin".format(*T[:3, 3])
    if isinstance(transform, str):
        if transform != "identity":
            raise LogFormatError(f"transform must be None, 'identity' or a 4x4 matrix, got {transform!r}")
        return np.eye(4), "identity (the log is in the world frame)"
    T = np.asarray(transform, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise LogFormatError(f"{source}: transform must be a finite 4x4 matrix, got shape {T.shape}")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0 or np.any(T[3] != [0, 0, 0, 1]):
        raise LogFormatError(f"{source}: transform is not a rigid transform (rotation + translation)")
    return T, "given 4x4 transform log → world"


# --------------------------------------------------------------------------- one file


def _read_text(path: Path) -> str:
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
        raise LogFormatError(f"{path}: not a text file (byte {exc.start} is not UTF-8)") from exc


def _detect(path: Path, text: str) -> str:
    first = next((ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")), None)
    if first is None:
        raise LogFormatError(f"{path}: empty file")
    cells = [c.strip().lower() for c in first.split(",")]
    if {"x", "y", "z"} <= set(cells):
        return "baseplace"
    if any(c.endswith("_position_x") for c in cells):
        return "dvrk"
    fields = first.split()
    if len(fields) > 1 and all(_is_number(f) for f in fields):
        return "jigsaws"
    raise LogFormatError(
        f"{path}: unknown format (line 1 is neither a baseplace CSV header with t, arm, x, y, z, "
        "a dVRK export header with *_position_x columns, nor JIGSAWS numbers)"
    )


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _read_file(path: Path, format, on_bad_row, arm_map) -> dict:
    text = _read_text(path)
    fmt = format or _detect(path, text)
    if not text.strip():
        raise LogFormatError(f"{path}: empty file")
    reader = {"baseplace": _read_baseplace, "dvrk": _read_dvrk, "jigsaws": _read_jigsaws}[fmt]
    result = reader(path, text, on_bad_row, arm_map)
    result["format"] = fmt
    result["world_frame"] = _declares_world_frame(text)
    return result


def _declares_world_frame(text: str) -> bool:
    """A leading ``# frame: world`` comment says the poses are already in the world frame."""
    for line in text.splitlines():
        if not line.lstrip().startswith("#"):
            return False
        if line.lstrip("# ").strip().lower() == "frame: world":
            return True
    return False


class _Rows:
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
            self.reject(bad_text, f"non-numeric value in column {col!r}", lambda i: f"{raw.iloc[i]!r}")
            self.reject(~np.isfinite(vals) & ~bad_text, f"NaN or infinite value in column {col!r}",
                        lambda i: f"{raw.iloc[i]!r}")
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


def _csv_frame(path: Path, text: str) -> tuple[pd.DataFrame, int]:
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


def _rotations(rows: _Rows, kind: str, values: np.ndarray, columns: list[str]) -> np.ndarray:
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


def _read_baseplace(path: Path, text: str, on_bad_row, arm_map) -> dict:
    frame, first = _csv_frame(path, text)
    cols = {c.lower(): c for c in frame.columns}
    missing = [c for c in ("t", "arm", "x", "y", "z") if c not in cols]
    if missing:
        raise LogFormatError(f"{path}: missing column(s) {', '.join(missing)}")
    kind = next((k for k, names in _ORIENTATION_COLUMNS.items() if all(n in cols for n in names)), None)
    if kind is None:
        raise LogFormatError(f"{path}: no orientation columns (need qx, qy, qz, qw or r11 … r33 or rx, ry, rz)")
    rows = _Rows(path, frame, first + np.arange(len(frame)), on_bad_row)
    arm = frame[cols["arm"]].astype(str).str.strip().str.lower().to_numpy()
    rows.reject(~np.isin(arm, ARMS), "arm label is neither 'left' nor 'right'", lambda i: repr(arm[i]))
    t = rows.numbers([cols["t"]])[:, 0]
    pos = rows.numbers([cols["x"], cols["y"], cols["z"]])
    ocols = [cols[n] for n in _ORIENTATION_COLUMNS[kind]]
    R = _rotations(rows, kind, rows.numbers(ocols), ocols)
    keep = rows.keep
    arms = {
        name: Trajectory(t[keep & (arm == name)], pos[keep & (arm == name)], R[keep & (arm == name)])
        for name in ARMS
        if np.any(keep & (arm == name))
    }
    return {"arms": arms, "rows_read": len(frame), "drop_reasons": rows.drop_reasons}


def _read_dvrk(path: Path, text: str, on_bad_row, arm_map) -> dict:
    frame, first = _csv_frame(path, text)
    arm_map = arm_map or {"PSML": "left", "PSMR": "right"}
    for prefix, arm in arm_map.items():
        if arm not in ARMS:
            raise LogFormatError(f"arm_map: {prefix} maps to {arm!r}, expected 'left' or 'right'")
    prefixes = sorted({c[: -len("_position_x")] for c in frame.columns if c.endswith("_position_x")})
    unmapped = [p for p in prefixes if p not in arm_map]
    if unmapped and not any(p in arm_map for p in prefixes):
        raise LogFormatError(
            f"{path}: column groups {', '.join(unmapped)} are not mapped to arms; "
            f"pass arm_map, e.g. {{'{unmapped[0]}': 'left'}} (CLI: --arm-map {unmapped[0]}=left)"
        )
    rows = _Rows(path, frame, first + np.arange(len(frame)), on_bad_row)
    time_col = next((c for c in frame.columns if c.lower() in ("time", "timestamp", "t")), None)
    t = rows.numbers([time_col])[:, 0] if time_col else np.arange(len(frame)) / JIGSAWS_RATE_HZ
    found = {}
    for prefix in prefixes:
        if prefix not in arm_map:
            continue
        pcols = [f"{prefix}_position_{a}" for a in "xyz"]
        qcols = [f"{prefix}_orientation_{a}" for a in "xyzw"]
        missing = [c for c in pcols + qcols if c not in frame.columns]
        if missing:
            raise LogFormatError(f"{path}: column group {prefix} lacks {', '.join(missing)}")
        found[arm_map[prefix]] = (rows.numbers(pcols), _rotations(rows, "quaternion", rows.numbers(qcols), qcols))
    keep = rows.keep
    arms = {name: Trajectory(t[keep], p[keep], R[keep]) for name, (p, R) in found.items()}
    return {"arms": arms, "rows_read": len(frame), "drop_reasons": rows.drop_reasons}


def _read_jigsaws(path: Path, text: str, on_bad_row, arm_map) -> dict:
    lines = [(i + 1, ln.split()) for i, ln in enumerate(text.splitlines()) if ln.strip()]
    for lineno, fields in lines:
        if len(fields) != 76:
            if on_bad_row == "error" or len(fields) == 0:
                raise LogFormatError(f"{path}: line {lineno}: {len(fields)} columns, JIGSAWS kinematics has 76")
    good = [(n, f) for n, f in lines if len(f) == 76]
    dropped_cols = len(lines) - len(good)
    if not good:
        raise LogFormatError(f"{path}: no line with 76 columns")
    frame = pd.DataFrame([f for _, f in good], columns=[f"c{j + 1}" for j in range(76)])
    rows = _Rows(path, frame, np.array([n for n, _ in good]), on_bad_row)
    arms = {}
    for name, block in (("left", 2), ("right", 3)):  # blocks: MTML, MTMR, PSML (slave left), PSMR
        c0 = 19 * block
        cols = [f"c{c0 + j + 1}" for j in range(12)]
        vals = rows.numbers(cols)
        R = _rotations(rows, "matrix", vals[:, 3:12], cols[3:12])
        arms[name] = (vals[:, :3], R)
    keep = rows.keep
    t = np.arange(len(frame)) / JIGSAWS_RATE_HZ
    reasons = dict(rows.drop_reasons)
    if dropped_cols:
        reasons["lines without 76 columns"] = dropped_cols
    return {
        "arms": {k: Trajectory(t[keep], p[keep], R[keep]) for k, (p, R) in arms.items()},
        "rows_read": len(lines),
        "drop_reasons": reasons,
    }


def write_baseplace_csv(path, arms: dict[str, Trajectory], decimals: int = 5, comments=()) -> Path:
    """Write trajectories as a baseplace CSV (gzip when the name ends in .gz), quaternion form.

    comments: lines written first as ``# …``; ``"frame: world"`` marks world-frame poses.
    """
    frames = []
    for name, traj in arms.items():
        q = Rotation.from_matrix(traj.rotations).as_quat()
        q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)  # one hemisphere: smaller files, same rotations
        frames.append(pd.DataFrame({
            "t": np.round(traj.t, 4), "arm": name,
            "x": traj.positions[:, 0], "y": traj.positions[:, 1], "z": traj.positions[:, 2],
            "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3],
        }))
    df = pd.concat(frames).sort_values(["t", "arm"], kind="stable")
    text = "".join(f"# {c}\n" for c in comments)
    text += df.to_csv(index=False, float_format=f"%.{decimals}f", lineterminator="\n")
    if str(path).endswith(".gz"):
        return write_atomic(path, gzip.compress(text.encode(), compresslevel=9, mtime=0))
    return write_atomic(path, text)
