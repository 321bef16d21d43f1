"""Tracking front-end from Python: config loading, the instance → MP prior image, the binding
on a real TUM photo warped by known poses, the epipolar API, and the `track` CLI end to end."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from dags_slam import _core, yamlio
from dags_slam.cli import main as cli_main
from dags_slam.datasets import read_trajectory, write_trajectory
from dags_slam.errors import DagsError
from dags_slam.eval import ate
from dags_slam.geometry import se3_exp
from dags_slam.tracking import (
    DEFAULT_CONFIG,
    TrackingSettings,
    load_config,
    make_tracker,
    motion_prior_image,
)

FX, FY, CX, CY, W, H = 525.0, 525.0, 319.5, 239.5, 640, 480
K = np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1.0]])
PLANE_DEPTH = 2.0


def camera_from_world(i: int) -> np.ndarray:
    """Frame i of a small hand-held motion: 8 mm and ~0.25° per frame."""
    return se3_exp(np.array([0.006, -0.004, 0.004, 0.003, 0.004, -0.002]) * i)


def render_plane(texture: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The photo on the plane z = 2 m of the world (= reference camera), seen by T."""
    R, t = T[:3, :3], T[:3, 3]
    n = np.array([0.0, 0.0, 1.0])
    Hmat = K @ (R + np.outer(t, n) / PLANE_DEPTH) @ np.linalg.inv(K)
    rgb = cv2.warpPerspective(texture, Hmat, (W, H), flags=cv2.INTER_LINEAR)
    inside = cv2.warpPerspective(np.full((H, W), 255, np.uint8), Hmat, (W, H)) == 255
    # Depth of the plane: n' = R n, d' = d + n'·t, z = d' / (n' · K⁻¹ p).
    n_cam = R @ n
    d_cam = PLANE_DEPTH + n_cam @ t
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.stack([(u - CX) / FX, (v - CY) / FY, np.ones_like(u, float)], -1)
    depth = (d_cam / (rays @ n_cam)).astype(np.float32)
    depth[~inside] = 0.0
    return rgb, depth


@pytest.fixture(scope="module")
def photo(shared):
    bgr = cv2.imread(str(shared / "data" / "tum_frame" / "TUM_color.png"), cv2.IMREAD_COLOR)
    assert bgr is not None and bgr.shape == (H, W, 3)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def pose_error(est: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    d = np.linalg.inv(est) @ truth
    angle = np.degrees(np.arccos(np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)))
    return float(angle), float(np.linalg.norm(d[:3, 3]))


def test_default_config_is_the_engine_default_and_the_yaml_file():
    settings = load_config()
    assert settings.tracking == _core.TrackingConfig()
    assert settings.tracking == _core.TrackingConfig.from_yaml(DEFAULT_CONFIG)
    assert settings.mp == _core.MpConfig()
    # Values as written in configs/tracking.yaml, read through the one YAML reader.
    on_disk = yamlio.load_file(DEFAULT_CONFIG)
    assert settings.tracking.get("orb.n_features") == on_disk["orb"]["n_features"] == 1200
    assert settings.tracking.pose == on_disk["pose"]
    assert settings.tracking.min_inliers == on_disk["min_inliers"]
    assert yamlio.loads(settings.tracking.to_yaml()) == on_disk


def test_config_set_changes_one_field_and_validates():
    config = _core.TrackingConfig()
    config.set("pose.use_motion_prob", False)
    assert config.get("pose.use_motion_prob") is False
    expected = _core.TrackingConfig.from_yaml_str("pose:\n  use_motion_prob: false\n")
    assert config == expected and config != _core.TrackingConfig()
    tracker = _core.Tracker(FX, FY, CX, CY, W, H, config)
    assert tracker.config == expected
    with pytest.raises(KeyError, match="pose.use_motion_probs"):
        config.set("pose.use_motion_probs", False)
    with pytest.raises(ValueError, match="pose.tau_min"):
        config.set("pose.tau_min", 1.5)
    with pytest.raises(ValueError, match="orb.n_features"):
        config.set("orb.n_features", 2.5)
    assert config == expected  # a refused set changes nothing
    with pytest.raises(AttributeError, match="no tracking config field `posee`"):
        _ = config.posee


def test_bad_configs_name_the_file_and_the_field(tmp_path):
    bad = tmp_path / "t.yaml"
    bad.write_text("orb:\n  n_features: many\n")
    with pytest.raises(DagsError, match=r"t\.yaml.*orb\.n_features"):
        load_config(bad)
    bad.write_text("prior:\n  person: 1.0\n")  # the old class table: now an unknown field
    with pytest.raises(DagsError, match=r"t\.yaml.*unknown field `prior`"):
        load_config(bad)
    bad.write_text("orb:\n  n_features: 2.5\n")
    with pytest.raises(DagsError, match=r"t\.yaml.*orb\.n_features"):
        load_config(bad)
    with pytest.raises(DagsError, match="missing.yaml"):
        load_config(tmp_path / "missing.yaml")


class _Intrinsics:
    fx, fy, cx, cy, width, height = FX, FY, CX, CY, W, H


def test_motion_prior_image_uses_class_groups():
    settings = TrackingSettings()
    mp = _core.MpConfig()
    person = np.zeros((4, 5), bool)
    person[0, :2] = True
    chair = np.zeros((4, 5), bool)
    chair[0, 1:3] = True
    unclassed = np.zeros((4, 5), bool)
    unclassed[3, 4] = True
    prior = motion_prior_image((4, 5), [(person, 0), (chair, 56), (unclassed, -1)], settings)
    assert prior.dtype == np.float32
    # μ from the one table, MpConfig's `semantic` section (configs/mp.yaml).
    assert prior[0, 0] == mp.get("semantic.person") == 1.0  # person wins the overlap
    assert prior[0, 1] == 1.0
    assert prior[0, 2] == np.float32(mp.get("semantic.chair")) == np.float32(0.3)
    assert prior[3, 4] == np.float32(mp.get("semantic.unknown_class")) == np.float32(0.05)
    assert prior[2, 2] == np.float32(mp.get("semantic.background")) == np.float32(0.05)
    with pytest.raises(DagsError):
        motion_prior_image((4, 5), [(np.zeros((2, 2), bool), 0)])


def test_motion_prior_image_follows_the_mp_config():
    # A changed μ (group value or per-class override) reaches the tracker's prior image.
    mp = _core.MpConfig()
    mp.set("semantic.chair", 0.6)
    mp.set("semantic.class_overrides.dog", 0.25)
    mp.set("semantic.background", 0.01)
    settings = TrackingSettings(mp=mp)
    chair = np.zeros((2, 2), bool)
    chair[0, 0] = True
    dog = np.zeros((2, 2), bool)
    dog[1, 1] = True
    prior = motion_prior_image((2, 2), [(chair, 56), (dog, 16)], settings)
    np.testing.assert_array_equal(prior, np.float32([[0.6, 0.01], [0.01, 0.25]]))


def _photo_run(photo, settings=None):
    """Worst pose error and the per-frame outputs over the 10 warped photo frames."""
    tracker = make_tracker(_Intrinsics(), settings)
    worst, outputs = (0.0, 0.0), []
    for i in range(10):
        rgb, depth = render_plane(photo, camera_from_world(i))
        out = tracker.track(float(i), rgb, depth)
        if i == 0:
            assert out["state"] == "initialised"
            continue
        assert out["state"] == "tracking", (i, out)
        r, t = pose_error(out["camera_from_world"], camera_from_world(i))
        worst = (max(worst[0], r), max(worst[1], t))
        assert out["n_inliers"] >= 100
        # No prior: every MP is 0, so the support is the inlier count.
        assert out["inlier_support"] == out["n_inliers"]
        assert np.allclose(out["world_from_camera"] @ out["camera_from_world"], np.eye(4))
        assert 0.0 <= out["inconsistency"] <= 1.0
        for key in ("features_ms", "matching_ms", "pose_ms"):
            assert out[key] >= 0.0
        # The per-keypoint arrays agree with the counts and lie in the image.
        kp, uv, inl = out["keypoints"], out["correspondence_uv"], out["correspondence_inlier"]
        assert kp.shape == (out["n_features"], 2) and uv.shape == (out["n_matches"], 2)
        assert inl.dtype == bool and int(inl.sum()) == out["n_inliers"]
        for pts in (kp, uv):
            assert (pts >= -0.5).all() and (pts[:, 0] < W).all() and (pts[:, 1] < H).all()
        outputs.append(out)
    return worst, outputs


def _distance_to_nearest_keypoint(out) -> np.ndarray:
    kp, uv = out["keypoints"], out["correspondence_uv"]
    return np.linalg.norm(uv[:, None, :] - kp[None, :, :], axis=2).min(axis=1)


def test_tracks_real_photo_warped_by_known_poses(photo):
    worst, outputs = _photo_run(photo)
    assert worst[0] < 0.2 and worst[1] < 0.01, worst
    # Correspondences are keypoints moved by the sub-pixel alignment, within its travel limit
    # (1.5 px x 1.2^octave, at most 1.5 x 1.2^7 px); most of them move.
    shifts = np.concatenate([_distance_to_nearest_keypoint(out) for out in outputs])
    assert shifts.max() <= 1.5 * 1.2**7 + 1e-3
    assert np.mean(shifts > 1e-3) > 0.5, np.mean(shifts > 1e-3)
    # Without it every correspondence is one of the frame's keypoints.
    settings = load_config()
    settings.tracking.set("subpixel.enabled", False)
    worst_plain, outputs = _photo_run(photo, settings)
    assert worst_plain[0] < 0.2 and worst_plain[1] < 0.01, worst_plain
    for out in outputs:
        kp, uv = out["keypoints"], out["correspondence_uv"]
        assert np.isin(uv.view(np.complex64), kp.view(np.complex64)).all()
    print(f"worst error with sub-pixel alignment {worst}, without {worst_plain} (deg, m)")


def test_binding_rejects_bad_frames(photo):
    tracker = make_tracker(_Intrinsics())
    rgb, depth = render_plane(photo, camera_from_world(0))
    with pytest.raises(ValueError, match="rgb"):
        tracker.track(0.0, rgb[:10], depth)
    with pytest.raises(ValueError, match="depth"):
        tracker.track(0.0, rgb, depth[:, :10])
    bad = depth.copy()
    bad[5, 5] = np.nan
    with pytest.raises(ValueError, match="depth"):
        tracker.track(0.0, rgb, bad)
    with pytest.raises(ValueError, match="motion prior"):
        tracker.track(0.0, rgb, depth, np.full((H, W), 1.5, np.float32))
    with pytest.raises(TypeError, match="config"):  # a typed TrackingConfig, not a dict
        _core.Tracker(FX, FY, CX, CY, W, H, {"no.such": 1})


def test_mp_engine_interface_round_trip(photo):
    tracker = make_tracker(_Intrinsics())
    rgb, depth = render_plane(photo, camera_from_world(0))
    tracker.track(0.0, rgb, depth)
    ids, positions, mp = tracker.map_points()
    assert len(ids) > 500 and positions.shape == (len(ids), 3)
    # Map points lie on the plane z = 2 m of the world (= first camera).
    assert np.allclose(positions[:, 2], PLANE_DEPTH, atol=0.01)
    assert np.all(mp == 0.0)
    assert tracker.set_motion_probabilities(ids[:7], np.full(7, 0.8)) == 7
    assert np.count_nonzero(tracker.map_points()[2] == 0.8) == 7
    with pytest.raises(ValueError):
        tracker.set_motion_probabilities(ids[:2], np.array([0.1, 2.0]))


def test_epipolar_api_against_pose():
    rel = se3_exp(np.array([0.1, 0.02, -0.03, 0.02, -0.05, 0.01]))
    F = _core.fundamental_from_pose(FX, FY, CX, CY, rel)
    rng = np.random.default_rng(0)
    uv1 = rng.uniform([20, 20], [620, 460], (40, 2))
    z = rng.uniform(1.0, 3.0, 40)
    pts = np.c_[(uv1 - [CX, CY]) / [FX, FY] * z[:, None], z]
    cam2 = pts @ rel[:3, :3].T + rel[:3, 3]
    uv2 = cam2[:, :2] / cam2[:, 2:] * [FX, FY] + [CX, CY]
    x1, x2 = np.c_[uv1, np.ones(40)], np.c_[uv2, np.ones(40)]
    assert np.abs(np.sum(x2 * (x1 @ F.T), axis=1)).max() < 1e-9
    # Push half the matches 2 px off their epipolar lines.
    lines = x1 @ F.T
    normals = lines[:, :2] / np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
    ids = np.repeat(np.arange(4, dtype=np.uint64), 10)
    moved = uv2 + normals * 2.0 * (ids[:, None] >= 2)
    out_ids, median, count, static, method = _core.epipolar_verify(
        FX, FY, CX, CY, rel, ids, uv1, moved, z
    )
    assert method == "epipolar"
    assert list(out_ids) == [0, 1, 2, 3] and list(count) == [10] * 4
    assert list(static) == [True, True, False, False]
    assert np.allclose(median[2:], 2.0, atol=1e-6)
    F8, inliers = _core.fundamental_ransac(uv1, uv2, 0.5, 100, 1)
    assert inliers.all()
    assert np.abs(np.sum(x2 * (x1 @ F8.T), axis=1)).max() < 1e-6


def write_tum_folder(root, photo, n):
    """A TUM-layout folder of the warped photo with a fake person and a class -1 mover mask."""
    for sub in ("rgb", "depth", "masks"):
        (root / sub).mkdir(parents=True)
    stamps = 100.0 + np.arange(n) / 30.0
    rgb_lines, depth_lines, poses = [], [], []
    for i, t in enumerate(stamps):
        rgb, depth = render_plane(photo, camera_from_world(i))
        name = f"{t:.6f}.png"
        cv2.imwrite(str(root / "rgb" / name), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(root / "depth" / name), np.round(depth * 5000).astype(np.uint16))
        mask = np.zeros((H, W), np.uint16)
        mask[100:200, 100:250] = 1  # a "person" (COCO 0): prior 1.0 there
        mask[300:350, 400:500] = 2  # a class -1 mover: background prior, left to geometry
        cv2.imwrite(str(root / "masks" / name), mask)
        rgb_lines.append(f"{t:.6f} rgb/{name}")
        depth_lines.append(f"{t:.6f} depth/{name}")
        poses.append(np.linalg.inv(camera_from_world(i)))
    (root / "rgb.txt").write_text("# rgb\n" + "\n".join(rgb_lines) + "\n")
    (root / "depth.txt").write_text("# depth\n" + "\n".join(depth_lines) + "\n")
    (root / "masks" / "classes.json").write_text(json.dumps({"1": 0, "2": -1}))
    (root / "intrinsics.yaml").write_text(
        f"fx: {FX}\nfy: {FY}\ncx: {CX}\ncy: {CY}\nwidth: {W}\nheight: {H}\ndepth_scale: 5000\n"
    )
    write_trajectory(root / "groundtruth.txt", stamps, np.stack(poses))
    return stamps


def test_track_cli_writes_tum_trajectory(tmp_path, photo):
    seq = tmp_path / "seq"
    write_tum_folder(seq, photo, 8)
    for flags in ([], ["--gt-masks"], ["--masks", str(seq / "masks")]):
        out = tmp_path / f"traj{len(flags)}.txt"
        stats = tmp_path / f"stats{len(flags)}.jsonl"
        code = cli_main(["track", str(seq), "--out", str(out), "--stats", str(stats), *flags])
        assert code == 0
        est_t, est_T = read_trajectory(out)
        gt_t, gt_T = read_trajectory(seq / "groundtruth.txt")
        assert len(est_t) == 8
        assert ate(gt_t, gt_T, est_t, est_T).rmse < 0.01
        rows = [json.loads(line) for line in stats.read_text().splitlines()]
        assert [r["state"] for r in rows][1:] == ["tracking"] * 7
        # With a prior the "person" box is rejected; the class -1 mover keeps the background
        # prior (SPEC: mu(-1) = mu(bg)), left to the geometric MP.
        if flags:
            assert max(r["n_rejected_dynamic"] for r in rows) > 0


def test_track_cli_errors_are_one_line(tmp_path, capsys):
    code = cli_main(["track", str(tmp_path / "nope"), "--out", str(tmp_path / "t.txt")])
    assert code == 2
    assert "not found" in capsys.readouterr().err
