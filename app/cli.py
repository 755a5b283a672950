"""Command line: ``baseplace <command>``. Errors print one line and exit non-zero."""

from __future__ import annotations

import argparse
import sys

import numpy as np


class CliError(Exception):
    """A user-facing failure: printed as one line, exit status 2."""


def _cmd_urdf(args) -> None:
    from app import robot

    path = robot.write_urdf(args.out) if args.out else robot.write_urdf()
    print(f"wrote {path}")


def _cmd_score(args) -> None:
    from app import scoring

    positions, rotations, visited, source = _pattern_for_scoring(args)
    base = np.array([args.x, args.y, np.radians(args.theta_deg)])
    parts = scoring.score_poses(base, positions, rotations, args.base_z)
    total = scoring.score_bases(base[None], positions, rotations, visited, args.alpha, args.base_z)[0]
    print(f"pattern: {source}, {len(positions)} representative poses ({int(visited.sum())} visited)")
    print(f"base: X = {args.x:.3f} m, Y = {args.y:.3f} m, Θ = {args.theta_deg:.1f}°, base height {args.base_z:.3f} m")
    print(f"reachable: {parts.reachable.sum()} / {len(positions)} ({parts.reachable.mean():.0%})")
    r = parts.reachable
    if r.any():
        print(f"mean over reachable poses: joint margin {parts.joint_margin[r].mean():.3f}, "
              f"LM {parts.lm[r].mean():.3f}, AM {parts.am[r].mean():.3f}")
    print(f"score (α = {args.alpha}): {total:.3f}")


def _pattern_for_scoring(args):
    """A demonstration pattern: poses the PSM reaches from a base above the origin."""
    from app import kinematics as kin

    rng = np.random.default_rng(0)
    q = rng.uniform(kin.Q_MIN, kin.Q_MAX, size=(200, 6))
    q[:, 2] = rng.uniform(0.07, 0.2, 200)
    T_world_base = np.eye(4)
    T_world_base[2, 3] = args.base_z
    T = T_world_base @ kin.fk(q)
    return T[:, :3, 3], T[:, :3, :3], rng.random(200) < 0.6, "built-in demonstration poses"


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="baseplace", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("urdf", help="regenerate robots/psm.urdf from the kinematics")
    p.add_argument("--out", type=_path, default=None)
    p.set_defaults(func=_cmd_urdf)

    p = sub.add_parser("score", help="exact score and reachability of one base placement")
    p.add_argument("--x", type=float, default=0.0, help="base X [m]")
    p.add_argument("--y", type=float, default=0.0, help="base Y [m]")
    p.add_argument("--theta-deg", type=float, default=0.0, help="base yaw Θ [deg]")
    p.add_argument("--base-z", type=float, default=0.15, help="RCM height [m]")
    p.add_argument("--alpha", type=float, default=0.5, help="weight of unvisited voxels, 0…1")
    p.set_defaults(func=_cmd_score)
    return ap


def _path(text: str):
    from pathlib import Path

    return Path(text)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (CliError, ValueError, OSError) as exc:
        print(f"baseplace {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"baseplace {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
