"""`dags-slam segment`: not built yet; it arrives with the Instance priors issue."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "segment", help="(not built yet: Instance priors issue)", add_help=True
    )
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(
        "dags-slam segment is not built yet: it arrives with the Instance priors issue.",
        file=sys.stderr,
    )
    return 3
