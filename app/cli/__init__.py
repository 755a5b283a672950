"""Command line: ``baseplace <command>``. Errors print one line and exit non-zero.

The parsers are :mod:`app.cli.parsers`; each command runs in its group's module (inspecting,
optimizing, replaying, serving), imported when that command runs, so that parsing and
``--help`` load no stage of the pipeline (torch, numba, viser: seconds). Options, progress,
loading and tables are what the groups share.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from app.cli.options import CliError
from app.cli.parsers import COMMANDS, KERNELS, add_parsers


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="baseplace", description=__doc__.split("\n\n")[0])
    add_parsers(ap.add_subparsers(dest="command", required=True))
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        # The command's own stages only (importlib: the modules are what this function dispatches on);
        # a command that scores starts compiling the kernels first, beside the rest of the imports.
        if args.command in KERNELS:
            importlib.import_module("app.scoring").compile_in_background(KERNELS[args.command])
        commands = importlib.import_module(f"app.cli.{COMMANDS[args.command]}")
        getattr(commands, f"cmd_{args.command}")(args)
    except (CliError, ValueError, OSError) as exc:
        print(f"baseplace {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"baseplace {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0
