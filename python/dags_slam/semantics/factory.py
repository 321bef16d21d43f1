"""SPEC's instance-prior flags, identical on every command, and the segmenter they select.

``--seg-model PATH`` runs a model (YOLO-seg or detector, chosen by inspecting the model's
layout unless ``--seg-backend`` says), ``--masks DIR`` reads a SPEC mask folder, ``--gt-masks``
reads the sequence's own ``masks/`` passing only COCO-classed instances; none of them means no
semantic prior (``make_segmenter`` returns None). ``--prior-corruption`` wraps whichever prior in
the corrupted-prior protocol (:mod:`dags_slam.semantics.corruption`).

Numeric flags are range-checked while parsing (:func:`dags_slam.semantics.checks.arg_type`):
``--seg-conf`` a finite number in [0, 1], ``--prior-seed`` an integer >= 0; a bad value exits 2
with argparse's ``argument --seg-conf: ...`` before any work. The Python API checks the same
ranges (``ValueError`` naming the argument).
"""

from __future__ import annotations

import argparse
from typing import Optional

from dags_slam.errors import DagsError, ModelError
from dags_slam.semantics import checks
from dags_slam.semantics import onnx_runtime as rt
from dags_slam.semantics.base import Segmenter
from dags_slam.semantics.corruption import PRESETS, CorruptionConfig, corrupt, preset

BACKENDS = ("auto", "yolo-seg", "detector")


def inspect_model_kind(path) -> str:
    """``"yolo-seg"`` or ``"detector"`` from a model's output layout; ModelError otherwise."""
    session = rt.load_session(path, providers="cpu")
    _, outputs = rt.io_signature(session)
    ranks = sorted(len(o.shape) for o in outputs)
    if ranks == [3, 4]:
        return "yolo-seg"
    if ranks == [3]:
        return "detector"
    raise ModelError(
        f"{path}: neither a YOLO-seg export (prediction + prototypes) nor a YOLOX-layout "
        f"detector (one (1, N, 5 + classes) output): {rt.describe_signature(session)}"
    )


def make_model_segmenter(
    path,
    backend: str = "auto",
    conf: float = 0.5,
    providers: rt.Providers = "auto",
    threads: int = 0,
    **kwargs,
) -> Segmenter:
    """The backend for a model file (layout decides when ``backend == "auto"``)."""
    if backend not in BACKENDS:
        raise DagsError(f"unknown segmentation backend {backend!r} (known: {', '.join(BACKENDS)})")
    conf = checks.check_conf("conf", conf)
    threads = checks.check_threads("threads", threads)
    path = rt.model_file(path, "path")
    kind = inspect_model_kind(path) if backend == "auto" else backend
    if kind == "yolo-seg":
        from dags_slam.semantics.yolo_seg import YoloSegSegmenter

        return YoloSegSegmenter(path, conf=conf, providers=providers, threads=threads, **kwargs)
    from dags_slam.semantics.detector import DetectorSegmenter

    return DetectorSegmenter(path, conf=conf, providers=providers, threads=threads, **kwargs)


def make_segmenter(
    seg_model=None,
    masks=None,
    gt_masks: bool = False,
    sequence_dir=None,
    backend: str = "auto",
    conf: float = 0.5,
    corruption: Optional[CorruptionConfig] = None,
    frames=None,
    providers: rt.Providers = "auto",
    threads: int = 0,
) -> Optional[Segmenter]:
    """The instance prior SPEC's flags ask for, or None when none is given.

    Args:
        seg_model: model path (``--seg-model``).
        masks: SPEC mask folder (``--masks``).
        gt_masks: use ``sequence_dir/masks`` (``--gt-masks``), COCO-classed instances only.
        sequence_dir: the sequence being processed (needed by ``gt_masks``).
        corruption: corrupted-prior settings applied to whichever prior is chosen.
        frames: indexable frame source for frame-exact delay (e.g. the open sequence).
    """
    conf = checks.check_conf("conf", conf)
    threads = checks.check_threads("threads", threads)
    chosen = [
        name
        for name, on in (
            ("--seg-model", seg_model is not None),
            ("--masks", masks is not None),
            ("--gt-masks", bool(gt_masks)),
        )
        if on
    ]
    if len(chosen) > 1:
        raise DagsError(f"give one instance prior, not {' and '.join(chosen)}")
    if not chosen:
        return None
    if seg_model is not None:
        segmenter = make_model_segmenter(
            rt.model_file(seg_model, "seg_model"),
            backend=backend,
            conf=conf,
            providers=providers,
            threads=threads,
        )
    elif masks is not None:
        from dags_slam.semantics.mask_folder import MaskFolderSegmenter

        segmenter = MaskFolderSegmenter(masks, undistort_labels=_label_remap(frames))
    else:
        if sequence_dir is None:
            raise DagsError("--gt-masks needs a sequence folder")
        from dags_slam.semantics.mask_folder import GroundTruthSegmenter

        segmenter = GroundTruthSegmenter(sequence_dir, undistort_labels=_label_remap(frames))
    if corruption is not None and corruption.delay and frames is None and sequence_dir:
        from dags_slam.datasets import open_sequence

        frames = open_sequence(sequence_dir)
    return corrupt(segmenter, corruption, frames)


def _label_remap(frames):
    """The label undistortion of a distorted sequence's frames (None when undistorted or when
    no sequence is given): mask folders hold masks in the stored images' geometry."""
    if frames is None or len(frames) == 0:
        return None
    undistorter = getattr(frames[0], "undistorter", None)
    return None if undistorter is None else undistorter.labels


def add_prior_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add SPEC's instance-prior flags (same names and meaning on every command)."""
    group = parser.add_argument_group("instance prior (SPEC: none of them = no semantic prior)")
    exclusive = group.add_mutually_exclusive_group()
    exclusive.add_argument(
        "--seg-model",
        metavar="PATH",
        default=None,
        help="run this ONNX model (YOLO-seg export, or YOLOX-layout detector with depth-refined "
        "box masks)",
    )
    exclusive.add_argument(
        "--masks",
        metavar="DIR",
        default=None,
        help="instance masks in SPEC's format: DIR/<rgb stem>.png + classes.json [+ scores.json]",
    )
    exclusive.add_argument(
        "--gt-masks",
        action="store_true",
        help="the sequence's own masks/ (synthetic sequences), COCO-classed instances only",
    )
    group.add_argument(
        "--seg-backend",
        choices=BACKENDS,
        default="auto",
        help="backend for --seg-model (default: decided from the model's outputs)",
    )
    group.add_argument(
        "--seg-conf",
        type=checks.arg_type(checks.check_conf),
        default=0.5,
        metavar="C",
        help="confidence threshold for --seg-model (default 0.5)",
    )
    group.add_argument(
        "--prior-corruption",
        choices=sorted(PRESETS),
        default="none",
        help="corrupt the prior (paper's robustness protocol; see docs/semantics.md)",
    )
    group.add_argument(
        "--prior-seed",
        type=checks.arg_type(checks.check_seed, int),
        default=0,
        metavar="N",
        help="seed of the corruption's random dropout (integer >= 0)",
    )
    return parser


def segmenter_from_args(
    args: argparse.Namespace, sequence_dir=None, frames=None, threads: int = 0
) -> Optional[Segmenter]:
    """``make_segmenter`` from a namespace filled by :func:`add_prior_arguments`."""
    corruption = preset(getattr(args, "prior_corruption", "none"), getattr(args, "prior_seed", 0))
    return make_segmenter(
        seg_model=args.seg_model,
        masks=args.masks,
        gt_masks=args.gt_masks,
        sequence_dir=sequence_dir,
        backend=getattr(args, "seg_backend", "auto"),
        conf=getattr(args, "seg_conf", 0.5),
        corruption=corruption,
        frames=frames,
        threads=threads,
    )
