"""Recordings from the command line's paths, with every warning and dropped row said on stderr."""

from __future__ import annotations

import sys

from app import pipeline
from app.cli.options import CliError, read_options, warn


def load_logs(paths, args, options: dict, frame_of=None, models=None):
    """Recordings of all paths in one world frame: the first one placed by ``options`` (or
    into ``frame_of``'s frame), the others into the first one's; a bag read with ``models`` (arm →
    ArmModel, e.g. a --settings file's with the command line's; default: the command line's).
    Warnings go to stderr."""
    read = read_options(args, options["tool_point"])
    if models is not None:
        read["arm_models"] = dict(models)

    def said(rec, parts):
        if len(parts) > 1:
            print(f"{rec.source}: {len(parts)} set-ups, read as " + ", ".join(r.source for r in parts),
                  file=sys.stderr)
        if rec.drop_reasons:  # said, however few: nothing is dropped without a word
            print(f"{rec.source}: dropped " + "; ".join(f"{n} {why}" for why, n in rec.drop_reasons.items()),
                  file=sys.stderr)
        for r in parts:
            for w in r.warnings:
                warn(args, w)

    place = {k: options[k] for k in ("frame", "rotate", "transform")}
    return pipeline.load(paths, read, place, frame_of, getattr(args, "split_at_setup_change", False), said)


def setup_groups(recs, args) -> list[list]:
    """The recordings to take one at a time: each segment of a split recording on its own
    (each at its own recorded set-up), else all together."""
    if getattr(args, "split_at_setup_change", False) and len(recs) > 1:
        return [[r] for r in recs]
    return [recs]


def recorded_setup(recs) -> dict:
    """arm → Recording.placements entry, where one recording says where its arms were (a ROS
    bag); else empty (several recordings may come from several set-ups)."""
    return recs[0].placements if len(recs) == 1 and recs[0].rcm else {}


def trajectory_of(recs, arm):
    """One arm's trajectory over several recordings, laid end to end in time."""
    traj = pipeline.arm_trajectory(recs, arm)
    if traj is None:
        raise CliError(f"no recording has a {arm} arm (use --arm to pick another)")
    return traj
