"""`dags-slam run`: not built yet; it arrives with the System issue."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run", help="(not built yet: System issue)", add_help=True
    )
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(
        "dags-slam run is not built yet: it arrives with the System issue.",
        file=sys.stderr,
    )
    return 3
