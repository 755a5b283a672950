"""The command line's shared options and their values: logs, frames, arm models, workspace, settings."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app import frames, logs
from app.arm_model import ArmModel
from app.logs import ARMS
from app.settings import Settings
from app.workspace import Workspace


class CliError(Exception):
    """A user-facing failure: printed as one line, exit status 2."""


def path_arg(text: str) -> Path:
    return Path(text)


def arms_of(args) -> tuple[str, ...]:
    return ("left", "right") if args.arm == "both" else (args.arm,)


def warn(args, text: str) -> None:
    print(f"baseplace {args.command}: warning: {text}", file=sys.stderr, flush=True)


def add_log_options(p) -> None:
    p.add_argument("--units", choices=("m", "mm"), default="m", help="position units of the logs")
    p.add_argument("--format", choices=("baseplace", "dvrk", "jigsaws", "rosbag"), default=None,
                   help="skip detection")
    p.add_argument("--drop-bad-rows", action="store_true", help="drop rows with bad values instead of failing")
    p.add_argument("--arm-map", action="append", default=[], metavar="PREFIX=ARM",
                   help="dVRK column prefix or ROS bag namespace to arm, e.g. PSM1=right (repeatable; bags default "
                        "to the dVRK's usual PSM1=right, PSM2=left)")
    p.add_argument("--allow-masters", action="store_true",
                   help="accept master console (MTM) column groups as arms (they are the surgeon's hands, not PSMs)")
    p.add_argument("--split-at-setup-change", action="store_true",
                   help="read a recording whose set-up joints moved or whose instrument changed (a ROS bag) as "
                        "segments, one per set-up; score and replay then take each at its own recorded set-up")
    g = p.add_argument_group("recording frame (give at most one; default: world for files marked "
                             "'# frame: world', exact for ROS bags that fix it, else auto)")
    g.add_argument("--frame", choices=("world", "camera", "auto", "exact"), default=None,
                   help="world: as logged; camera: endoscope frame (up = -z); auto: estimated from the tool axes; "
                        "exact: from a ROS bag's set-up joints, local poses or joint values")
    g.add_argument("--rotate", default=None, metavar="AXIS=DEG,...",
                   help="rotations about world axes in the order written, e.g. x=-90,z=90")
    g.add_argument("--transform", type=path_arg, default=None, metavar="FILE",
                   help="JSON file with a 4x4 log-to-world matrix (translations in metres)")
    p.add_argument("--tool-point", default=None, metavar="dvrk|jaw-tip|OFFSET",
                   help="the logged point: dvrk (measured_cp, default), jaw-tip, or an offset [m] along tool z")
    g = p.add_argument_group("arm and instrument (default: the Classic PSM with the Classic large needle driver "
                             "400006, or what a ROS bag's tool_type and motion tell; `baseplace instruments` lists "
                             "them)")
    g.add_argument("--arm-type", default=None, metavar="[ARM=]classic|si",
                   help="the PSM generation, for both arms or per arm, e.g. si or left=si,right=classic")
    g.add_argument("--instrument", default=None, metavar="[ARM=]MODEL",
                   help="the instrument by model number or name, for both arms or per arm, e.g. 420006 or "
                        "left=420006,right=420172")
    g.add_argument("--dvrk-config", nargs="+", action="append", default=[], metavar="FILE",
                   help="[left|right] ARM.json TOOL.json: the lab's own dVRK kinematic and tool files (both arms "
                        "when no arm is named; repeatable)")


def per_arm_values(text: str | None, option: str) -> dict:
    """{arm: value} of "VALUE" (both arms) or "left=V,right=W"."""
    if text is None:
        return {}
    out = {}
    for item in text.split(","):
        arm, sep, value = item.strip().rpartition("=")
        if not sep:
            out.update({a: value for a in ARMS})
        elif arm in ARMS and value:
            out[arm] = value
        else:
            raise CliError(f"{option} expects VALUE or left=VALUE,right=VALUE, got {item!r}")
    return out


def models_from_args(args) -> dict:
    """arm → app.arm_model.ArmModel of the arms the command line sets (--arm-type, --instrument,
    --dvrk-config); empty when it sets none."""

    types = per_arm_values(getattr(args, "arm_type", None), "--arm-type")
    tools = per_arm_values(getattr(args, "instrument", None), "--instrument")
    files = {}
    for item in getattr(args, "dvrk_config", None) or []:
        arms, paths = (item[:1], item[1:]) if item[0] in ARMS else (ARMS, item)
        if len(paths) != 2:
            raise CliError(f"--dvrk-config expects [left|right] ARM.json TOOL.json, got {' '.join(item)}")
        for arm in arms:
            files[arm] = paths
    out = {}
    for arm in ARMS:
        if arm in files:
            if arm in types or arm in tools:
                raise CliError(f"{arm} arm: give --dvrk-config or --arm-type/--instrument, not both")
            out[arm] = ArmModel.from_dvrk(*map(Path, files[arm]))
        elif arm in types or arm in tools:
            out[arm] = ArmModel.of(types.get(arm, "classic"), tools.get(arm))
    return out


def frame_options(args) -> dict:
    """logs.load keyword arguments of the frame options on the command line."""
    given = [f"--{k}" for k in ("frame", "rotate", "transform") if getattr(args, k) is not None]
    if len(given) > 1:
        raise CliError(f"give one of --frame, --rotate, --transform, not {' and '.join(given)}")
    return {"frame": args.frame, "rotate": args.rotate,
            "transform": frames.read_transform(args.transform) if args.transform else None,
            "tool_point": tool_point_arg(args.tool_point) if args.tool_point is not None else "dvrk"}


def tool_point_arg(text: str):
    try:
        return float(text)
    except ValueError:
        return text  # a convention name, checked by the reader


def add_workspace_options(p) -> None:
    p.add_argument("--workspace-center", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "Z"))
    p.add_argument("--workspace-size", type=float, nargs=3, default=(0.2, 0.1, 0.1), metavar=("SX", "SY", "SZ"))
    p.add_argument("--voxel", type=float, default=0.02, help="voxel edge [m]")


def read_options(args, tool_point) -> dict:
    """logs.read keyword arguments of the reading options on the command line."""
    arm_map = None
    if args.arm_map:
        arm_map = {}
        for item in args.arm_map:
            prefix, _, arm = item.partition("=")
            if not prefix or arm not in logs.ARMS:
                raise CliError(f"--arm-map expects PREFIX=left or PREFIX=right, got {item!r}")
            arm_map[prefix] = arm
    return {"format": args.format, "units": args.units, "tool_point": tool_point, "arm_map": arm_map,
            "on_bad_row": "drop" if args.drop_bad_rows else "error", "allow_masters": args.allow_masters,
            "arm_models": models_from_args(args)}


def workspace_of(args):
    return Workspace(tuple(args.workspace_center), tuple(args.workspace_size), args.voxel)


def settings_from_args(args):
    base = Settings.load(args.settings) if args.settings else Settings()
    changes = {}
    for key in ("alpha", "samples", "grid", "seed", "base_z", "voxel"):
        v = getattr(args, key, None)
        if v is not None:
            changes[key] = v
    if args.epochs is not None:
        changes["mlp_epochs"] = args.epochs
    if getattr(args, "pair", None) is not None:
        changes["pair"] = args.pair
    if getattr(args, "clearance", None) is not None:
        changes["clearance"] = None if args.clearance == "off" else args.clearance
    if getattr(args, "port_separation", None) is not None:
        changes["port_separation"] = args.port_separation
    if getattr(args, "tolerance", None) is not None:
        changes["tolerance_levels"] = args.tolerance
    if getattr(args, "robust", None) is not None:
        changes["robust_radius"], changes["robust_theta_deg"] = args.robust[0] / 100, args.robust[1]
    if getattr(args, "weighting", None) is not None:
        changes["weighting"] = args.weighting
    if args.workspace_center is not None:
        changes["workspace_center"] = args.workspace_center
    if args.workspace_size is not None:
        changes["workspace_size"] = args.workspace_size
    frame = frame_options(args)
    if any(frame[k] is not None for k in ("frame", "rotate", "transform")):  # the command line wins
        changes.update(frame=frame["frame"], rotate=frame["rotate"],
                       transform=None if frame["transform"] is None else frame["transform"].tolist())
    if args.tool_point is not None:
        changes["tool_point"] = frame["tool_point"]
    models = models_from_args(args)
    if models:  # the command line wins, arm by arm
        changes["arm_models"] = {**base.arm_models, **models}
    return base.replace(**changes) if changes else base


def add_optimize_options(p) -> None:
    p.add_argument("--arm", choices=("left", "right", "both"), default="both")
    p.add_argument("--alpha", type=float, default=None, help="weight of unvisited voxels (default 0.5)")
    p.add_argument("--samples", type=int, default=None, help="random bases scored for the dataset (default 20000)")
    p.add_argument("--grid", type=int, default=None, help="grid points per axis (default 80: 512,000 bases)")
    p.add_argument("--epochs", type=int, default=None, help="MLP epochs")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--base-z", type=float, default=None, help="RCM height [m]")
    p.add_argument("--voxel", type=float, default=None, help="voxel edge [m]")
    p.add_argument("--workspace-center", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"))
    p.add_argument("--workspace-size", type=float, nargs=3, default=None, metavar=("SX", "SY", "SZ"))
    p.add_argument("--settings", type=path_arg, default=None, help="settings JSON (or a result.json) to start from")
    p.add_argument("--pair", action=argparse.BooleanOptionalAction, default=None,
                   help="place both arms together under the clearance and port constraints (default: on when "
                        "both arms are optimised)")
    p.add_argument("--clearance", type=clearance_arg, default=None, metavar="M",
                   help="minimum clearance between the arms outside the patient [m] (default 0.01; 'off')")
    p.add_argument("--port-separation", type=float, default=None, metavar="M",
                   help="minimum distance between the two ports [m] (default 0.08; 0: off)")
    p.add_argument("--tolerance", type=levels_arg, default=None, metavar="LEVELS",
                   help="report how far off each placement may be with its score within these fractions of the "
                        "best, e.g. '0.01,0.02' or '1%%,2%%' (default 1 %% and 2 %%)")
    p.add_argument("--robust", type=cart_error_arg, default=None, metavar="R_CM,THETA_DEG",
                   help="the cart error the recommendation is robust to: every constraint holds with the cart up "
                        "to R_CM cm and ±THETA_DEG° off, its worst exact score highest (default '1,5'; '0,0': a "
                        "placement as exact as you can)")
    add_weighting_option(p, default=None)
    p.add_argument("--answer-only", action="store_true",
                   help="only the exact answer (seconds): skip the paper's surrogates (Table I, surrogate optimum, "
                        "test-task comparison)")
    p.add_argument("--out", type=path_arg, default=path_arg("out"))
    add_log_options(p)


def add_weighting_option(p, default) -> None:
    p.add_argument("--weighting", choices=("voxel", "time"), default=default,
                   help="how a visited representative pose counts: 'voxel' (the paper: 1 each, the default) or "
                        "'time' (by its share of the recording's time)")


def levels_arg(text: str) -> list[float]:
    try:
        return [float(v.strip().rstrip("%")) / (100 if v.strip().endswith("%") else 1) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected fractions like 0.01,0.02 or 1%,2%, got {text!r}") from None


def cart_error_arg(text: str) -> tuple[float, float]:
    try:
        r, t = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected R_CM,THETA_DEG such as 1,5, got {text!r}") from None
    return r, t


def clearance_arg(text: str):
    if text.strip().lower() in ("off", "none"):
        return "off"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres or 'off', got {text!r}") from None
