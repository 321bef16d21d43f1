"""Instance priors (paper §A): YOLO instance segmentation through onnxruntime, mask providers,
and the corrupted-prior protocol.

- :class:`Segmenter` (``segment(rgb, depth=None) -> SegmentationResult``), :class:`Instance`;
- backends: :class:`YoloSegSegmenter` (ultralytics YOLO-seg exports),
  :class:`DetectorSegmenter` (YOLOX-layout detectors, depth-refined box masks),
  :class:`MaskFolderSegmenter` (``--masks DIR``), :class:`GroundTruthSegmenter` (``--gt-masks``);
- :class:`CorruptedSegmenter` and the ``mild`` / ``severe`` presets;
- :func:`make_segmenter` / :func:`add_prior_arguments`: SPEC's instance-prior flags.

Backends import onnxruntime lazily, so mask providers work without it.
"""

from dags_slam.semantics.base import Instance, SegmentationResult, Segmenter
from dags_slam.semantics.coco import COCO_CLASSES, class_name
from dags_slam.semantics.corruption import (
    PRESETS,
    CorruptedSegmenter,
    CorruptionConfig,
    corrupt,
    morph_mask,
    preset,
)
from dags_slam.semantics.factory import (
    add_prior_arguments,
    inspect_model_kind,
    make_model_segmenter,
    make_segmenter,
    segmenter_from_args,
)
from dags_slam.semantics.mask_folder import (
    GroundTruthSegmenter,
    MaskFolderSegmenter,
    MaskFolderWriter,
)


def __getattr__(name):
    if name == "YoloSegSegmenter":
        from dags_slam.semantics.yolo_seg import YoloSegSegmenter

        return YoloSegSegmenter
    if name == "DetectorSegmenter":
        from dags_slam.semantics.detector import DetectorSegmenter

        return DetectorSegmenter
    raise AttributeError(name)


__all__ = [
    "COCO_CLASSES",
    "PRESETS",
    "CorruptedSegmenter",
    "CorruptionConfig",
    "DetectorSegmenter",
    "GroundTruthSegmenter",
    "Instance",
    "MaskFolderSegmenter",
    "MaskFolderWriter",
    "SegmentationResult",
    "Segmenter",
    "YoloSegSegmenter",
    "add_prior_arguments",
    "class_name",
    "corrupt",
    "inspect_model_kind",
    "make_model_segmenter",
    "make_segmenter",
    "morph_mask",
    "preset",
    "segmenter_from_args",
]
