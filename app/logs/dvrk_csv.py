"""The dVRK's wide CSV export: per-arm column groups ``PSML_position_x … PSML_orientation_w``
(``PSMR_`` for the right arm; ``PSM1_``/``PSM2_`` through ``arm_map``), an optional time
column. Master (MTM) groups are refused as arms unless asked for."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.logs._table import FileRead, Rows, csv_frame, rotations
from app.logs.recording import ARMS, JIGSAWS_RATE_HZ, LogFormatError, Trajectory


def read(path: Path, text: str, on_bad_row, arm_map, allow_masters) -> FileRead:
    frame, first = csv_frame(path, text)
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
    rows = Rows(path, frame, first + np.arange(len(frame)), on_bad_row)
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
        found[arm_map[prefix]] = (rows.numbers(pcols), rotations(rows, "quaternion", rows.numbers(qcols), qcols))
    keep = rows.keep
    arms = {name: Trajectory(t[keep], p[keep], R[keep]) for name, (p, R) in found.items()}
    return FileRead(arms, len(frame), rows.drop_reasons, notes)
