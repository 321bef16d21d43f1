"""Range checks of the instance-prior settings, shared by the Python API and the CLI flags.

One rule per kind of setting (a number in an interval, an integer with a minimum, a list of COCO
class ids); each check raises ``ValueError`` naming the argument, e.g. ``conf must be a finite
number in [0, 1], got 5.0``. :func:`arg_type` turns a check into an ``argparse`` type, so
``--seg-conf 5`` exits 2 with ``argument --seg-conf: must be a finite number in [0, 1], got
'5'`` before any work starts.
"""

from __future__ import annotations

import argparse
import math
import numbers
from typing import Callable, Iterable, Optional

from dags_slam.semantics.coco import COCO_CLASSES


class _Requirement(ValueError):
    """A value that breaks a rule; ``requirement`` is the rule without the argument's name."""

    def __init__(self, name: str, requirement: str):
        super().__init__(f"{name} {requirement}")
        self.requirement = requirement


def _interval(low: float, high: float, low_open: bool, high_open: bool) -> str:
    return f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def check_number(
    name: str,
    value,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a float when it is a finite real number in the interval; ValueError else."""
    rule = f"must be a finite number in {_interval(low, high, low_open, high_open)}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _Requirement(name, f"{rule}, got {value!r}")
    number = float(value)
    below = number <= low if low_open else number < low
    above = number >= high if high_open else number > high
    if not math.isfinite(number) or below or above:
        raise _Requirement(name, f"{rule}, got {value!r}")
    return number


def check_int(name: str, value, minimum: int, maximum: Optional[int] = None) -> int:
    """``value`` as an int when it is an integer (not a bool or float) in range; ValueError else."""
    rule = (
        f"must be an integer >= {minimum}"
        if maximum is None
        else (f"must be an integer in [{minimum}, {maximum}]")
    )
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _Requirement(name, f"{rule}, got {value!r}")
    number = int(value)
    if number < minimum or (maximum is not None and number > maximum):
        raise _Requirement(name, f"{rule}, got {value!r}")
    return number


def check_class_ids(name: str, classes: Optional[Iterable]) -> Optional[frozenset[int]]:
    """None, or a collection of COCO class ids (0-79) as a frozenset; ValueError else."""
    if classes is None:
        return None
    if isinstance(classes, (str, bytes)) or not isinstance(classes, Iterable):
        raise _Requirement(name, f"must be a list of COCO class ids or None, got {classes!r}")
    return frozenset(check_int(f"{name} entry", c, 0, len(COCO_CLASSES) - 1) for c in list(classes))


def check_threads(name: str, value) -> int:
    """onnxruntime intra-op threads: 0 (its default) or a positive count."""
    return check_int(name, value, 0, 1024)


def check_seed(name: str, value) -> int:
    """A random seed (numpy's generators take integers >= 0)."""
    return check_int(name, value, 0)


def check_conf(name: str, value) -> float:
    """A confidence threshold: detections scoring above it are kept."""
    return check_number(name, value, 0.0, 1.0)


def check_iou(name: str, value) -> float:
    """An NMS IoU threshold (0 would suppress every overlapping box, so it is excluded)."""
    return check_number(name, value, 0.0, 1.0, low_open=True)


def arg_type(check: Callable[[str, object], object], parse: Callable[[str], object] = float):
    """An ``argparse`` type that parses the text with ``parse`` and applies ``check``.

    argparse prefixes the flag (``argument --seg-conf: ...``) and exits 2 on the error.
    """

    def convert(text: str):
        try:
            value = parse(text)
        except ValueError:
            kind = "an integer" if parse is int else "a number"
            raise argparse.ArgumentTypeError(f"must be {kind}, got {text!r}") from None
        try:
            return check("value", value)
        except _Requirement as err:
            raise argparse.ArgumentTypeError(
                err.requirement.rsplit(", got ", 1)[0] + f", got {text!r}"
            ) from None

    convert.__name__ = getattr(check, "__name__", "value").removeprefix("check_")
    return convert
