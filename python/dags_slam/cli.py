"""The ``dags-slam`` command line.

Each subcommand lives in ``dags_slam.commands.<name>`` and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (a callable taking the parsed namespace and returning an
exit code). Errors users can fix (missing files, malformed input) are raised as
:class:`dags_slam.errors.DagsError` and printed as one line, not as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Optional, Sequence

from dags_slam import __version__
from dags_slam.errors import DagsError

COMMANDS = ("demo", "synth", "eval", "track", "segment", "run")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dags-slam",
        description="Dynamic-aware 3D Gaussian Splatting SLAM for RGB-D cameras.",
    )
    parser.add_argument("--version", action="version", version=f"dags-slam {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"dags_slam.commands.{name}")
        module.register(subparsers)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DagsError as err:
        print(f"dags-slam {args.command}: error: {err}", file=sys.stderr)
        return 2
    except ValueError as err:
        # The compiled engine reports bad input (NaN, wrong sizes, invalid settings) as
        # ValueError naming the field; show it like any other input error.
        print(f"dags-slam {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
