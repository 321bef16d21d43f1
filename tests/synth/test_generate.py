"""Generator-level behaviour: determinism, presets, config file, fallbacks and bad input."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from dags_slam.cli import main
from dags_slam.datasets import open_sequence
from dags_slam.errors import DatasetError
from dags_slam.synth import PRESETS, SynthConfig, generate
from dags_slam.synth import generator as gen
from dags_slam.synth.generator import prepare
from dags_slam.synth.trajectory import procedural_trajectory

REPO = Path(__file__).resolve().parents[2]
TINY = (64, 48)


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != "synth.json"}


def test_same_seed_same_bytes_other_seed_other_scene(tmp_path):
    a = generate("walking_xyz", tmp_path / "a", frames=4, size=TINY, seed=5, cloud_views=2)
    b = generate("walking_xyz", tmp_path / "b", frames=4, size=TINY, seed=5, cloud_views=2)
    c = generate("walking_xyz", tmp_path / "c", frames=4, size=TINY, seed=6, cloud_views=2)
    fa, fb, fc = _files(a), _files(b), _files(c)
    assert fa.keys() == fb.keys() and len(fa) > 20
    assert all(fa[k] == fb[k] for k in fa)
    ma, mb = (json.loads((p / "synth.json").read_text()) for p in (a, b))
    ma.pop("stats"), mb.pop("stats")
    assert ma == mb
    assert any(fa[k] != fc[k] for k in fa if k.startswith("rgb/"))


PHOTO_PRESETS = ("people_photo", "people_posters")


@pytest.mark.parametrize("preset", [p for p in PRESETS if p not in PHOTO_PRESETS])
def test_every_preset_renders_a_loadable_sequence(tmp_path, preset):
    out = generate(preset, tmp_path / preset, frames=3, size=TINY, start=4.0, cloud_views=1)
    seq = open_sequence(out)
    meta = json.loads((out / "synth.json").read_text())
    assert len(seq) == 3 and meta["preset"] == preset
    cfg = SynthConfig().with_overrides(PRESETS[preset])
    expected = cfg.people + cfg.person_tracking + cfg.carried_box * 2 + cfg.balloon
    assert len(meta["actors"]) == expected
    classes = seq.classes
    assert sorted(classes) == list(range(1, expected + 1))
    kinds = {a["kind"]: a["coco_class"] for a in meta["actors"]}
    if cfg.balloon:
        assert kinds["balloon"] == -1
    if cfg.carried_box:
        assert kinds["carried_box"] == -1
    for frame in seq:
        assert frame.rgb.std() > 10  # textured, not blank
        assert (frame.depth > 0).mean() > 0.6


def test_people_photo_uses_the_real_cutouts(tmp_path, shared):
    people = shared / "data" / "images" / "people"
    out = generate("people_photo", tmp_path / "pp", frames=2, size=TINY, people_dir=people,
                   cloud_views=1)
    meta = json.loads((out / "synth.json").read_text())
    photos = sorted(a["photo"] for a in meta["actors"])
    assert photos == sorted(p.name for p in people.glob("*.png"))
    assert all(a["coco_class"] == 0 for a in meta["actors"])
    # Full-body photos are people-sized.
    heights = [a["height"] for a in meta["actors"] if a["photo"].startswith("bus")]
    assert all(1.6 <= h <= 1.9 for h in heights)


def test_people_photo_without_photos_is_a_clear_error(tmp_path):
    with pytest.raises(DatasetError, match="cutouts needs the RGBA person photos"):
        prepare("people_photo", frames=2, size=TINY, people_dir=tmp_path / "missing")
    with pytest.raises(DatasetError, match="posters needs the RGBA person photos"):
        prepare("people_posters", frames=2, size=TINY, people_dir=tmp_path / "missing")


def _poster_cards(seq):
    from dags_slam.synth.raycast import Card

    return [(name, p) for name, p in seq.layout.furniture
            if name.startswith("person_poster:") and isinstance(p, Card)]


def test_people_posters_hang_static_photos_on_the_front_wall(tmp_path, shared):
    people = shared / "data" / "images" / "people"
    out = generate("people_posters", tmp_path / "pp", frames=3, size=(160, 120),
                   people_dir=people, cloud_views=2)
    seq = prepare("people_posters", frames=3, size=(160, 120), people_dir=people)
    cards = _poster_cards(seq)
    assert len(cards) >= 2
    hi = seq.layout.room.hi
    for name, card in cards:
        assert name.split(":", 1)[1] in {p.name for p in people.glob("*.png")}
        assert abs(card.centre[0] - (hi[0] - 0.01)) < 1e-9  # flat on the front wall
        assert np.allclose(card.normal, [-1, 0, 0])  # facing into the room
    data = open_sequence(out)
    cam = seq.camera
    hits = 0
    for i, frame in enumerate(data):
        world_from_camera = seq.poses[i]
        origin = world_from_camera[:3, 3]
        for _, card in cards:
            # The poster's centre column, a quarter down from its top: on the photo's opaque
            # body for the photos in ../shared.
            target = card.centre + 0.25 * card.size[1] * card.up
            p = np.linalg.inv(world_from_camera) @ np.append(target, 1.0)
            if p[2] <= 0:
                continue
            u = int(round(cam.fx * p[0] / p[2] + cam.cx))
            v = int(round(cam.fy * p[1] / p[2] + cam.cy))
            if not (0 <= u < cam.width and 0 <= v < cam.height):
                continue
            ray = world_from_camera[:3, :3] @ np.array([(u - cam.cx) / cam.fx,
                                                        (v - cam.cy) / cam.fy, 1.0])
            # Ray-plane depth (z) of the poster plane at that pixel.
            t = (card.centre - origin) @ card.normal / (ray @ card.normal)
            # The actor-free depth there is the poster plane's ...
            assert frame.static_depth_clean[v, u] == pytest.approx(t, abs=2e-3)
            if frame.depth_clean[v, u] < t - 0.05:
                continue  # a walker in front
            hits += 1
            # ... and, with no walker in front, no actor pixel: the poster is static.
            assert not frame.dynamic_mask[v, u]
            assert frame.depth_clean[v, u] == pytest.approx(t, abs=2e-3)
    assert hits >= 3
    # The static cloud samples the posters' opaque texels (1 cm in front of the wall).
    from dags_slam.io import read_point_cloud

    cloud = read_point_cloud(out / "static_cloud.ply")
    on_plane = np.abs(cloud[:, 0] - (hi[0] - 0.01)) < 1e-4
    assert on_plane.sum() > 1000


def test_the_lateral_walker_paces_across_the_view(shared):
    seq = prepare("people_posters", frames=150, size=TINY,
                  people_dir=shared / "data" / "images" / "people")
    pos = seq.actors.actors[0].table.pos
    assert np.ptp(pos[:, 0]) < 1e-9  # one line across the mean view direction (+x) ...
    assert np.ptp(pos[:, 1]) > 1.5  # ... walked from end to end
    eye = seq.layout.camera_xy.mean(axis=0)
    assert 1.3 <= pos[0, 0] - eye[0] <= 2.0
    assert seq.actors.actors[0].kind == "cutout_person"  # a photo: the detector sees it


def _detect_people(session, rgb):
    """YOLOv8n-seg person boxes (score > 0.5) in image pixels; the model's README decoding."""
    import cv2

    h, w = rgb.shape[:2]
    scale = 320 / max(h, w)
    nh, nw = round(h * scale), round(w * scale)
    top, left = (320 - nh) // 2, (320 - nw) // 2
    img = np.full((320, 320, 3), 114, np.uint8)
    img[top : top + nh, left : left + nw] = cv2.resize(rgb, (nw, nh))
    x = img.astype(np.float32).transpose(2, 0, 1)[None] / 255.0
    out = session.run(None, {session.get_inputs()[0].name: x})[0][0]
    boxes, person = out[:4].T, out[4]
    keep = person > 0.5
    cx, cy, bw, bh = boxes[keep].T
    return np.stack([(cx - bw / 2 - left) / scale, (cy - bh / 2 - top) / scale,
                     (cx + bw / 2 - left) / scale, (cy + bh / 2 - top) / scale], axis=1)


def _iou(box, boxes):
    ix = np.clip(np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0]), 0, None)
    iy = np.clip(np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1]), 0, None)
    inter = ix * iy
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    return inter / (area + areas - inter)


def test_a_real_coco_detector_finds_the_photo_actors(shared):
    import onnxruntime as ort
    model = shared / "models" / "yolov8n_seg_320.onnx"
    if not model.is_file():
        pytest.skip(f"{model} absent")
    session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    seq = prepare("people_photo", frames=300, size=(320, 240),
                  people_dir=shared / "data" / "images" / "people")
    found = total = 0
    for i in range(0, 300, 30):
        frame = seq.sensor(i)
        dets = _detect_people(session, frame.rgb)
        for k in np.unique(frame.instance[frame.instance > 0]):
            v, u = np.nonzero(frame.instance == k)
            if len(u) < 1500:
                continue
            total += 1
            box = np.array([u.min(), v.min(), u.max() + 1, v.max() + 1], float)
            found += bool(len(dets)) and _iou(box, dets).max() >= 0.5
    assert total >= 15
    assert found / total >= 0.7, f"{found}/{total} photo actors detected"


def test_config_file_matches_the_code_defaults():
    data = yaml.safe_load((REPO / "configs" / "synth.yaml").read_text())
    defaults = {f.name: getattr(SynthConfig(), f.name) for f in dataclasses.fields(SynthConfig)
                if f.name != "extra"}
    assert data == defaults


def test_overrides_and_unknown_options(tmp_path):
    seq = prepare("walking_xyz", frames=2, size=TINY, people=4, motion_blur="true")
    assert len(seq.actors.actors) == 4 and seq.cfg.motion_blur is True
    with pytest.raises(DatasetError, match="unknown synth option 'peple'"):
        prepare("walking_xyz", frames=2, size=TINY, peple=4)
    with pytest.raises(DatasetError, match="unknown preset"):
        prepare("walking_nowhere", frames=2, size=TINY)


def test_bad_windows_and_trajectory_files_name_the_problem(tmp_path, shared):
    gt = shared / "data" / "tum_gt" / "rgbd_dataset_freiburg3_walking_xyz-groundtruth.txt"
    with pytest.raises(DatasetError, match="trajectory has .* s left"):
        prepare("walking_xyz", frames=5000, size=TINY, trajectory=gt)
    with pytest.raises(DatasetError, match="past the trajectory's end"):
        prepare("walking_xyz", frames=2, size=TINY, trajectory=gt, start=1000.0)
    with pytest.raises(DatasetError, match="start must be >= 0"):
        prepare("walking_xyz", frames=2, size=TINY, trajectory=gt, start=-1.0)
    bad = tmp_path / "bad.txt"
    bad.write_text("1.0 0 0 0 0 0 0 1\n2.0 0 0 zero 0 0 0 1\n")
    with pytest.raises(DatasetError, match="bad.txt"):
        prepare("walking_xyz", frames=2, size=TINY, trajectory=bad)
    with pytest.raises(DatasetError, match="not found"):
        prepare("walking_xyz", frames=2, size=TINY, trajectory=tmp_path / "none.txt")
    with pytest.raises(DatasetError, match="size"):
        prepare("walking_xyz", frames=2, size=(0, 48))


def test_cli_reports_errors_as_one_line(tmp_path, capsys):
    rc = main(["synth", "--preset", "walking_xyz", "--size", "64by48", "--out", str(tmp_path)])
    assert rc == 2
    assert "argument --size: must look like WIDTHxHEIGHT (e.g. 640x480)" in capsys.readouterr().err
    assert main(["synth", "--list-presets"]) == 0
    listing = capsys.readouterr().out
    assert all(p in listing for p in PRESETS)


def test_user_trajectory_and_start_window(tmp_path, shared):
    gt = shared / "data" / "tum_gt" / "rgbd_dataset_freiburg3_walking_rpy-groundtruth.txt"
    out = generate("walking_xyz", tmp_path / "u", frames=3, size=TINY, trajectory=gt, start=2.5,
                   cloud_views=1)
    meta = json.loads((out / "synth.json").read_text())
    assert meta["trajectory"]["path"] == str(gt.resolve())
    first = float(gt.read_text().splitlines()[3].split()[0])
    assert open_sequence(out).timestamps[0] == pytest.approx(first + 2.5, abs=1e-6)


def test_fallback_procedural_trajectory_is_recorded(tmp_path, monkeypatch):
    monkeypatch.setattr(gen, "tum_gt_dirs", lambda: [tmp_path / "nowhere"])
    out = generate("walking_static", tmp_path / "p", frames=3, size=TINY, cloud_views=1)
    meta = json.loads((out / "synth.json").read_text())
    assert meta["trajectory"]["source"] == "procedural"
    assert meta["trajectory"]["mimics"] == "freiburg3_walking_static"


def test_procedural_trajectories_have_their_sequence_character():
    def motion(kind):
        t, poses = procedural_trajectory(kind, seed=0)
        step = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1).mean() * 100  # m/s
        cos = (np.einsum("nij,nij->n", poses[1:, :3, :3], poses[:-1, :3, :3]) - 1) / 2
        turn = np.degrees(np.arccos(np.clip(cos, -1, 1))).mean() * 100  # deg/s
        return step, turn

    xyz, static, rpy, half = (motion(k) for k in
                              ("walking_xyz", "walking_static", "walking_rpy",
                               "walking_halfsphere"))
    assert static[0] < 0.05 and static[0] < xyz[0] / 5
    assert rpy[1] > 3 * xyz[1] and rpy[0] < xyz[0]
    assert half[0] > 0.1 and half[1] > 5


def test_intrinsics_scale_with_the_width_and_keep_square_pixels():
    cfg = SynthConfig()
    cam = gen.scaled_intrinsics(cfg, 320, 240)
    assert (cam.fx, cam.fy) == (cfg.fx / 2, cfg.fy / 2)
    assert (cam.cx, cam.cy) == ((cfg.cx + 0.5) / 2 - 0.5, (cfg.cy + 0.5) / 2 - 0.5)
    wide = gen.scaled_intrinsics(cfg, 640, 360)
    assert (wide.fx, wide.fy) == (cfg.fx, cfg.fy)
    assert wide.cy == pytest.approx((cfg.cy + 0.5) * 0.75 - 0.5)


@pytest.mark.parametrize("preset", ["walking_xyz", "walking_halfsphere"])
def test_frames_carry_orb_features_everywhere(preset):
    import cv2

    seq = prepare(preset, frames=300, size=(320, 240), seed=0)
    orb = cv2.ORB_create(nfeatures=1200)
    for i in (0, 150, 299):
        grey = cv2.cvtColor(seq.sensor(i).rgb, cv2.COLOR_RGB2GRAY)
        points = np.array([k.pt for k in orb.detect(grey, None)])
        assert len(points) > 500
        cells = {(int(x // 80), int(y // 60)) for x, y in points}  # a 4x4 grid
        assert len(cells) >= 12


@pytest.mark.parametrize("name", ["walking_xyz", "walking_static", "walking_rpy",
                                  "walking_halfsphere"])
def test_the_room_keeps_textured_structure_in_range_along_the_trajectories(name, tum_gt,
                                                                            monkeypatch):
    path = tum_gt / f"rgbd_dataset_freiburg3_{name}-groundtruth.txt"
    real = prepare("static", size=(64, 48), trajectory=path)
    monkeypatch.setattr(gen, "tum_gt_dirs", lambda: [])
    procedural = prepare(name, size=(64, 48), people=0)
    assert procedural.source["source"] == "procedural"
    for seq in (real, procedural):
        for i in range(0, len(seq), 45):
            fr = seq.render(i, with_actors=False)
            in_range = (fr.static_depth >= 0.5) & (fr.static_depth <= 4.5)
            assert in_range.mean() > 0.6, (name, i, in_range.mean())
            assert fr.static_rgb.std() > 0.05  # textured, not a blank wall


def test_output_folder_rules(tmp_path):
    out = generate("static", tmp_path / "s", frames=3, size=TINY, cloud_views=1)
    stale = out / "rgb" / "stale.png"
    stale.write_bytes(b"x")
    generate("static", out, frames=2, size=TINY, cloud_views=1)  # replaces an earlier output
    assert not stale.exists() and len(open_sequence(out)) == 2
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    with pytest.raises(DatasetError, match="not empty"):
        generate("static", foreign, frames=2, size=TINY)
    assert (foreign / "notes.txt").read_text() == "keep me"


def test_synth_never_needs_the_compiled_core():
    import subprocess
    import sys

    code = ("import sys; from dags_slam.synth import prepare; "
            "prepare('walking_xyz', frames=2, size=(32, 24)).sensor(0); "
            "print('dags_slam._core' in sys.modules)")
    env = {"PYTHONPATH": str(REPO / "python"), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=REPO, check=True)
    assert out.stdout.strip() == "False"


def test_a_real_coco_detector_finds_the_posters(shared):
    import onnxruntime as ort
    model = shared / "models" / "yolov8n_seg_320.onnx"
    if not model.is_file():
        pytest.skip(f"{model} absent")
    session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    seq = prepare("people_posters", frames=300, size=(320, 240),
                  people_dir=shared / "data" / "images" / "people")
    cam = seq.camera
    found = total = 0
    for i in range(0, 300, 15):
        frame = seq.sensor(i)
        dets = _detect_people(session, frame.rgb)
        camera_from_world = np.linalg.inv(seq.poses[i])
        for _, card in _poster_cards(seq):
            corners = card.bounding_points() @ camera_from_world[:3, :3].T \
                + camera_from_world[:3, 3]
            u = cam.fx * corners[:, 0] / corners[:, 2] + cam.cx
            v = cam.fy * corners[:, 1] / corners[:, 2] + cam.cy
            if u.min() < 0 or v.min() < 0 or u.max() >= cam.width or v.max() >= cam.height:
                continue  # not wholly in view
            # The photo's opaque texels as seen (not hidden by a walker): its box.
            box_pixels = np.zeros(frame.instance.shape, bool)
            box_pixels[int(v.min()):int(v.max()) + 1, int(u.min()):int(u.max()) + 1] = True
            if (frame.instance[box_pixels] > 0).mean() > 0.1:
                continue  # a walker in front
            total += 1
            box = np.array([u.min(), v.min(), u.max(), v.max()])
            found += bool(len(dets)) and _iou(box, dets).max() >= 0.4
    assert total >= 10
    assert found / total >= 0.7, f"{found}/{total} posters detected"
