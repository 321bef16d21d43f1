"""`dags-slam track`: not built yet; it arrives with the Tracking front-end issue."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "track", help="(not built yet: Tracking front-end issue)", add_help=True
    )
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(
        "dags-slam track is not built yet: it arrives with the Tracking front-end issue.",
        file=sys.stderr,
    )
    return 3
