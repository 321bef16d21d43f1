"""The 80 COCO class names in the order detectors number them (person = 0), from the engine.

The one class table of dags-slam lives in Rust (``dags_core::mp::classes``: names and motion
groups; μ per class is in ``MpConfig``'s ``semantic`` section, ``configs/mp.yaml``). This module
only reads it through ``dags_slam._core``: instance priors, SPEC's ``masks/classes.json`` and the
motion-probability class table all use these ids; -1 means a mover no COCO class names.
"""

from __future__ import annotations

from dags_slam import _core

COCO_CLASSES: tuple[str, ...] = tuple(_core.coco_class_names())

NUM_COCO_CLASSES = len(COCO_CLASSES)
UNNAMED_CLASS = -1
"""Class id of a mover that no COCO class names (SPEC: balloon, carried box)."""


def class_name(class_id: int) -> str:
    """Name of a COCO class id; ``"unclassed"`` for -1, ``"class_<id>"`` beyond the table."""
    if class_id == UNNAMED_CLASS:
        return "unclassed"
    name = _core.coco_class_name(int(class_id))
    return name if name is not None else f"class_{class_id}"


def class_id(name: str) -> int:
    """COCO id of a class name (case-insensitive); ``KeyError`` naming the class if unknown."""
    found = _core.coco_class_id(name.strip().lower())
    if found is None:
        raise KeyError(f"unknown COCO class name {name!r}")
    return found


def motion_group(class_id: int) -> str | None:
    """Motion group of a COCO class id (``"person"`` … ``"furniture"``); None for -1 and ids
    beyond the table."""
    return _core.coco_motion_group(int(class_id))
