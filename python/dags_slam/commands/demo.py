"""`dags-slam demo`: not built yet; it arrives with the Synthetic-benchmark and System issue."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo", help="(not built yet: Synthetic-benchmark and System issues.", add_help=True
    )
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(
        "dags-slam demo is not built yet: arrives with the Synthetic-benchmark and System issues.",
        file=sys.stderr,
    )
    return 3
