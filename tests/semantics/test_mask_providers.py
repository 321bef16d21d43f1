"""Mask-folder and ground-truth providers in SPEC's mask format, the writer, and prior flags."""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np
import pytest

from dags_slam.errors import DagsError, DatasetError
from dags_slam.semantics.base import Instance, SegmentationResult
from dags_slam.semantics.corruption import CorruptionConfig, preset
from dags_slam.semantics.factory import add_prior_arguments, make_segmenter, segmenter_from_args
from dags_slam.semantics.mask_folder import (
    GroundTruthSegmenter,
    MaskFolderSegmenter,
    MaskFolderWriter,
)

H, W = 24, 32
FRAME = np.zeros((H, W, 3), np.uint8)


def id_image() -> np.ndarray:
    ids = np.zeros((H, W), np.uint16)
    ids[2:10, 3:9] = 1  # person
    ids[12:20, 20:30] = 2  # balloon: class -1
    ids[15:22, 5:12] = 300  # chair (id above 255: needs 16 bits)
    return ids


def write_folder(folder, stems=("000",), classes=None, scores=None):
    folder.mkdir(parents=True, exist_ok=True)
    for stem in stems:
        assert cv2.imwrite(str(folder / f"{stem}.png"), id_image())
    classes = {"1": 0, "2": -1, "300": 56} if classes is None else classes
    (folder / "classes.json").write_text(json.dumps(classes))
    if scores is not None:
        (folder / "scores.json").write_text(json.dumps(scores))
    return folder


def test_mask_folder_reads_every_instance(tmp_path):
    folder = write_folder(tmp_path / "masks", scores={"1": 0.75})
    result = MaskFolderSegmenter(folder).segment(FRAME, stem="000")
    by_id = {i.instance_id: i for i in result}
    assert sorted(by_id) == [1, 2, 300]
    assert [by_id[k].class_id for k in (1, 2, 300)] == [0, -1, 56]
    assert by_id[1].confidence == 0.75 and by_id[300].confidence == 1.0
    assert by_id[1].box == (3.0, 2.0, 9.0, 10.0)
    assert by_id[300].mask.sum() == 7 * 7
    np.testing.assert_array_equal(by_id[2].mask, id_image() == 2)


def test_ground_truth_passes_only_coco_classes(tmp_path):
    write_folder(tmp_path / "seq" / "masks")
    result = GroundTruthSegmenter(tmp_path / "seq").segment(FRAME, stem="000")
    assert sorted(i.instance_id for i in result) == [1, 300]


def test_ground_truth_with_realism_drops_and_dilates(tmp_path):
    write_folder(tmp_path / "seq" / "masks", stems=("000", "001"))
    realism = CorruptionConfig(dilation_px=1, dropout=0.5, seed=3)
    seg = make_segmenter(gt_masks=True, sequence_dir=tmp_path / "seq", corruption=realism)
    draws = np.random.default_rng(3)
    for stem in ("000", "001"):
        keep = draws.random(2) >= 0.5  # instances 1 and 300, in id order
        result = seg.segment(FRAME, stem=stem)
        assert [i.instance_id for i in result] == [k for k, on in zip((1, 300), keep) if on]
        for inst in result:  # a 6x8 / 7x7 rectangle grown by 1 px (4-neighbours only)
            side = {1: (8, 6), 300: (7, 7)}[inst.instance_id]
            assert inst.mask.sum() == side[0] * side[1] + 2 * (side[0] + side[1])


def test_writer_round_trip(tmp_path):
    masks = [np.zeros((H, W), bool) for _ in range(2)]
    masks[0][1:5, 1:5] = True
    masks[1][10:20, 10:12] = True
    result = SegmentationResult(
        [Instance(masks[0], 0, 0.9, (1, 1, 5, 5)), Instance(masks[1], 2, 0.6, (10, 10, 12, 20))],
        H,
        W,
    )
    with MaskFolderWriter(tmp_path / "out") as writer:
        writer.add("a", result)
        writer.add("b", SegmentationResult(result.instances[1:], H, W))
    image = cv2.imread(str(tmp_path / "out" / "a.png"), cv2.IMREAD_UNCHANGED)
    assert image.dtype == np.uint16
    classes = json.loads((tmp_path / "out" / "classes.json").read_text())
    assert classes == {"1": 0, "2": 2, "3": 2}  # ids unique over the whole folder
    reader = MaskFolderSegmenter(tmp_path / "out")
    back = reader.segment(FRAME, stem="a")
    assert [(i.instance_id, i.class_id, i.confidence) for i in back] == [(1, 0, 0.9), (2, 2, 0.6)]
    for inst, mask in zip(back, masks):
        np.testing.assert_array_equal(inst.mask, mask)
    assert [i.instance_id for i in reader.segment(FRAME, stem="b")] == [3]


def test_mask_folder_errors_name_the_file(tmp_path):
    with pytest.raises(DatasetError, match="mask folder not found"):
        MaskFolderSegmenter(tmp_path / "absent")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="classes.json"):
        MaskFolderSegmenter(tmp_path / "empty")
    folder = write_folder(tmp_path / "m", classes={"1": 0, "2": -1})
    seg = MaskFolderSegmenter(folder)
    with pytest.raises(DatasetError, match="instance id 300 has no entry"):
        seg.segment(FRAME, stem="000")
    with pytest.raises(DatasetError, match="mask file not found: .*001.png"):
        seg.segment(FRAME, stem="001")
    assert len(MaskFolderSegmenter(folder, missing="empty").segment(FRAME, stem="001")) == 0
    with pytest.raises(ValueError, match="stem"):
        seg.segment(FRAME)
    with pytest.raises(DatasetError, match="differs from the frame"):
        MaskFolderSegmenter(write_folder(tmp_path / "n")).segment(
            np.zeros((H + 1, W, 3), np.uint8), stem="000"
        )
    (folder / "classes.json").write_text("{not json")
    with pytest.raises(DatasetError, match="not valid JSON"):
        MaskFolderSegmenter(folder)
    (folder / "classes.json").write_text(json.dumps({"x": 0}))
    with pytest.raises(DatasetError, match="not an integer"):
        MaskFolderSegmenter(folder)
    cv2.imwrite(str(folder / "rgb.png"), np.zeros((H, W, 3), np.uint8))
    (folder / "classes.json").write_text(json.dumps({"1": 0}))
    with pytest.raises(DatasetError, match="single-channel"):
        MaskFolderSegmenter(folder).segment(FRAME, stem="rgb")
    with pytest.raises(DatasetError, match="no masks/ folder"):
        GroundTruthSegmenter(tmp_path)


def test_prior_flags(tmp_path):
    parser = add_prior_arguments(argparse.ArgumentParser())
    args = parser.parse_args([])
    assert segmenter_from_args(args) is None  # no flag: no semantic prior
    folder = write_folder(tmp_path / "m")
    args = parser.parse_args(["--masks", str(folder), "--prior-corruption", "severe"])
    seg = segmenter_from_args(args)
    assert seg.config == preset("severe") and isinstance(seg.inner, MaskFolderSegmenter)
    with pytest.raises(SystemExit):
        parser.parse_args(["--masks", "a", "--gt-masks"])
    with pytest.raises(DagsError, match="one instance prior"):
        make_segmenter(masks=folder, gt_masks=True)
    with pytest.raises(DagsError, match="needs a sequence folder"):
        make_segmenter(gt_masks=True)
    from dags_slam.errors import ModelError

    with pytest.raises(ModelError, match="model file not found"):
        make_segmenter(seg_model=tmp_path / "none.onnx")


def test_matching_and_frame_scores():
    from dags_slam.semantics.evaluation import match_instances, score_frame

    a = np.zeros((H, W), bool)
    a[0:10, 0:10] = True
    b = np.zeros((H, W), bool)
    b[0:10, 5:15] = True  # IoU with a: 50 / 150
    c = np.zeros((H, W), bool)
    c[12:20, 20:30] = True
    assert sorted(match_instances([a, c], [c, a])) == [(0, 1, 1.0), (1, 0, 1.0)]
    assert match_instances([b], [a]) == []  # 1/3 < 0.5
    assert match_instances([b], [a], min_iou=0.3) == [(0, 0, pytest.approx(1 / 3))]
    ids = id_image()
    person = ids == 1
    score = score_frame(
        [Instance(person, 0, 0.9, (3, 2, 9, 10)), Instance(person, 56, 0.9, (3, 2, 9, 10))],
        ids,
        {1: 0, 2: -1, 300: 56},
    )
    assert (score.ground_truth, score.predicted, score.matched) == (1, 1, 1)
    assert score.recall == 1.0 and score.mean_iou == 1.0 and score.detection_recall == 1.0
    loose = score_frame([Instance(ids == 300, 0, 0.9, (3, 2, 9, 10))], ids, {1: 0, 300: 56})
    assert (loose.matched, loose.detected) == (0, 1)  # right box, wrong mask
    assert score_frame([], ids, {1: 0}).recall == 0.0
    assert score_frame([], ids, {1: 0}, min_area=1000).recall is None


def test_provider_choice():
    from dags_slam.errors import ModelError
    from dags_slam.semantics.onnx_runtime import choose_providers

    assert choose_providers("cpu") == ["CPUExecutionProvider"]
    assert choose_providers("auto")[-1] == "CPUExecutionProvider"
    with pytest.raises(ModelError, match="not installed"):
        choose_providers(["NoSuchExecutionProvider"])


def test_dense_arrays_resolve_overlaps_by_confidence():
    low = np.zeros((H, W), bool)
    low[0:10, 0:10] = True
    high = np.zeros((H, W), bool)
    high[5:15, 5:15] = True
    result = SegmentationResult(
        [Instance(low, 56, 0.4, (0, 0, 10, 10)), Instance(high, 0, 0.8, (5, 5, 15, 15))], H, W
    )
    index_map, classes, scores = result.to_arrays()
    assert classes.tolist() == [56, 0] and scores.tolist() == pytest.approx([0.4, 0.8])
    assert index_map[7, 7] == 2 and index_map[2, 2] == 1 and index_map[20, 20] == 0
    assert (index_map == 1).sum() == 100 - 25 and (index_map == 2).sum() == 100


def test_gt_masks_delay_reads_frame_t_minus_d_of_the_sequence(tmp_path, tum_sequence):
    from dags_slam.datasets import open_sequence

    seq_dir = tum_sequence(tmp_path / "rgbd_dataset_freiburg3_gt")
    (seq_dir / "masks").mkdir()
    sequence = open_sequence(seq_dir)
    for k, frame in enumerate(sequence):
        ids = np.zeros((480, 640), np.uint16)
        ids[10 + 100 * k : 60 + 100 * k, 20:90] = k + 1  # instance k+1 only in frame k
        cv2.imwrite(str(seq_dir / "masks" / f"{frame.stem}.png"), ids)
    (seq_dir / "masks" / "classes.json").write_text(json.dumps({"1": 0, "2": 0}))
    direct = make_segmenter(gt_masks=True, sequence_dir=seq_dir)
    assert [i.instance_id for i in direct.segment_frame(sequence[1], index=1)] == [2]
    delayed = make_segmenter(
        gt_masks=True, sequence_dir=seq_dir, corruption=CorruptionConfig(delay=1)
    )
    assert len(delayed.segment_frame(sequence[0], index=0)) == 0
    (inst,) = delayed.segment_frame(sequence[1], index=1).instances
    assert inst.instance_id == 1 and inst.box == (20.0, 10.0, 90.0, 60.0)


def test_segment_validates_frames(tmp_path):
    seg = MaskFolderSegmenter(write_folder(tmp_path / "m"))
    with pytest.raises(ValueError, match="rgb must be"):
        seg.segment(np.zeros((H, W), np.uint8), stem="000")
    with pytest.raises(ValueError, match="uint8"):
        seg.segment(np.zeros((H, W, 3), np.float32), stem="000")
    with pytest.raises(ValueError, match="empty"):
        seg.segment(np.zeros((0, W, 3), np.uint8), stem="000")
    with pytest.raises(ValueError, match="does not match"):
        seg.segment(FRAME, np.zeros((H, W + 1), np.float32), stem="000")
    from dags_slam.semantics.base import check_depth

    depth = np.array([[1.0, np.nan], [-2.0, np.inf]], np.float32)
    assert check_depth(depth, (2, 2)).tolist() == [[1.0, 0.0], [0.0, 0.0]]
    result = seg.segment(FRAME, stem="000")
    assert result.elapsed_ms > 0 and len(result) == 3
