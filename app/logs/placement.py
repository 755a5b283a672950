"""Placing a recording in the world frame: :func:`place`, with the frame named, estimated
(:mod:`app.frames`), given as a rotation or a transform, or taken from another recording."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from app import checks, frames
from app.logs.recording import LogFormatError, Recording, Trajectory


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
            mode = frame or ("world" if rec.marked_world else "exact" if rec.up_log is not None else "auto")
            if mode not in frames.FRAMES:
                raise LogFormatError(f"frame must be one of {', '.join(frames.FRAMES)}, got {mode!r}")
            if mode == "exact":
                if rec.up_log is None:
                    raise LogFormatError(f"{rec.source}: frame 'exact' needs a ROS bag with each arm's local pose, "
                                         "joint values or set-up joints; this recording has none")
                ports = {arm: np.median(T[:, :3, 3], axis=0) for arm, T in rec.rcm.items()}
                T = frames.centred(frames.exact(rec.up_log, ports, rec.arms), rec.arms)
                note = (f"exact ({rec.frame_source}): up from "
                        + ("the patient cart" if rec.frame_source == "setup joints" else "the arms' remote centres")
                        + ", left/right from the ports; the data centre sits at the world origin")
            elif mode == "world":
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
    rcm = {arm: np.einsum("ij,njk->nik", T, T_rcm) for arm, T_rcm in rec.rcm.items()}
    placed = replace(rec, arms=arms, transform=np.asarray(T, dtype=float), transform_note=note, frame=mode,
                     estimate=estimate, warnings=list(rec.warnings), rcm=rcm,
                     up_log=None if rec.up_log is None else T[:3, :3] @ rec.up_log)
    placed.warnings += checks.recording_warnings(placed)
    return placed
