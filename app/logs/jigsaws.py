"""JIGSAWS kinematics ``.txt``: 76 numbers per frame at 30 Hz; the slave (PSM) blocks are the
arms. JIGSAWS logs the da Vinci API's tool tip, whose offset from the wrist it does not
document, so it is taken as the dVRK point."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from app.logs._table import FileRead, Rows, rotations
from app.logs.recording import JIGSAWS_RATE_HZ, LogFormatError, Trajectory


def read(path: Path, text: str, on_bad_row) -> FileRead:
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
    rows = Rows(path, frame, np.array([n for n, _ in good]), on_bad_row)
    arms = {}
    for name, block in (("left", 2), ("right", 3)):  # blocks: MTML, MTMR, PSML (slave left), PSMR
        c0 = 19 * block
        cols = [f"c{c0 + j + 1}" for j in range(12)]
        vals = rows.numbers(cols)
        R = rotations(rows, "matrix", vals[:, 3:12], cols[3:12])
        arms[name] = (vals[:, :3], R)
    keep = rows.keep
    t = np.arange(len(frame)) / JIGSAWS_RATE_HZ
    reasons = dict(rows.drop_reasons)
    if dropped_cols:
        reasons["lines without 76 columns"] = dropped_cols
    return FileRead({k: Trajectory(t[keep], p[keep], R[keep]) for k, (p, R) in arms.items()}, len(lines), reasons)
