"""The command line's parsers, light: no stage of the pipeline is imported to parse a command or
print its help (those load only for the command that runs, in :func:`app.cli.main`)."""

from __future__ import annotations

from app.cli.options import (
    add_log_options,
    add_optimize_options,
    add_weighting_option,
    add_workspace_options,
    path_arg,
)

#: command → the module of app.cli that runs it (its ``cmd_<command>``).
COMMANDS = {
    "urdf": "inspecting",
    "instruments": "inspecting",
    "score": "inspecting",
    "analyze": "inspecting",
    "simulate": "inspecting",
    "optimize": "optimizing",
    "compare": "optimizing",
    "replay": "replaying",
    "study": "serving",
    "serve": "serving",
}
#: The kernel sets (app.scoring.KERNEL_SETS) of the commands that score many bases or samples:
#: they start compiling at once, beside the imports and the reading, and wait for all of them
#: before their first score, so that a first run caches every kernel it compiled and a second
#: compiles none. ``score`` (one base) needs none.
KERNELS = {
    "optimize": ("bases", "poses", "clearance"),
    "compare": ("bases", "poses", "clearance"),
    "replay": ("poses", "clearance"),
}


def add_parsers(sub) -> None:
    """Every command's parser."""
    for group in (_inspecting, _optimizing, _replaying, _serving):
        group(sub)


def _inspecting(sub) -> None:
    """The urdf, instruments, score, analyze, simulate commands' parsers."""
    p = sub.add_parser("urdf", help="regenerate robots/psm.urdf from the kinematics")
    p.add_argument("--out", type=path_arg, default=None)

    p = sub.add_parser("instruments", help="the dVRK arms and instruments baseplace models, from the dVRK's own list")

    p = sub.add_parser("score", help="exact score and reachability of one base placement")
    p.add_argument("logs", nargs="*", type=path_arg, help="recordings (default: sample operator_a, training logs)")
    p.add_argument("--arm", choices=("left", "right", "both"), default="both")
    add_workspace_options(p)
    add_log_options(p)
    p.add_argument("--x", type=float, default=None, help="base X [m] (default: the middle of each arm's range)")
    p.add_argument("--y", type=float, default=None, help="base Y [m] (default: the middle of each arm's range)")
    p.add_argument("--theta-deg", type=float, default=None,
                   help="base yaw Θ [deg] (default: the middle of each arm's range)")
    p.add_argument("--base-z", type=float, default=None,
                   help="RCM height [m] (default: the recorded one for a bag's set-up, else 0.13)")
    p.add_argument("--alpha", type=float, default=0.5, help="weight of unvisited voxels, 0…1")
    add_weighting_option(p, default="voxel")

    p = sub.add_parser("analyze", help="working pattern of recorded logs: voxel visits and orientation clusters")
    p.add_argument("logs", nargs="+", type=path_arg, help="recording files or folders")
    p.add_argument("--arm", choices=("left", "right", "both"), default="both")
    p.add_argument("--json", type=path_arg, default=None, help="write the full pattern as JSON")
    add_workspace_options(p)
    add_log_options(p)

    p = sub.add_parser("simulate", help="write synthetic operator recordings (the sample logs)")
    p.add_argument("--out", type=path_arg, default=path_arg("sample_logs"))
    p.add_argument("--operator", action="append", default=[], help="operator name (repeatable; default all)")
    p.add_argument("--duration", type=float, default=70.0, help="seconds per recording")


def _optimizing(sub) -> None:
    """The optimize, compare commands' parsers."""
    p = sub.add_parser("optimize", help="optimal base pose per arm: sampling, regressors, grid optimum, validation")
    p.add_argument("logs", nargs="+", type=path_arg, help="training recordings (files or folders)")
    p.add_argument("--test", nargs="+", type=path_arg, default=[], help="held-out test recordings")
    add_optimize_options(p)

    p = sub.add_parser("compare", help="optimise several operators (folders with train/ and test/) side by side")
    p.add_argument("operators", nargs="+", type=path_arg)
    p.add_argument("--team", nargs="?", const="worst", default=None, choices=("worst", "mean"),
                   help="also one base per arm for all the operators together: the best worst (default) or mean "
                        "of each operator's score over their own optimum")
    add_optimize_options(p)


def _replaying(sub) -> None:
    """The replay commands' parsers."""
    p = sub.add_parser("replay", help="the recorded motion replayed on the PSM at a base (and at an optimum)")
    p.add_argument("logs", nargs="*", type=path_arg, help="recordings (default: sample operator_a, training logs)")
    p.add_argument("--arm", choices=("left", "right", "both"), default="both")
    p.add_argument("--x", type=float, default=None,
                   help="base X [m] (default: the recorded set-up where the recording has one, e.g. a ROS bag; "
                        "else the middle of each arm's range)")
    p.add_argument("--y", type=float, default=None, help="base Y [m] (default: as --x)")
    p.add_argument("--theta-deg", type=float, default=None, help="base yaw Θ [deg] (default: as --x)")
    p.add_argument("--base-z", type=float, default=None,
                   help="RCM height [m] (default: the recorded set-up's, else the result's, or 0.13)")
    p.add_argument("--result", type=path_arg, default=None,
                   help="a result.json: replay at its recommendation too (the pair's bases where both arms were "
                        "placed together), side by side, with its settings and frame; with a recorded set-up, "
                        "also the move from it to the recommendation")
    add_log_options(p)


def _serving(sub) -> None:
    """The study, serve commands' parsers."""
    p = sub.add_parser("study", help="many operators × arms × α on a Dask cluster (local by default), resumable")
    p.add_argument("manifest", type=path_arg, help="study manifest (TOML; see app/study.py, sample_logs/study.toml)")
    p.add_argument("--scheduler", default=None, help="address of a running Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--workers", type=int, default=2, help="worker processes of the local cluster (default 2)")
    p.add_argument("--out", type=path_arg, default=path_arg("study"))

    p = sub.add_parser("serve", help="the dashboard in a browser (default: the bundled sample operators)")
    p.add_argument("logs", nargs="*", type=path_arg, help="training recordings; each becomes a selectable recording")
    p.add_argument("--test", nargs="*", type=path_arg, default=[],
                   help="held-out test recordings, one per training one")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default: this machine only; the dashboard has no authentication)")
    p.add_argument("--port", type=int, default=8080)
    p.add_argument("--study", type=path_arg, default=None,
                   help="a study folder (baseplace study --out DIR): its operators and their optima")
    p.add_argument("--data", type=path_arg, default=None, metavar="DIR",
                   help="a folder of recordings (bags, CSV, JIGSAWS) the page may open from this machine's disk, "
                        "with no upload limit; nothing outside it is listed or opened")
    add_log_options(p)
