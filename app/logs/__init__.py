"""Reading recorded end-effector poses (docs/api.md: "app.logs"; README: "Your own recordings").

``load(path)`` reads one file or a folder of files (concatenated, sorted by name) into a
:class:`Recording`: per arm (``"left"``, ``"right"``) the times, tool-point positions [m]
and rotation matrices, in the world frame. It is ``place(read(path))``: ``read`` gives the
log's own frame, ``place`` the world frame (:mod:`app.frames`: world, camera, auto, a
rotation or a 4 × 4 transform), and both record what they found (``notes``, ``warnings``).
Five formats are detected (CSV and text from their content, bags from the file or folder):

- ``baseplace``: CSV (optionally .gz) with columns ``t, arm, x, y, z`` and the orientation as
  ``qx, qy, qz, qw`` or ``r11 … r33`` (row-major) or ``rx, ry, rz`` (rotation vector, rad).
- ``dvrk``: wide CSV with per-arm column groups ``PSML_position_x … PSML_orientation_w``
  (``PSMR_`` for the right arm; ``PSM1_``/``PSM2_`` through ``arm_map``).
- ``jigsaws``: JIGSAWS kinematics ``.txt``, 76 numbers per frame, slave blocks = arms, 30 Hz.
- ``rosbag``: a dVRK ROS bag (ROS 1 ``.bag``, ROS 2 MCAP or sqlite3, a folder or the file;
  :mod:`~app.logs.rosbag`), which can fix the frame exactly and give the recorded set-up
  (``Recording.placements``).
- ``topics``: a bag exported to wide CSV (PlotJuggler's layout, ``<topic>/<field>`` columns;
  :mod:`~app.logs.topics_csv`), read as its bag.

Every problem raises :class:`LogFormatError` naming the file and, where it applies, the
line and column.

Tool points: baseplace models the dVRK ``measured_cp`` point (on the wrist-yaw axis). The
baseplace CSV and dVRK exports log that point; JIGSAWS logs the da Vinci API's tool tip,
whose offset from the wrist JIGSAWS does not document, so it is taken as the dVRK point
too. Logs of the jaw tip (AMBF-based simulators, some planners) need ``tool_point="jaw-tip"``.

The package: :mod:`~app.logs.recording` (the types), one reader module per format
(:mod:`~app.logs.baseplace_csv`, :mod:`~app.logs.dvrk_csv`, :mod:`~app.logs.jigsaws`,
:mod:`~app.logs.rosbag`, :mod:`~app.logs.topics_csv`), each giving a :class:`~app.logs._table.FileRead`;
:mod:`~app.logs.reading` (``read``, ``load``), :mod:`~app.logs.placement` (``place``) and
:mod:`~app.logs.segments` (``split``: one recording as segments, one per set-up). The bag
reader's parts: :mod:`~app.logs.bagfile` (the containers, streamed), :mod:`~app.logs.rosmsg`
(the messages, decoded many at a time), :mod:`~app.logs.timeline` (each topic's faults, the
topics onto the arm's samples), :mod:`~app.logs.instruments` (``tool_type``);
:mod:`app.bagwrite` (beside its users: the simulator, tests and benchmarks) writes bags.
"""

from app.logs.baseplace_csv import write as write_baseplace_csv
from app.logs.placement import place
from app.logs.reading import FORMATS, load, read
from app.logs.recording import (
    ARMS,
    TOOL_POINTS,
    LogFormatError,
    Recording,
    Trajectory,
    concatenate,
    tool_point_offset,
)
from app.logs.segments import split

__all__ = ["ARMS", "FORMATS", "TOOL_POINTS", "LogFormatError", "Recording", "Trajectory", "concatenate", "load",
           "place", "read", "split", "tool_point_offset", "write_baseplace_csv"]
