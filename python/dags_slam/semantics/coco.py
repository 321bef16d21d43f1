"""The 80 COCO class names in the order detectors number them (person = 0).

The one table of class names in dags-slam: instance priors, SPEC's ``masks/classes.json`` and the
motion-probability class table all use these ids; -1 means a mover no COCO class names.
"""

from __future__ import annotations

COCO_CLASSES: tuple[str, ...] = (
    "person",  # 0
    "bicycle",  # 1
    "car",  # 2
    "motorcycle",  # 3
    "airplane",  # 4
    "bus",  # 5
    "train",  # 6
    "truck",  # 7
    "boat",  # 8
    "traffic light",  # 9
    "fire hydrant",  # 10
    "stop sign",  # 11
    "parking meter",  # 12
    "bench",  # 13
    "bird",  # 14
    "cat",  # 15
    "dog",  # 16
    "horse",  # 17
    "sheep",  # 18
    "cow",  # 19
    "elephant",  # 20
    "bear",  # 21
    "zebra",  # 22
    "giraffe",  # 23
    "backpack",  # 24
    "umbrella",  # 25
    "handbag",  # 26
    "tie",  # 27
    "suitcase",  # 28
    "frisbee",  # 29
    "skis",  # 30
    "snowboard",  # 31
    "sports ball",  # 32
    "kite",  # 33
    "baseball bat",  # 34
    "baseball glove",  # 35
    "skateboard",  # 36
    "surfboard",  # 37
    "tennis racket",  # 38
    "bottle",  # 39
    "wine glass",  # 40
    "cup",  # 41
    "fork",  # 42
    "knife",  # 43
    "spoon",  # 44
    "bowl",  # 45
    "banana",  # 46
    "apple",  # 47
    "sandwich",  # 48
    "orange",  # 49
    "broccoli",  # 50
    "carrot",  # 51
    "hot dog",  # 52
    "pizza",  # 53
    "donut",  # 54
    "cake",  # 55
    "chair",  # 56
    "couch",  # 57
    "potted plant",  # 58
    "bed",  # 59
    "dining table",  # 60
    "toilet",  # 61
    "tv",  # 62
    "laptop",  # 63
    "mouse",  # 64
    "remote",  # 65
    "keyboard",  # 66
    "cell phone",  # 67
    "microwave",  # 68
    "oven",  # 69
    "toaster",  # 70
    "sink",  # 71
    "refrigerator",  # 72
    "book",  # 73
    "clock",  # 74
    "vase",  # 75
    "scissors",  # 76
    "teddy bear",  # 77
    "hair drier",  # 78
    "toothbrush",  # 79
)

NUM_COCO_CLASSES = len(COCO_CLASSES)
UNNAMED_CLASS = -1
"""Class id of a mover that no COCO class names (SPEC: balloon, carried box)."""


def class_name(class_id: int) -> str:
    """Name of a COCO class id; ``"unclassed"`` for -1, ``"class_<id>"`` beyond the table."""
    if class_id == UNNAMED_CLASS:
        return "unclassed"
    if 0 <= class_id < NUM_COCO_CLASSES:
        return COCO_CLASSES[class_id]
    return f"class_{class_id}"


def class_id(name: str) -> int:
    """COCO id of a class name (case-insensitive); ``KeyError`` naming the class if unknown."""
    key = name.strip().lower()
    for index, known in enumerate(COCO_CLASSES):
        if known == key:
            return index
    raise KeyError(f"unknown COCO class name {name!r}")
