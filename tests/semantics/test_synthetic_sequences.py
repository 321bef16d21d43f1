"""Both backends against the synthetic benchmark's ground-truth instance masks.

- ``walking_xyz``: the YOLOX detector's depth-refined box masks against the ground-truth person
  masks of every person covering at least 2000 px, and against the plain box masks (which take
  in the floor, furniture and wall between and around the limbs). The walkers walk 1–1.5 m from
  the camera in the open floor before the desk (docs/synth.md), so the static structure behind
  them is usually more than 1 m away; frames with structure right behind a person are counted
  and reported, not required;
- ``people_photo`` (actors textured with the real person photos): per-frame recall and mask IoU
  of both backends, a short version of ``benches/semantics_people_photo.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

import dags_slam.synth as synth  # noqa: E402
from dags_slam.semantics.base import box_crop_mask, box_iou, mask_box, mask_iou
from dags_slam.semantics.evaluation import score_frame


def model(shared, name):
    path = shared / "models" / name
    if not path.is_file():
        pytest.skip(f"model fixture {path} is absent")
    return path


@pytest.fixture(scope="module")
def walking_xyz(tmp_path_factory):
    from dags_slam.datasets import open_sequence

    out = tmp_path_factory.mktemp("synth") / "walking_xyz"
    synth.generate("walking_xyz", out, frames=24, size=(640, 480), seed=0)
    return open_sequence(out)


@pytest.fixture(scope="module")
def people_photo(tmp_path_factory, shared):
    from dags_slam.datasets import open_sequence

    out = tmp_path_factory.mktemp("synth") / "people_photo"
    people = shared / "data" / "images" / "people"
    synth.generate("people_photo", out, frames=4, size=(640, 480), seed=0, people_dir=people)
    return open_sequence(out)


def in_front_of_structure(frame, person: np.ndarray) -> bool:
    depth, static_depth = frame.depth, frame.static_depth
    person_depth = float(np.median(depth[person & (depth > 0)]))
    behind = person & (static_depth > 0) & (static_depth < person_depth + 1.0)
    return behind.sum() >= 0.5 * person.sum()


def test_depth_refined_box_masks_on_walking_xyz(shared, walking_xyz):
    from dags_slam.semantics.detector import DetectorSegmenter

    detector = DetectorSegmenter(model(shared, "yolox_nano.onnx"), providers="cpu", threads=2)
    classes = walking_xyz.classes
    refined_ious, box_ious, qualifying, near_structure = [], [], 0, 0
    for index in range(0, len(walking_xyz), 3):
        frame = walking_xyz[index]
        truth = frame.instance_mask
        result = detector.segment(frame.rgb, frame.depth)
        for ident in np.unique(truth):
            person = truth == ident
            if ident == 0 or classes.get(int(ident)) != 0 or person.sum() < 2000:
                continue
            qualifying += 1
            near_structure += in_front_of_structure(frame, person)
            found = [i for i in result if i.class_id == 0]
            if not found:
                continue
            best = max(found, key=lambda i: box_iou(i.box, mask_box(person)))
            if box_iou(best.box, mask_box(person)) < 0.5:
                continue
            refined_ious.append(mask_iou(best.mask, person))
            box_ious.append(mask_iou(box_crop_mask(person.shape, best.box), person))
    print(f"{qualifying} person views, {near_structure} with structure within 1 m behind")
    assert qualifying >= 5
    assert len(refined_ious) >= qualifying // 2, "the detector should find the person in most views"
    refined, box = np.array(refined_ious), np.array(box_ious)
    print("refined", np.round(refined, 2), "box", np.round(box, 2))
    # Depth refinement must beat the plain box in every view, clearly on average. (Views where
    # a person is cut by the image border or overlaps the other one stay near IoU 0.55.)
    assert np.all(refined > box), (refined, box)
    assert np.mean(refined - box) >= 0.1, (refined, box)
    assert refined.min() >= 0.5 and np.median(refined) >= 0.75, refined


def test_both_backends_recognise_people_photo_actors(shared, people_photo):
    from dags_slam.semantics.detector import DetectorSegmenter
    from dags_slam.semantics.yolo_seg import YoloSegSegmenter

    backends = {
        "yolo-seg": YoloSegSegmenter(model(shared, "yolov8n_seg_320.onnx"), providers="cpu"),
        "detector": DetectorSegmenter(model(shared, "yolox_nano.onnx"), providers="cpu"),
    }
    minimum = {"yolo-seg": (0.75, 0.75), "detector": (0.5, 0.75)}  # (recall, mask IoU)
    classes = people_photo.classes
    for name, seg in backends.items():
        matched = truth_count = 0
        ious = []
        for frame in people_photo:
            result = seg.segment(frame.rgb, frame.depth)
            score = score_frame(result.instances, frame.instance_mask, classes, 0, min_area=400)
            assert score.ground_truth >= 1
            matched += score.matched
            truth_count += score.ground_truth
            ious += score.ious
        recall, iou = matched / truth_count, float(np.mean(ious))
        assert recall >= minimum[name][0], (name, recall)
        assert iou >= minimum[name][1], (name, iou)
