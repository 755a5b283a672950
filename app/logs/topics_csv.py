"""Wide CSV exports of dVRK ROS topics (PlotJuggler's layout, the usual bag → CSV route): one
column per message field, named ``<topic>/<field path>``, one row per time stamp, empty cells
where a topic has no message at that time.

The columns read, for ``<topic>`` = ``[<namespace>]/[SUJ/]PSM<n>/<kind>`` (``<kind>``:
``measured_cp``, ``local/measured_cp``, ``measured_js``), exactly as a bag's topics
(:mod:`app.logs.rosbag`):

- poses (``geometry_msgs/PoseStamped``): ``<topic>/pose/position/{x,y,z}`` and
  ``<topic>/pose/orientation/{x,y,z,w}``; or (``TransformStamped``, dVRK 2.0/2.1)
  ``<topic>/transform/translation/{x,y,z}`` and ``<topic>/transform/rotation/{x,y,z,w}``;
- joint values (``sensor_msgs/JointState``): ``<topic>/<joint>/position`` for the six joints,
  either naming scheme (``yaw`` … ``wrist_yaw`` or ``outer_yaw`` … ``outer_wrist_yaw``);
- time [s]: ``__time`` (PlotJuggler), else ``time``, ``timestamp`` or ``t``.

The topics then go through the bag reader's own assembly: time-aligned within 20 ms, and the
frame fixed exactly from what they hold (set-up joints, local poses or joint values).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from app.logs import rosbag
from app.logs._table import Rows, csv_frame
from app.logs.recording import LogFormatError
from app.logs.timeline import Series

_POSE_FIELDS = {"pose": ("pose/position/{}", "xyz", "pose/orientation/{}", "xyzw"),
                "transform": ("transform/translation/{}", "xyz", "transform/rotation/{}", "xyzw")}
# A column: its topic (checked against rosbag.TOPIC), then the message field.
_COLUMN = re.compile(r"^(?P<topic>.*?(?:local/measured_cp|measured_cp|measured_js))/(?P<field>.+)$")
TIME_COLUMNS = ("__time", "time", "timestamp", "t")


def looks_like(cells: list[str]) -> bool:
    """Whether a header's cells are topic columns of this layout."""
    return any(_topic_field(c) for c in cells)


def _topic_field(column: str) -> tuple[str, str] | None:
    """(topic, field) of a topic column, None for any other column."""
    m = _COLUMN.match(column)
    return (m["topic"], m["field"]) if m and rosbag.TOPIC.match(m["topic"]) else None


def read(path: Path, text: str, on_bad_row, arm_map, arm_models=None) -> rosbag.BagRead:
    frame, first = csv_frame(path, text)
    arm_map = rosbag.checked_arm_map(arm_map)
    columns: dict[str, dict[str, str]] = {}  # topic → field → column
    for c in frame.columns:
        if (tf := _topic_field(c)) is not None:
            columns.setdefault(tf[0], {})[tf[1]] = c
    time_col = next((c for c in frame.columns if c.lower() in TIME_COLUMNS), None)
    if time_col is None:
        raise LogFormatError(f"{path}: topic columns but no time column ({', '.join(TIME_COLUMNS)})")
    rows = Rows(path, frame, first + np.arange(len(frame)), on_bad_row)
    t = rows.numbers([time_col])[:, 0]
    series, found = {}, sorted(columns)
    for topic, fields in columns.items():
        if (fed := rosbag.feed(topic, arm_map)) is None:
            continue
        arm, kind = fed
        names, cols = _fields(path, topic, kind, fields)
        # A topic's rows are those where its cells are filled: each topic has its own stamps.
        filled = np.all([frame[c].str.strip() != "" for c in cols], axis=0)
        partial = np.any([frame[c].str.strip() != "" for c in cols], axis=0) & ~filled
        rows.reject(partial, f"{topic}: some of its columns empty in a row")
        sub = Rows(path, frame[filled & rows.keep], first + np.flatnonzero(filled & rows.keep), on_bad_row)
        values = sub.numbers(cols)
        keep = sub.keep
        for reason, n in sub.drop_reasons.items():
            rows.drop_reasons[reason] = rows.drop_reasons.get(reason, 0) + n
        t_ns = np.round(t[filled & rows.keep][keep] * 1e9).astype(np.int64)
        series[(arm, kind)] = Series(topic, t_ns, t_ns, values[keep], names)  # one clock: the export's
    if not any(kind in rosbag.KINDS for _, kind in series):
        raise rosbag.no_topics_error(path, arm_map, "the columns hold " + ", ".join(found))
    read_ = rosbag.assemble(path, series, arm_models)
    read_.drop_reasons = {**rows.drop_reasons, **read_.drop_reasons}
    read_.rows_read = len(frame)
    return read_


def _fields(path: Path, topic: str, kind: str, fields: dict) -> tuple[tuple | None, list[str]]:
    """(joint names or None, the columns in the order the bag reader's rows have)."""
    if kind.endswith("measured_js"):
        for scheme in rosbag.JOINT_NAMES.values():
            if all(f"{j}/position" in fields for j in scheme):
                return tuple(scheme), [fields[f"{j}/position"] for j in scheme]
        raise LogFormatError(f"{path}: {topic}: no <joint>/position column for each of the six joints "
                             f"({', '.join(rosbag.JOINT_NAMES['2.3'])} or {', '.join(rosbag.JOINT_NAMES['2.2'])}); "
                             f"it has {', '.join(sorted(fields))}")
    for p_fmt, p_axes, q_fmt, q_axes in _POSE_FIELDS.values():
        want = [p_fmt.format(a) for a in p_axes] + [q_fmt.format(a) for a in q_axes]
        if all(w in fields for w in want):
            return None, [fields[w] for w in want]
    raise LogFormatError(f"{path}: {topic}: expected pose/position/{{x,y,z}} and pose/orientation/{{x,y,z,w}} "
                         "(or transform/translation and transform/rotation) columns; it has "
                         + ", ".join(sorted(fields)))
