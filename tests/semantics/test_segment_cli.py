"""`dags-slam segment` on real photos and on a sequence built from the real TUM frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dags_slam.cli import main
from dags_slam.semantics.base import box_iou


def model(shared, name):
    path = shared / "models" / name
    if not path.is_file():
        pytest.skip(f"model fixture {path} is absent")
    return path


def parse(stdout: str):
    rows = []
    for line in stdout.strip().splitlines():
        source, name, conf, box = line.split("\t")
        rows.append((source, name, float(conf), tuple(float(v) for v in box.split())))
    return rows


def test_segment_images_prints_instances_and_writes_overlays(shared, tmp_path, capsys):
    images = shared / "data" / "images"
    code = main(
        ["segment", str(images), "--seg-model", str(model(shared, "yolov8n_seg_320.onnx")),
         "--out", str(tmp_path)]
    )  # fmt: skip
    assert code == 0
    rows = parse(capsys.readouterr().out)
    persons = [r for r in rows if r[0] == "zidane.jpg" and r[1] == "person"]
    assert len(persons) == 2 and all(r[2] > 0.5 for r in persons)
    assert max(box_iou(r[3], (744, 33, 1136, 712)) for r in persons) >= 0.8
    assert any(r[0] == "bus.jpg" and r[1] == "bus" for r in rows)
    overlay = cv2.imread(str(tmp_path / "zidane_overlay.png"))
    assert overlay.shape == (720, 1280, 3)
    original = cv2.imread(str(images / "zidane.jpg"))
    assert np.abs(overlay.astype(int) - original).max() > 50  # something was drawn


def test_segment_sequence_writes_reusable_masks(shared, tmp_path, capsys, tum_sequence):
    from dags_slam.semantics.mask_folder import MaskFolderSegmenter

    seq = tum_sequence(tmp_path / "rgbd_dataset_freiburg3_cli")
    out = tmp_path / "masks"
    detector = str(model(shared, "yolox_nano.onnx"))
    assert main(["segment", str(seq), "--seg-model", detector, "--out", str(out)]) == 0
    rows = parse(capsys.readouterr().out)
    stems = sorted({r[0] for r in rows})
    assert stems == ["100.000000", "100.033000"]
    chairs = [r for r in rows if r[0] == stems[0] and r[1] == "chair"]
    assert len(chairs) == 2  # the real frame shows two chairs
    assert sorted(p.name for p in (out / "overlays").iterdir()) == [f"{s}.png" for s in stems]
    reader = MaskFolderSegmenter(out)
    rgb = cv2.imread(str(seq / "rgb" / f"{stems[0]}.png"))[:, :, ::-1]
    stored = reader.segment(np.ascontiguousarray(rgb), stem=stems[0])
    from dags_slam.semantics.coco import class_name

    assert sorted(class_name(i.class_id) for i in stored) == sorted(
        r[1] for r in rows if r[0] == stems[0]
    )
    ids_second = {i.instance_id for i in reader.segment(np.ascontiguousarray(rgb), stem=stems[1])}
    assert not ids_second & {i.instance_id for i in stored}  # ids unique over the sequence
    for inst in stored:
        if class_name(inst.class_id) == "chair":  # depth refined: the chair, not its whole box
            row = max(chairs, key=lambda r: box_iou(r[3], inst.box))
            x1, y1, x2, y2 = row[3]
            assert 0.2 * (x2 - x1) * (y2 - y1) < inst.area < 0.95 * (x2 - x1) * (y2 - y1)


def test_segment_errors_are_one_line(shared, tmp_path, capsys):
    assert main(["segment", str(tmp_path / "none.jpg"), "--seg-model", "m.onnx"]) == 2
    assert "input not found" in capsys.readouterr().err
    image = shared / "data" / "images" / "bus.jpg"
    assert main(["segment", str(image), "--seg-model", str(tmp_path / "m.onnx")]) == 2
    assert "model file not found" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    detector = str(model(shared, "yolox_nano.onnx"))
    assert main(["segment", str(tmp_path / "empty"), "--seg-model", detector]) == 2
    assert "no images" in capsys.readouterr().err
