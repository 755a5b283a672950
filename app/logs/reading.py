"""Reading recordings in their own (log) frame: :func:`read` a file or a folder, with the
format detected from the content; :func:`load` = :func:`read` then
:func:`app.logs.placement.place`."""

from __future__ import annotations

import functools
from dataclasses import replace
from pathlib import Path

import numpy as np

from app.logs import baseplace_csv, dvrk_csv, jigsaws, rosbag, topics_csv
from app.logs._table import FORMATS_IN_WORDS, FileRead, declares_world_frame, is_number, read_text
from app.logs.placement import place
from app.logs.recording import ARMS, LogFormatError, Recording, Trajectory, concatenate, tool_point_offset

FORMATS = ("baseplace", "dvrk", "jigsaws", "rosbag", "topics")
MAX_EXTENT_M = 2.0  # a recording larger than this is not in metres
MIN_EXTENT_M = 0.005  # a recording smaller than this (after units) is not in those units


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
    progress=None,
    arm_models: dict | None = None,
) -> Recording:
    """Read a recording (a file, or a folder whose recordings are concatenated) into the
    world frame: :func:`read`, then :func:`place`. See those for the options."""
    rec = read(path, format=format, units=units, tool_point=tool_point, on_bad_row=on_bad_row, arm_map=arm_map,
               allow_masters=allow_masters, progress=progress, arm_models=arm_models)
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
    progress=None,
    arm_models: dict | None = None,
) -> Recording:
    """Read a recording in its own (log) frame.

    format: one of ``FORMATS`` or None to detect. units: ``"m"`` or ``"mm"``.
    tool_point: the logged point's convention, ``"dvrk"`` (``measured_cp``, the default),
    ``"jaw-tip"``, or an offset [m] along tool z beyond the dVRK point; poses are converted
    to the dVRK point. on_bad_row: ``"error"`` (default) or ``"drop"`` rows with isolated
    bad values (counted in the result). arm_map: prefix → arm for dVRK exports, default
    ``{"PSML": "left", "PSMR": "right"}``, and namespace → arm for ROS bags
    (:mod:`app.logs.rosbag`, default ``{"PSM1": "right", "PSM2": "left"}``); master (MTM)
    groups are refused as arms unless ``allow_masters``. progress: for a ROS bag, a callable
    given the fraction read, or None for a bar on stderr when it is a terminal. arm_models: arm →
    the app.arm_model.ArmModel the user gave; a bag's joint values are read with it (and checked
    against it), else with the model the bag tells (app.logs.instruments.choose): the recording's
    ``models``.
    """
    if format is not None and format not in FORMATS:
        raise LogFormatError(f"unknown format {format!r}; expected one of {', '.join(FORMATS)}")
    if units not in ("m", "mm"):
        raise LogFormatError(f"units must be 'm' or 'mm', got {units!r}")
    if on_bad_row not in ("error", "drop"):
        raise LogFormatError(f"on_bad_row must be 'error' or 'drop', got {on_bad_row!r}")
    offset = tool_point_offset(tool_point)
    parts, source, bag = _read_parts(Path(path), format, units, on_bad_row, arm_map, allow_masters, progress,
                                     arm_models)
    arms: dict[str, list] = {}
    for part in parts:
        for name, traj in part.arms.items():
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
        for reason, n in part.drop_reasons.items():
            drop_reasons[reason] = drop_reasons.get(reason, 0) + n
    notes = list(dict.fromkeys(n for p in parts for n in p.notes))
    return Recording(
        arms=merged,
        source=source,
        format=parts[0].format if len({p.format for p in parts}) == 1 else "mixed",
        transform=np.eye(4),
        transform_note="the log's own frame",
        rows_read=sum(p.rows_read for p in parts),
        rows_dropped=sum(drop_reasons.values()),
        drop_reasons=drop_reasons,
        marked_world=all(p.world_frame for p in parts),
        tool_point=tool_point,
        notes=notes,
        warnings=warnings + (bag.warnings if bag is not None else []),
        rcm=bag.rcm if bag is not None else {},
        up_log=bag.up_log if bag is not None else None,
        frame_source=bag.source if bag is not None else "",
        instruments=bag.instruments if bag is not None else {},
        samples=bag.samples if bag is not None else {},
        models=bag.models if bag is not None else {},
    )


def _read_parts(path: Path, format, units, on_bad_row, arm_map, allow_masters, progress, arm_models):
    """The parts of a recording as read, each in its own frame: (parts, the source in words, the
    bag's BagRead or None): a bag, a topics CSV, or the log files of a file or folder."""
    bag = None
    if format == "rosbag" or (format is None and rosbag.is_bag(path)):
        if not path.exists():
            raise LogFormatError(f"{path}: no such file or folder")
        if units != "m":
            raise LogFormatError(f"{path}: ROS bags are in metres (REP 103); drop units={units!r}")
        bag = rosbag.read(path, arm_map=arm_map, progress=progress, arm_models=arm_models)
        files, source, parts = [path], str(path), [bag]
    elif path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and _looks_like_log(p))
        if not files:
            raise LogFormatError(f"{path}: folder holds no .csv, .csv.gz or .txt recordings")
        source = str(path)
    elif path.is_file():
        files, source = [path], str(path)
    else:
        raise LogFormatError(f"{path}: no such file or folder")

    if bag is None:
        parts = [_read_file(f, format, on_bad_row, arm_map, allow_masters, arm_models) for f in files]
        topics = [f for f, p in zip(files, parts) if isinstance(p, rosbag.BagRead)]
        if topics and len(files) > 1:  # its frame and set-up are its own: one recording, not a part of one
            raise LogFormatError(f"{source}: {topics[0].name} is a topics CSV (a bag's export); read it on its own, "
                                 "not in a folder with other recordings")
        if topics:
            if units != "m":
                raise LogFormatError(f"{source}: ROS topics are in metres (REP 103); drop units={units!r}")
            bag = parts[0]
    return parts, source, bag


def _looks_like_log(p: Path) -> bool:
    name = p.name.lower()
    return name.endswith((".csv", ".csv.gz", ".txt"))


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


def _detect(path: Path, text: str) -> str:
    first = next((ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")), None)
    if first is None:
        raise LogFormatError(f"{path}: empty file")
    cells = [c.strip().lower() for c in first.split(",")]
    if topics_csv.looks_like([c.strip() for c in first.split(",")]):
        return "topics"
    if {"x", "y", "z"} <= set(cells):
        return "baseplace"
    if any(c.endswith("_position_x") for c in cells):
        return "dvrk"
    fields = first.split()
    if len(fields) > 1 and all(is_number(f) for f in fields):
        return "jigsaws"
    raise LogFormatError(f"{path}: unknown format: line 1 is none of the headers or numbers baseplace reads. It reads "
                         f"{FORMATS_IN_WORDS}")


def _read_file(path: Path, format, on_bad_row, arm_map, allow_masters, arm_models=None) -> FileRead:
    text = read_text(path)
    fmt = format or _detect(path, text)
    if not text.strip():
        raise LogFormatError(f"{path}: empty file")
    reader = {"baseplace": baseplace_csv.read, "jigsaws": jigsaws.read,
              "dvrk": functools.partial(dvrk_csv.read, arm_map=arm_map, allow_masters=allow_masters),
              "topics": functools.partial(topics_csv.read, arm_map=arm_map, arm_models=arm_models)}[fmt]
    return replace(reader(path, text, on_bad_row), format=fmt, world_frame=declares_world_frame(text))
