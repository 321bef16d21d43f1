"""`dags-slam synth`: not built yet; it arrives with the Synthetic-benchmark issue."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "synth", help="(not built yet: Synthetic-benchmark issue)", add_help=True
    )
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(
        "dags-slam synth is not built yet: it arrives with the Synthetic-benchmark issue.",
        file=sys.stderr,
    )
    return 3
