"""The baseplace CSV (optionally .gz): columns ``t, arm, x, y, z`` and the orientation as
``qx, qy, qz, qw`` or ``r11 … r33`` (row-major) or ``rx, ry, rz`` (rotation vector, rad); a
leading ``# frame: world`` marks world-frame poses. :func:`read` one, :func:`write` one."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from app.files import write_atomic
from app.logs._table import FileRead, Rows, csv_frame, rotations
from app.logs.recording import ARMS, LogFormatError, Trajectory

ORIENTATION_COLUMNS = {
    "quaternion": ["qx", "qy", "qz", "qw"],
    "matrix": [f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)],
    "rotvec": ["rx", "ry", "rz"],
}


def read(path: Path, text: str, on_bad_row) -> FileRead:
    frame, first = csv_frame(path, text)
    cols = {c.lower(): c for c in frame.columns}
    missing = [c for c in ("t", "arm", "x", "y", "z") if c not in cols]
    if missing:
        raise LogFormatError(f"{path}: missing column(s) {', '.join(missing)}")
    kind = next((k for k, names in ORIENTATION_COLUMNS.items() if all(n in cols for n in names)), None)
    if kind is None:
        raise LogFormatError(f"{path}: no orientation columns (need qx, qy, qz, qw or r11 … r33 or rx, ry, rz)")
    rows = Rows(path, frame, first + np.arange(len(frame)), on_bad_row)
    arm = frame[cols["arm"]].astype(str).str.strip().str.lower().to_numpy()
    rows.reject(~np.isin(arm, ARMS), "arm label is neither 'left' nor 'right'", lambda i: repr(arm[i]))
    t = rows.numbers([cols["t"]])[:, 0]
    pos = rows.numbers([cols["x"], cols["y"], cols["z"]])
    ocols = [cols[n] for n in ORIENTATION_COLUMNS[kind]]
    R = rotations(rows, kind, rows.numbers(ocols), ocols)
    keep = rows.keep
    arms = {
        name: Trajectory(t[keep & (arm == name)], pos[keep & (arm == name)], R[keep & (arm == name)])
        for name in ARMS
        if np.any(keep & (arm == name))
    }
    return FileRead(arms, len(frame), rows.drop_reasons)



def write(path, arms: dict[str, Trajectory], decimals: int = 5, comments=()) -> Path:
    """Write trajectories as a baseplace CSV (gzip when the name ends in .gz), quaternion form.

    comments: lines written first as ``# …``; ``"frame: world"`` marks world-frame poses.
    """
    tables = []
    for name, traj in arms.items():
        q = Rotation.from_matrix(traj.rotations).as_quat()
        q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)  # one hemisphere: smaller files, same rotations
        tables.append(pd.DataFrame({
            "t": np.round(traj.t, 4), "arm": name,
            "x": traj.positions[:, 0], "y": traj.positions[:, 1], "z": traj.positions[:, 2],
            "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3],
        }))
    df = pd.concat(tables).sort_values(["t", "arm"], kind="stable")
    text = "".join(f"# {c}\n" for c in comments)
    text += df.to_csv(index=False, float_format=f"%.{decimals}f", lineterminator="\n")
    if str(path).endswith(".gz"):
        return write_atomic(path, gzip.compress(text.encode(), compresslevel=9, mtime=0))
    return write_atomic(path, text)
