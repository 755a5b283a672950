"""Reading recorded end-effector poses (docs/api.md: "app.logs"; README: "Your own recordings").

``load(path)`` reads one file or a folder of files (concatenated, sorted by name) into a
:class:`Recording`: per arm (``"left"``, ``"right"``) the times, tool-point positions [m]
and rotation matrices, in the world frame. It is ``place(read(path))``: ``read`` gives the
log's own frame, ``place`` the world frame (:mod:`app.frames`: world, camera, auto, a
rotation or a 4 × 4 transform), and both record what they found (``notes``, ``warnings``).
Three formats are detected from content:

- ``baseplace``: CSV (optionally .gz) with columns ``t, arm, x, y, z`` and the orientation as
  ``qx, qy, qz, qw`` or ``r11 … r33`` (row-major) or ``rx, ry, rz`` (rotation vector, rad).
- ``dvrk``: wide CSV with per-arm column groups ``PSML_position_x … PSML_orientation_w``
  (``PSMR_`` for the right arm; ``PSM1_``/``PSM2_`` through ``arm_map``).
- ``jigsaws``: JIGSAWS kinematics ``.txt``, 76 numbers per frame, slave blocks = arms, 30 Hz.

Every problem raises :class:`LogFormatError` naming the file and, where it applies, the
line and column.

Tool points: baseplace models the dVRK ``measured_cp`` point (on the wrist-yaw axis). The
baseplace CSV and dVRK exports log that point; JIGSAWS logs the da Vinci API's tool tip,
whose offset from the wrist JIGSAWS does not document, so it is taken as the dVRK point
too. Logs of the jaw tip (AMBF-based simulators, some planners) need ``tool_point="jaw-tip"``.
"""

from __future__ import annotations

import functools
import gzip
import io
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from app import checks, frames
from app import kinematics as kin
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
    """One arm's tool-point poses: t (n,) [s], positions (n, 3) [m], rotations (n, 3, 3).

    breaks: indices of the samples where a new recording starts (recordings of a folder are
    laid end to end in time): the motion is not continuous across them.
    """

    t: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    breaks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    def __len__(self) -> int:
        return len(self.t)


#: Tool-point conventions: how far along the tool z axis [m] the logged point lies beyond the
#: dVRK ``measured_cp`` point, which is on the wrist-yaw axis and is what baseplace models
#: (LARGE_NEEDLE_DRIVER_400006: its tooltip offset is a pure rotation). AMBF-based
#: simulators and some planners log the jaw tip instead, 10.2 mm further along tool z.
TOOL_POINTS = {"dvrk": 0.0, "jaw-tip": kin.JAW_LENGTH}
MIN_EXTENT_M = 0.005  # a recording smaller than this (after units) is not in those units


@dataclass
class Recording:
    """Poses of one or more log files, per arm, in the frame that ``frame`` names.

    ``read`` gives the log's own frame (``frame == "log"``); ``place`` (and ``load``) the
    world frame, with ``transform`` (4 × 4, log → world) as applied and ``transform_note``
    saying how it was chosen. ``notes`` are facts about the reading (e.g. times assumed);
    ``warnings`` plausibility problems (:func:`app.checks.recording_warnings`).
    """

    arms: dict[str, Trajectory]
    source: str
    format: str
    transform: np.ndarray  # (4, 4) log frame → world, as applied
    transform_note: str
    rows_read: int
    rows_dropped: int = 0
    drop_reasons: dict[str, int] = field(default_factory=dict)
    frame: str = "log"  # log, world, camera, auto, custom, transform, or "frame of <source>"
    marked_world: bool = False  # every file starts with '# frame: world'
    estimate: frames.FrameEstimate | None = None
    tool_point: str | float = "dvrk"
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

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
        notes = "".join(f"; {n}" for n in self.notes)
        return (f"{self.source} [{self.format}]: {self.rows_read} rows read, {arms}{dropped}{notes}; "
                f"frame: {self.transform_note}")

    def frame_info(self) -> dict:
        """What result.json records of the frame: enough to see and redo what was done."""
        return {"source": self.source, "frame": self.frame, "note": self.transform_note,
                "T_world_log": np.round(self.transform, 9).tolist(), "tool_point": self.tool_point,
                "estimate": self.estimate.to_dict() if self.estimate is not None else None}


# --------------------------------------------------------------------------- entry points


def load(
    path,
    *,
    format: str | None = None,
    units: str = "m",
    frame: str | None = None,
    rotate=None,
    transform=None,
    frame_of: Recording | None = None,
    tool_point: str | float = "dvrk",
    on_bad_row: str = "error",
    arm_map: dict[str, str] | None = None,
    allow_masters: bool = False,
) -> Recording:
    """Read a recording (a file, or a folder whose recordings are concatenated) into the
    world frame: :func:`read`, then :func:`place`. See those for the options."""
    rec = read(path, format=format, units=units, tool_point=tool_point, on_bad_row=on_bad_row, arm_map=arm_map,
               allow_masters=allow_masters)
    return place(rec, frame=frame, rotate=rotate, transform=transform, frame_of=frame_of)


def read(
    path,
    *,
    format: str | None = None,
    units: str = "m",
    tool_point: str | float = "dvrk",
    on_bad_row: str = "error",
    arm_map: dict[str, str] | None = None,
    allow_masters: bool = False,
) -> Recording:
    """Read a recording in its own (log) frame.

    format: one of ``FORMATS`` or None to detect. units: ``"m"`` or ``"mm"``.
    tool_point: the logged point's convention, ``"dvrk"`` (``measured_cp``, the default),
    ``"jaw-tip"``, or an offset [m] along tool z beyond the dVRK point; poses are converted
    to the dVRK point. on_bad_row: ``"error"`` (default) or ``"drop"`` rows with isolated
    bad values (counted in the result). arm_map: prefix → arm for dVRK exports, default
    ``{"PSML": "left", "PSMR": "right"}``; master (MTM) groups are refused as arms unless
    ``allow_masters``.
    """
    if format is not None and format not in FORMATS:
        raise LogFormatError(f"unknown format {format!r}; expected one of {', '.join(FORMATS)}")
    if units not in ("m", "mm"):
        raise LogFormatError(f"units must be 'm' or 'mm', got {units!r}")
    if on_bad_row not in ("error", "drop"):
        raise LogFormatError(f"on_bad_row must be 'error' or 'drop', got {on_bad_row!r}")
    offset = tool_point_offset(tool_point)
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

    parts = [_read_file(f, format, on_bad_row, arm_map, allow_masters) for f in files]
    arms: dict[str, list] = {}
    for part in parts:
        for name, traj in part["arms"].items():
            arms.setdefault(name, []).append(traj)
    merged = {name: concatenate(trs) for name, trs in arms.items()}
    merged = {k: merged[k] for k in ARMS if k in merged and len(merged[k])}
    if not merged:
        raise LogFormatError(f"{source}: no poses left to read")
    scale = 1e-3 if units == "mm" else 1.0
    for traj in merged.values():
        # Positions onto the dVRK tool point, which the kinematics model.
        traj.positions = traj.positions * scale - offset * traj.rotations[:, :, 2]
    warnings = _check_extent(merged, source, units)
    drop_reasons: dict[str, int] = {}
    for part in parts:
        for reason, n in part["drop_reasons"].items():
            drop_reasons[reason] = drop_reasons.get(reason, 0) + n
    notes = list(dict.fromkeys(n for p in parts for n in p.get("notes", ())))
    return Recording(
        arms=merged,
        source=source,
        format=parts[0]["format"] if len({p["format"] for p in parts}) == 1 else "mixed",
        transform=np.eye(4),
        transform_note="the log's own frame",
        rows_read=sum(p["rows_read"] for p in parts),
        rows_dropped=sum(drop_reasons.values()),
        drop_reasons=drop_reasons,
        marked_world=all(p["world_frame"] for p in parts),
        tool_point=tool_point,
        notes=notes,
        warnings=warnings,
    )


def tool_point_offset(tool_point) -> float:
    """The offset [m] along tool z of a tool-point convention (see ``TOOL_POINTS``)."""
    if isinstance(tool_point, str):
        if tool_point not in TOOL_POINTS:
            raise LogFormatError(f"tool_point must be one of {', '.join(TOOL_POINTS)} or an offset in metres, "
                                 f"got {tool_point!r}")
        return TOOL_POINTS[tool_point]
    if isinstance(tool_point, bool) or not isinstance(tool_point, (int, float)) or not abs(tool_point) <= 0.05:
        raise LogFormatError(f"tool_point offset must be a number of metres within ±0.05, got {tool_point!r}")
    return float(tool_point)


def place(rec: Recording, *, frame: str | None = None, rotate=None, transform=None,
          frame_of: Recording | None = None) -> Recording:
    """The recording moved into the world frame (a new Recording; ``rec`` is unchanged).

    Give at most one of:
    - frame: ``"world"``, ``"camera"`` or ``"auto"`` (:mod:`app.frames`); None (default):
      ``"world"`` if every file is marked ``# frame: world``, else ``"auto"``;
    - rotate: rotations about named world axes (``"x=-90,z=90"``) or a (3, 3) rotation,
      about the data centre;
    - transform: a (4, 4) rigid transform log → world, used as it is;
    - frame_of: another (placed) recording whose transform to use, e.g. a training
      recording for its held-out test recording.
    Except for ``"world"``, a transform and frame_of, the data centre lands on the world
    origin. The transform never depends on the workspace.
    """
    if rec.frame != "log":
        raise ValueError(f"{rec.source} is already placed ({rec.frame}); place the recording read()")
    given = [k for k, v in (("frame", frame), ("rotate", rotate), ("transform", transform), ("frame_of", frame_of))
             if v is not None]
    if len(given) > 1:
        raise LogFormatError(f"give one of frame, rotate, transform, frame_of, not {' and '.join(given)}")
    estimate = None
    try:
        if frame_of is not None:
            T, mode = frame_of.transform, f"frame of {frame_of.source}"
            note = f"the frame of {frame_of.source} ({frame_of.frame})"
        elif transform is not None:
            T, mode, note = frames.check_rigid(transform), "transform", "the given 4x4 transform (log → world)"
        elif rotate is not None:
            R = frames.parse_rotations(rotate) if isinstance(rotate, str) else np.asarray(rotate, dtype=float)
            frames.check_rigid(np.block([[R, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]), "rotate")
            T, mode = frames.centred(R, rec.arms), "custom"
            what = rotate if isinstance(rotate, str) else "the given rotation"
            note = f"rotated by {what} about the data centre, which sits at the world origin"
        else:
            mode = frame or ("world" if rec.marked_world else "auto")
            if mode not in frames.FRAMES:
                raise LogFormatError(f"frame must be one of {', '.join(frames.FRAMES)}, got {mode!r}")
            if mode == "world":
                T = np.eye(4)
                note = ("world frame as marked in the file ('# frame: world')" if rec.marked_world
                        else "taken as the world frame (frame='world'), unmoved")
            else:
                estimate = frames.estimate(rec.arms) if mode == "auto" else frames.camera(rec.arms)
                if mode == "auto" and estimate.ambiguous:  # keep the orientation: never invent one
                    T = frames.centred(np.eye(3), rec.arms)
                else:
                    T = frames.centred(estimate.R_world_log, rec.arms)
                head = "auto: " if mode == "auto" else "camera convention (world up = −z_camera): "
                note = head + estimate.note() + "; the data centre sits at the world origin"
    except frames.FrameError as exc:
        raise LogFormatError(f"{rec.source}: {exc}") from None
    arms = {name: Trajectory(t.t, t.positions @ T[:3, :3].T + T[:3, 3], T[:3, :3] @ t.rotations, t.breaks)
            for name, t in rec.arms.items()}
    placed = replace(rec, arms=arms, transform=np.asarray(T, dtype=float), transform_note=note, frame=mode,
                     estimate=estimate, warnings=list(rec.warnings))
    placed.warnings += checks.recording_warnings(placed)
    return placed


def _looks_like_log(p: Path) -> bool:
    name = p.name.lower()
    return name.endswith((".csv", ".csv.gz", ".txt"))


def concatenate(trajectories) -> Trajectory:
    """Trajectories laid end to end in time (t stays increasing, one sample interval between
    them), with a break where each one starts."""
    ts, offset = [], 0.0
    for tr in trajectories:
        t = np.asarray(tr.t, dtype=float)
        if len(t) == 0:
            ts.append(t)
            continue
        shifted = t - t[0] + offset
        ts.append(shifted)
        offset = shifted[-1] + (np.median(np.diff(t)) if len(t) > 1 else 1 / JIGSAWS_RATE_HZ)
    lengths = [len(tr.t) for tr in trajectories]
    starts = np.cumsum([0] + lengths[:-1])
    inner = [np.asarray(tr.breaks, dtype=int) + s for tr, s in zip(trajectories, starts)]
    breaks = np.unique(np.concatenate([*inner, starts[1:]]).astype(int))
    return Trajectory(t=np.concatenate(ts) if ts else np.zeros(0),
                      positions=np.concatenate([tr.positions for tr in trajectories]),
                      rotations=np.concatenate([tr.rotations for tr in trajectories]),
                      breaks=breaks[(breaks > 0) & (breaks < sum(lengths))])


def _check_extent(arms: dict[str, Trajectory], source: str, units: str) -> list[str]:
    """An error for a recording too large for metres; a warning for one too small for its units."""
    allp = np.concatenate([a.positions for a in arms.values()])
    extent = float(np.max(allp.max(axis=0) - allp.min(axis=0)))
    if extent > MAX_EXTENT_M:
        raise LogFormatError(
            f"{source}: positions span {extent:.1f} units, implausible for metres; "
            "if the log is in millimetres, pass units='mm' (CLI: --units mm)"
        )
    if extent < MIN_EXTENT_M:
        hint = ("if the log is in metres, drop units='mm' (CLI: --units mm)" if units == "mm"
                else "every pose lands in one voxel")
        return [f"{source}: the positions span only {extent * 1000:.2f} mm, implausibly small for a surgical "
                f"recording in {'millimetres' if units == 'mm' else 'metres'}: {hint}"]
    return []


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


def _read_file(path: Path, format, on_bad_row, arm_map, allow_masters) -> dict:
    text = _read_text(path)
    fmt = format or _detect(path, text)
    if not text.strip():
        raise LogFormatError(f"{path}: empty file")
    reader = {"baseplace": _read_baseplace, "jigsaws": _read_jigsaws,
              "dvrk": functools.partial(_read_dvrk, arm_map=arm_map, allow_masters=allow_masters)}[fmt]
    result = reader(path, text, on_bad_row)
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


def _read_baseplace(path: Path, text: str, on_bad_row) -> dict:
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


def _read_dvrk(path: Path, text: str, on_bad_row, arm_map, allow_masters) -> dict:
    frame, first = _csv_frame(path, text)
    arm_map = arm_map or {"PSML": "left", "PSMR": "right"}
    for prefix, arm in arm_map.items():
        if arm not in ARMS:
            raise LogFormatError(f"arm_map: {prefix} maps to {arm!r}, expected 'left' or 'right'")
    prefixes = sorted({c[: -len("_position_x")] for c in frame.columns if c.endswith("_position_x")})
    if not prefixes:
        raise LogFormatError(f"{path}: the columns are not the dVRK export layout (no <ARM>_position_x … "
                             "<ARM>_orientation_w column groups); drop the format to detect it from the content")
    masters = [p for p in prefixes if p in arm_map and p.upper().startswith("MTM")]
    if masters and not allow_masters:
        raise LogFormatError(
            f"{path}: {', '.join(masters)} {'is a' if len(masters) == 1 else 'are'} master console (MTM) column "
            "group(s): the surgeon's hands, not a patient-side arm; baseplace places PSMs. Map the PSM groups "
            f"({', '.join(p for p in prefixes if p.upper().startswith('PSM')) or 'none in this file'}); to analyse "
            "master poses anyway, pass allow_masters=True (CLI: --allow-masters)")
    unmapped = [p for p in prefixes if p not in arm_map]
    if unmapped and not any(p in arm_map for p in prefixes):
        psm = [p for p in unmapped if p.upper().startswith("PSM")]
        if not psm:
            raise LogFormatError(f"{path}: no patient-side (PSM) column groups, only {', '.join(unmapped)}; "
                                 "baseplace places PSMs")
        if {"PSM1", "PSM2"} <= set(psm):
            example, why = {"PSM1": "right", "PSM2": "left"}, "the dVRK's usual assignment; check yours"
        else:
            example, why = dict(zip(psm, ("left", "right"))), "check which arm is which"
        cli = " ".join(f"--arm-map {k}={v}" for k, v in example.items())
        raise LogFormatError(f"{path}: column groups {', '.join(psm)} are not mapped to arms; pass arm_map, e.g. "
                             f"{example} (CLI: {cli}; {why})")
    rows = _Rows(path, frame, first + np.arange(len(frame)), on_bad_row)
    time_col = next((c for c in frame.columns if c.lower() in ("time", "timestamp", "t")), None)
    notes = []
    if time_col:
        t = rows.numbers([time_col])[:, 0]
    else:
        t = np.arange(len(frame)) / JIGSAWS_RATE_HZ
        notes.append(f"no time column: samples taken as {JIGSAWS_RATE_HZ:g} Hz")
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
    return {"arms": arms, "rows_read": len(frame), "drop_reasons": rows.drop_reasons, "notes": notes}


def _read_jigsaws(path: Path, text: str, on_bad_row) -> dict:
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
