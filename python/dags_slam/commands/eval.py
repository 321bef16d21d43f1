"""`dags-slam eval`: placeholder until the evaluation toolkit lands (Foundation issue)."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("eval", help="evaluate a trajectory against ground truth")
    parser.add_argument("--gt", required=True)
    parser.add_argument("--est", required=True)
    parser.add_argument("--out")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print("dags-slam eval is not built yet.", file=sys.stderr)
    return 3
