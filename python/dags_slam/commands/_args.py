"""Argument types shared by every subcommand: numbers range-checked where they are parsed.

Each function is an ``argparse`` ``type=``: a bad value makes argparse print
``dags-slam <cmd>: error: argument --flag: <why>, got '<text>'`` and exit 2, before any work.
``add_sequence_arguments`` adds the flags every sequence consumer (``track``, ``demo``, later
``run``) shares.
"""

from __future__ import annotations

import argparse
import math

# Seeds feed numpy's SeedSequence; keep them within what every consumer stores (u63).
MAX_SEED = 2**63 - 1
BAD_FRAME_POLICIES = ("stop", "skip")


def _integer(text: str) -> int:
    try:
        return int(text, 10)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def positive_int(text: str) -> int:
    """An integer >= 1 (frame counts, strides)."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer (>= 1), got {text!r}")
    return value


def nonneg_int(text: str) -> int:
    """An integer >= 0 (thread counts where 0 means the default)."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def seed_int(text: str) -> int:
    """A random seed: an integer in [0, 2**63 - 1]."""
    value = _integer(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(
            f"must be an integer between 0 and {MAX_SEED}, got {text!r}"
        )
    return value


def _finite(text: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (time limits, steps)."""
    value = _finite(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def nonneg_float(text: str) -> float:
    """A finite number >= 0 (offsets in seconds)."""
    value = _finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return value


def size_type(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` with positive integers, e.g. ``640x480`` -> (640, 480)."""
    parts = text.lower().split("x")
    try:
        if len(parts) != 2:
            raise ValueError
        width, height = (int(p, 10) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must look like WIDTHxHEIGHT (e.g. 640x480), got {text!r}"
        ) from None
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(
            f"width and height must be positive integers, got {text!r}"
        )
    return width, height


def add_sequence_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags every command that consumes a sequence shares (``track``, ``demo``, ``run``)."""
    parser.add_argument(
        "--on-bad-frame",
        choices=BAD_FRAME_POLICIES,
        default="stop",
        help="a frame that cannot be read (corrupt or missing image, wrong size): 'stop' "
        "(default) writes what was tracked so far and exits 2 naming the file; 'skip' warns, "
        "records it as skipped in frames.tsv and goes on. Stop is the default because a "
        "silently thinner sequence changes the results",
    )
