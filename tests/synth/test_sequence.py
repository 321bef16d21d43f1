"""`dags-slam synth --preset walking_xyz --frames 60`: format, poses, depth, masks, dynamics."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from dags_slam.datasets import Intrinsics, open_sequence, read_point_cloud
from dags_slam.synth.generator import prepare
from dags_slam.synth.raycast import zbuffer
from dags_slam.synth.sensor import DepthModel

FRAMES, SIZE = 60, (160, 120)  # as the walking_xyz fixture of tests/synth/conftest.py


def read_tum_raw(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Independent TUM reader: (stamps, (N, 7) tx ty tz qx qy qz qw), repeated stamps dropped."""
    rows = np.loadtxt(path, comments="#")
    _, first = np.unique(rows[:, 0], return_index=True)
    rows = rows[np.sort(first)]
    return rows[:, 0], rows[:, 1:]


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def slerp(q0: np.ndarray, q1: np.ndarray, f: float) -> np.ndarray:
    q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
    dot = q0 @ q1
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9999999:
        q = q0 + f * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(dot)
    return (np.sin((1 - f) * theta) * q0 + np.sin(f * theta) * q1) / np.sin(theta)


def test_loader_reads_back_poses_intrinsics_and_layout(walking_xyz, walking_xyz_meta):
    seq = open_sequence(walking_xyz)
    assert len(seq) == FRAMES
    k = walking_xyz_meta["intrinsics"]
    assert seq.intrinsics == Intrinsics.from_yaml(walking_xyz / "intrinsics.yaml")
    assert (seq.intrinsics.width, seq.intrinsics.height) == SIZE
    # TUM fr3 intrinsics scaled to 160x120 with pixel centres at integer coordinates.
    assert seq.intrinsics.fx == pytest.approx(535.4 / 4, abs=1e-6)
    assert seq.intrinsics.cx == pytest.approx((320.1 + 0.5) / 4 - 0.5, abs=1e-6)
    assert seq.intrinsics.fx == pytest.approx(k["fx"], abs=1e-6)
    assert seq.intrinsics.depth_scale == 5000.0
    np.testing.assert_allclose(np.diff(seq.timestamps), 1 / 30, atol=2e-6)
    gt_stamps, gt_poses = seq.groundtruth
    for i, frame in enumerate(seq):
        np.testing.assert_allclose(frame.world_from_camera, gt_poses[i], atol=1e-12)
        assert frame.rgb.shape == (SIZE[1], SIZE[0], 3)
        assert frame.depth.shape == (SIZE[1], SIZE[0])
        assert frame.instance_mask.dtype == np.uint16
        assert frame.dynamic_mask is not None and frame.static_rgb is not None
    assert seq.classes == {1: 0, 2: 0}
    assert walking_xyz_meta["trajectory"]["source"] == "file"
    cloud = read_point_cloud(seq.static_cloud_path)
    assert len(cloud) > 10_000 and np.isfinite(cloud).all()
    lo = np.array(walking_xyz_meta["layout"]["room_lo"])
    hi = np.array(walking_xyz_meta["layout"]["room_hi"])
    assert (cloud >= lo - 1e-4).all() and (cloud <= hi + 1e-4).all()


def test_ground_truth_equals_the_resampled_input_trajectory(walking_xyz, walking_xyz_meta,
                                                           tum_gt):
    source = Path(walking_xyz_meta["trajectory"]["path"])
    assert source == (tum_gt / "rgbd_dataset_freiburg3_walking_xyz-groundtruth.txt").resolve()
    stamps, rows = read_tum_raw(source)
    scene_from_input = np.array(walking_xyz_meta["scene_from_input"])
    seq = open_sequence(walking_xyz)
    assert seq.timestamps[0] == pytest.approx(stamps[0], abs=1e-6)
    for frame in seq:
        t = frame.timestamp
        j = np.searchsorted(stamps, t, side="right") - 1
        j = min(j, len(stamps) - 2)
        f = (t - stamps[j]) / (stamps[j + 1] - stamps[j])
        pose = np.eye(4)
        pose[:3, :3] = quat_to_matrix(slerp(rows[j, 3:], rows[j + 1, 3:], f))
        pose[:3, 3] = (1 - f) * rows[j, :3] + f * rows[j + 1, :3]
        np.testing.assert_allclose(frame.world_from_camera, scene_from_input @ pose, atol=2e-6)
    # The scene frame is a rigid transform with z up.
    rot = scene_from_input[:3, :3]
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)


def _slab_hits(origin, dirs, centre, half, rot):
    """Independent ray/oriented-box test: entry distance (inf = miss) for (N, 3) rays."""
    o = (origin - centre) @ rot
    d = dirs @ rot
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    t_in = np.nanmax(np.minimum(t1, t2), axis=1)
    t_out = np.nanmin(np.maximum(t1, t2), axis=1)
    return np.where((t_in <= t_out) & (t_out > 0), t_in, np.inf)


def test_depth_on_the_front_wall_is_the_ray_plane_distance_within_the_noise_model(
        walking_xyz, walking_xyz_meta):
    layout = walking_xyz_meta["layout"]
    lo, hi = np.array(layout["room_lo"]), np.array(layout["room_hi"])
    cfg = walking_xyz_meta["config"]
    k = walking_xyz_meta["intrinsics"]
    model = DepthModel(fx=k["fx"], native_fx=cfg["fx"], sigma0=cfg["sigma0"], sigma2=cfg["sigma2"],
                       baseline_m=cfg["baseline_m"], subpixel=cfg["subpixel"])
    seq = open_sequence(walking_xyz)
    v, u = np.mgrid[0 : k["height"], 0 : k["width"]]
    dirs_cam = np.stack([(u - k["cx"]) / k["fx"], (v - k["cy"]) / k["fy"],
                         np.ones(u.shape)], axis=-1).reshape(-1, 3)
    residuals, sigmas, steps, holes, count = [], [], [], 0, 0
    for frame in list(seq)[::6]:
        pose = frame.world_from_camera
        dirs = dirs_cam @ pose[:3, :3].T
        origin = pose[:3, 3]
        with np.errstate(divide="ignore"):
            exits = np.maximum((lo - origin) / dirs, (hi - origin) / dirs)
        t_wall = exits[:, 0]
        on_wall = (exits.argmin(axis=1) == 0) & (dirs[:, 0] > 0)
        for item in layout["furniture"]:
            if item["type"] == "box":
                t = _slab_hits(origin, dirs, np.array(item["centre"]), np.array(item["half"]),
                               np.array(item["rotation"]))
            else:  # ellipsoid: its bounding box
                t = _slab_hits(origin, dirs, np.array(item["centre"]), np.array(item["radii"]),
                               np.eye(3))
            on_wall &= ~np.isfinite(t) | (t > t_wall)
        on_wall &= frame.instance_mask.ravel() == 0
        on_wall &= (t_wall > 0.5) & (t_wall < 4.9)
        measured = frame.depth.ravel()[on_wall]
        z = t_wall[on_wall]
        count += len(z)
        holes += int((measured == 0).sum())
        ok = measured > 0
        residuals.append(measured[ok] - z[ok])
        sigmas.append(model.sigma(z[ok]))
        steps.append(model.quantisation_step(z[ok]))
    res, sig, step = (np.concatenate(a) for a in (residuals, sigmas, steps))
    assert count > 5000
    assert holes / count < 0.15
    # Every sample lies within 5 sigma of noise + one quantisation step + the PNG's 0.2 mm.
    assert (np.abs(res) <= 5 * sig + step + 2e-4).all()
    # And the spread is the model's: noise and quantisation (uniform, step^2 / 12) combined.
    expected = np.sqrt(np.mean(sig**2 + step**2 / 12))
    assert 0.8 < res.std() / expected < 1.2
    assert abs(res.mean()) < 0.2 * expected


def test_masks_are_exactly_where_actor_depth_wins(walking_xyz):
    seq = prepare("walking_xyz", frames=FRAMES, size=SIZE, seed=0)
    loaded = open_sequence(walking_xyz)
    cam = seq.camera
    covered = 0
    for i in range(0, FRAMES, 7):
        pose, t = seq.poses[i], float(seq.times[i])
        static_depth, _ = zbuffer(cam, pose, seq.layout.primitives)
        best = static_depth.copy()
        expected = np.zeros(static_depth.shape, np.uint16)
        for instance, actor in enumerate(seq.actors.actors, start=1):
            depth, _ = zbuffer(cam, pose, actor.primitives(t))
            wins = depth < best
            expected[wins] = instance
            best = np.minimum(best, depth)
        written = cv2.imread(str(walking_xyz / "masks" / f"{loaded[i].stem}.png"),
                             cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(written, expected)
        covered += int((expected > 0).sum())
    assert covered > 0


def test_actor_free_frame_equals_the_normal_frame_outside_the_masks(walking_xyz):
    seq = prepare("walking_xyz", frames=FRAMES, size=SIZE, seed=0)
    for i in (0, 20, 40, 59):
        fr = seq.render(i)
        outside = fr.instance == 0
        assert (~outside).any() or i == 0
        np.testing.assert_array_equal(fr.depth[outside], fr.static_depth[outside])
        np.testing.assert_array_equal(fr.rgb[outside], fr.static_rgb[outside])
        # Inside the masks the actor is in front of the static scene.
        assert (fr.depth[~outside] < fr.static_depth[~outside]).all()
    # The written colour frames (same sensor noise stream, no blur) agree too.
    loaded = open_sequence(walking_xyz)
    for frame in list(loaded)[::10]:
        outside = frame.instance_mask == 0
        np.testing.assert_array_equal(frame.rgb[outside], frame.static_rgb[outside])


def _instance_speed(actor, t: float, dt: float = 0.004) -> float:
    """Upper bound of the actor's surface speed: fastest corner of its parts' bounding boxes."""
    before = [p.bounding_points() for p in actor.primitives(t - dt)]
    after = [p.bounding_points() for p in actor.primitives(t + dt)]
    return max(float(np.linalg.norm(a - b, axis=1).max()) for a, b in zip(after, before)) / (2 * dt)


def test_dynamic_bit_implies_an_instance_moving_faster_than_1cm_per_s(walking_xyz):
    seq = prepare("walking_xyz", frames=FRAMES, size=SIZE, seed=0)
    loaded = open_sequence(walking_xyz)
    dynamic_frames = still_instances = 0
    for i, frame in enumerate(loaded):
        dynamic = frame.dynamic_mask > 0
        masks = frame.instance_mask
        assert (masks[dynamic] > 0).all(), "dynamic pixel outside every instance"
        for instance in np.unique(masks[masks > 0]):
            speed = _instance_speed(seq.actors.actors[instance - 1], float(seq.times[i]))
            moving = dynamic[masks == instance].any()
            if moving:
                assert speed > 0.01, (i, instance, speed)
                dynamic_frames += 1
            if speed < 0.01:
                still_instances += 1
                assert not moving
    assert dynamic_frames > 10


def test_static_cloud_is_a_dense_sample_of_the_visible_static_surfaces(walking_xyz):
    from scipy.spatial import cKDTree

    cloud = read_point_cloud(walking_xyz / "static_cloud.ply")
    tree = cKDTree(cloud)
    # <= 1 cm spacing: every point has a neighbour within 1 cm (grid step on each surface).
    sample = cloud[:: max(1, len(cloud) // 20000)]
    dist, _ = tree.query(sample, k=2)
    assert dist[:, 1].max() <= 0.01 + 1e-6
    # Complete: what frame 0 sees of the static scene (noise-free) lies on the cloud.
    seq = prepare("walking_xyz", frames=FRAMES, size=SIZE, seed=0)
    fr = seq.render(0, with_actors=False)
    pose, cam = seq.poses[0], seq.camera
    v, u = np.nonzero(np.isfinite(fr.static_depth) & (fr.static_depth < 5.0))
    z = fr.static_depth[v, u]
    pc = np.stack([(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z], axis=1)
    world = pc @ pose[:3, :3].T + pose[:3, 3]
    near, _ = tree.query(world)
    assert np.mean(near < 0.0075) > 0.99  # half the grid diagonal ~ 0.71 cm
    assert np.isfinite(cloud).all()


def test_motion_blur_smears_fast_rotations_and_is_off_by_default():
    sharp = prepare("walking_rpy", frames=240, size=(160, 120), seed=0, motion_blur=False,
                    rgb_noise_sigma=0.0)
    blurred = prepare("walking_rpy", frames=240, size=(160, 120), seed=0, rgb_noise_sigma=0.0)
    assert prepare("walking_xyz", frames=2, size=(32, 24)).cfg.motion_blur is False
    assert blurred.cfg.motion_blur is True
    # The frame where the camera turns fastest.
    rot = sharp.poses[:, :3, :3]
    cos = (np.einsum("nij,nij->n", rot[1:], rot[:-1]) - 1) / 2
    i = int(np.argmin(cos)) + 1
    a = sharp.sensor(i).rgb.astype(np.float32)
    b = blurred.sensor(i).rgb.astype(np.float32)
    lap_a = cv2.Laplacian(cv2.cvtColor(a, cv2.COLOR_RGB2GRAY), cv2.CV_32F).var()
    lap_b = cv2.Laplacian(cv2.cvtColor(b, cv2.COLOR_RGB2GRAY), cv2.CV_32F).var()
    assert lap_b < 0.8 * lap_a
