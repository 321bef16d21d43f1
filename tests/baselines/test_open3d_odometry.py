"""The Open3D RGB-D odometry baseline: it recovers a generated static trajectory, its chaining is
the composition of Open3D's own relative transforms, a prior zeroes exactly the instances'
depth, a failed call keeps the constant-velocity prediction, and `dags-slam odometry` writes
outputs consistent with each other (ATE recomputed with evo) and refuses bad input (exit 2)."""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import open3d as o3d
import pytest
from evo.core import metrics as evo_metrics
from evo.core import sync
from evo.tools import file_interface

from dags_slam.baselines import mask_depth, run_open3d_odometry
from dags_slam.baselines import open3d_odometry as o3d_odo
from dags_slam.cli import main
from dags_slam.datasets import load_instance_mask, open_sequence, read_trajectory
from dags_slam.eval import ate
from dags_slam.frames import read_frames_tsv
from dags_slam.semantics.factory import make_segmenter

#: Measured 0.27 cm (ATE RMSE, 12 frames 320x240 `static`); the bound leaves ~4x margin.
STATIC_ATE_BOUND_M = 0.01


def _o3d_rgbd(frame):
    """An RGBDImage built here from the frame's arrays (not through the module under test)."""
    color = o3d.geometry.Image(np.ascontiguousarray(frame.rgb))
    depth = o3d.geometry.Image(np.ascontiguousarray(frame.depth, dtype=np.float32))
    return o3d.geometry.RGBDImage.create_from_color_and_depth(
        color, depth, depth_scale=1.0, depth_trunc=1.0e6, convert_rgb_to_intensity=True)


def test_static_sequence_recovers_the_ground_truth(static_seq):
    seq = open_sequence(static_seq)
    result = run_open3d_odometry(seq)
    assert [f.status for f in result.frames] == ["tracked"] * 12
    assert result.failures == 0 and len(result.steps) == 11
    np.testing.assert_array_equal(result.frames[0].world_from_camera, np.eye(4))
    # Against the generator's groundtruth.txt, read independently of the sequence object.
    gt_stamps, gt_poses = read_trajectory(static_seq / "groundtruth.txt")
    error = ate(gt_stamps, gt_poses, result.timestamps, result.world_from_camera)
    assert error.pairs == 12
    assert error.rmse < STATIC_ATE_BOUND_M, error.rmse
    # The camera does move: the bound is not met by standing still.
    travelled = np.linalg.norm(gt_poses[-1, :3, 3] - gt_poses[0, :3, 3])
    assert travelled > 5 * STATIC_ATE_BOUND_M
    assert result.latency_ms()["tracking_ms"] > 0 and "segmentation_ms" not in result.latency_ms()


def test_chaining_composes_open3d_relative_transforms(static_seq):
    seq = open_sequence(static_seq)
    result = run_open3d_odometry(seq, limit=3)
    frames = [seq[i] for i in range(3)]
    images = [_o3d_rgbd(f) for f in frames]
    intrinsic = o3d.camera.PinholeCameraIntrinsic(
        seq.intrinsics.width, seq.intrinsics.height, seq.intrinsics.fx, seq.intrinsics.fy,
        seq.intrinsics.cx, seq.intrinsics.cy)
    hybrid = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()
    option = o3d.pipelines.odometry.OdometryOption()
    ok1, t01, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
        images[1], images[0], intrinsic, np.eye(4), hybrid, option)
    ok2, t12, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
        images[2], images[1], intrinsic, t01, hybrid, option)  # constant-velocity guess
    assert ok1 and ok2
    np.testing.assert_allclose(result.frames[1].world_from_camera, t01, atol=1e-12)
    np.testing.assert_allclose(result.frames[2].world_from_camera, t01 @ t12, atol=1e-12)
    np.testing.assert_allclose(result.steps[1].initial, t01, atol=1e-12)
    # Open3D's T maps source (current) camera points into the target (previous) camera, so the
    # chain is camera0_from_camera2: compare with the ground truth's relative pose.
    gt0, gt2 = (np.asarray(f.world_from_camera) for f in (frames[0], frames[2]))
    truth = np.linalg.inv(gt0) @ gt2
    assert np.linalg.norm(truth[:3, 3] - (t01 @ t12)[:3, 3]) < 0.005
    assert np.linalg.norm(truth[:3, 3]) > 0.01


def _expected_masks(seq_dir, frame):
    """The COCO-classed instances of masks/<stem>.png, read here from the files."""
    ids = load_instance_mask(seq_dir / "masks" / f"{frame.stem}.png")
    classes = json.loads((seq_dir / "masks" / "classes.json").read_text())
    coco = [int(k) for k, c in classes.items() if c >= 0]
    return np.isin(ids, coco)


def test_mask_depth_zeroes_the_masked_pixels_only():
    depth = np.arange(12, dtype=np.float32).reshape(3, 4) + 1
    mask = np.zeros((3, 4), bool)
    mask[1, 1:3] = True
    out = mask_depth(depth, mask)
    assert out.dtype == np.float32 and out is not depth
    assert np.all(out[mask] == 0) and np.array_equal(out[~mask], depth[~mask])
    assert np.array_equal(mask_depth(depth, None), depth)
    with pytest.raises(ValueError, match="does not match"):
        mask_depth(depth, np.zeros((2, 2), bool))


def test_gt_masks_zero_exactly_the_instances_depth(walking_seq, monkeypatch):
    seq = open_sequence(walking_seq)
    seen = []
    build = o3d_odo._rgbd

    def spy(module, rgb, depth):
        seen.append(np.array(depth))
        return build(module, rgb, depth)

    monkeypatch.setattr(o3d_odo, "_rgbd", spy)
    segmenter = make_segmenter(gt_masks=True, sequence_dir=walking_seq, frames=seq)
    result = run_open3d_odometry(seq, segmenter=segmenter, limit=6)
    assert result.masked and result.segmentation_calls == 6 and len(seen) == 6
    for index, depth in enumerate(seen):
        frame = seq[index]
        mask = _expected_masks(walking_seq, frame)
        assert mask.any()
        original = frame.depth
        np.testing.assert_array_equal(depth[mask], 0)
        np.testing.assert_array_equal(depth[~mask], original[~mask])
        assert np.count_nonzero(original[mask]) > 0  # there was depth to remove
    assert result.masked_share == pytest.approx(
        [_expected_masks(walking_seq, seq[i]).mean() for i in range(6)])
    assert "segmentation_ms" in result.latency_ms()


def test_failed_call_keeps_the_constant_velocity_prediction(static_seq, tmp_path, monkeypatch):
    seq = open_sequence(static_seq)
    real = o3d.pipelines.odometry.compute_rgbd_odometry
    calls = []

    def flaky(*args):
        calls.append(1)
        success, transform, info = real(*args)
        return (False, np.eye(4), info) if len(calls) == 3 else (success, transform, info)

    monkeypatch.setattr(o3d.pipelines.odometry, "compute_rgbd_odometry", flaky)
    result = run_open3d_odometry(seq, limit=5)
    statuses = [f.status for f in result.frames]
    assert statuses == ["tracked", "tracked", "tracked", "lost", "tracked"]
    assert result.failures == 1 and result.frames[3].world_from_camera is None
    # The prediction: frame 2's pose times the last motion, which stays frame 4's guess.
    motion = result.steps[1].relative
    np.testing.assert_allclose(result.chained[3], result.chained[2] @ motion, atol=1e-12)
    np.testing.assert_allclose(result.steps[2].relative, motion, atol=1e-12)
    np.testing.assert_allclose(result.steps[3].initial, motion, atol=1e-12)
    result.write(tmp_path / "trajectory.txt")
    rows = read_frames_tsv(tmp_path / "frames.tsv")
    assert rows[3].status == "lost" and "constant-velocity" in rows[3].note
    stamps, _ = read_trajectory(tmp_path / "trajectory.txt")
    assert len(stamps) == 4 and seq[3].timestamp not in stamps


def _evo_ape(gt_file, est_file):
    ref = file_interface.read_tum_trajectory_file(str(gt_file))
    est = file_interface.read_tum_trajectory_file(str(est_file))
    ref, est = sync.associate_trajectories(ref, est, max_diff=0.02)
    est.align(ref)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return ref.num_poses, ape.get_all_statistics()


def test_command_outputs_agree_with_each_other(walking_seq, tmp_path, capsys):
    from dags_slam.run_outputs import METRIC_KEYS

    out = tmp_path / "odo"
    assert main(["odometry", str(walking_seq), "--out", str(out), "--gt-masks"]) == 0
    err = capsys.readouterr().err
    assert "dags-slam odometry (open3d): 12/12 frames tracked" in err
    metrics = json.loads((out / "metrics.json").read_text())
    extra = {"method", "ate_std_cm", "odometry_failures", "masked_pixels_share",
             "open3d_version", "prior", "prior_corruption"}
    assert set(metrics) - set(METRIC_KEYS) <= extra  # run's names wherever they apply
    for key in ("sequence", "frames", "frames_tracked", "tracked_share", "mode", "wall_s", "fps",
                "latency_ms", "segmentation_calls", "peak_rss_mb", "ate_rmse_cm", "ate_mean_cm",
                "ate_max_cm", "ate_pairs", *extra):
        assert key in metrics, key
    assert metrics["method"] == "open3d-odometry" and metrics["prior"] == "gt-masks"
    rows = read_frames_tsv(out / "frames.tsv")
    stamps, _poses = read_trajectory(out / "trajectory.txt")
    assert metrics["frames"] == len(rows) == 12
    assert metrics["frames_tracked"] == len(stamps) == sum(r.status == "tracked" for r in rows)
    assert metrics["tracked_share"] == metrics["frames_tracked"] / metrics["frames"]
    assert metrics["segmentation_calls"] == 12
    assert metrics["fps"] == pytest.approx(metrics["frames"] / metrics["wall_s"])
    assert set(metrics["latency_ms"]) == {"tracking_ms", "segmentation_ms"}
    # The ATE again, by evo from the written file against the generator's ground truth.
    pairs, stats = _evo_ape(walking_seq / "groundtruth.txt", out / "trajectory.txt")
    assert metrics["ate_pairs"] == pairs == 12
    for key, stat in (("ate_rmse_cm", "rmse"), ("ate_mean_cm", "mean"), ("ate_max_cm", "max"),
                      ("ate_std_cm", "std")):
        assert metrics[key] == pytest.approx(100 * stats[stat], abs=1e-6), key


def test_command_errors_exit_2(tmp_path, capsys, monkeypatch):
    missing = tmp_path / "no-such-seq"
    assert main(["odometry", str(missing), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dags-slam odometry: error: ") and str(missing) in err
    assert "sequence folder not found" in err
    assert main(["odometry", str(missing), "--out", str(tmp_path / "o"),
                 "--method", "orb"]) == 2
    assert "invalid choice: 'orb'" in capsys.readouterr().err
    assert main(["odometry", str(missing), "--out", str(tmp_path / "o"), "--frames", "0"]) == 2
    assert "--frames" in capsys.readouterr().err
    assert main(["odometry", str(missing)]) == 2  # --out is required
    assert "--out" in capsys.readouterr().err


def test_missing_open3d_is_one_clear_error(static_seq, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "open3d", None)  # `import open3d` raises ImportError
    out = tmp_path / "o"
    assert main(["odometry", str(static_seq), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("dags-slam odometry: error: ")
    assert "pip install open3d-cpu" in err and "libusb-1.0-0" in err
    assert not (out / "metrics.json").exists()


def test_bad_frame_stops_with_outputs_or_is_skipped(static_seq, tmp_path, capsys):
    seq_dir = tmp_path / "seq"
    shutil.copytree(static_seq, seq_dir)
    bad = open_sequence(seq_dir)[3].rgb_path
    bad.write_bytes(b"not a png")
    out = tmp_path / "stop"
    assert main(["odometry", str(seq_dir), "--out", str(out), "--frames", "6"]) == 2
    err = capsys.readouterr().err
    assert "frame 3:" in err and bad.name in err and "--on-bad-frame skip" in err
    rows = read_frames_tsv(out / "frames.tsv")
    assert [r.status for r in rows] == ["tracked"] * 3 + ["skipped"] * 3
    assert len(read_trajectory(out / "trajectory.txt")[0]) == 3
    out = tmp_path / "skip"
    assert main(["odometry", str(seq_dir), "--out", str(out), "--frames", "6",
                 "--on-bad-frame", "skip"]) == 0
    assert "frame 3 skipped" in capsys.readouterr().err
    rows = read_frames_tsv(out / "frames.tsv")
    assert [r.status for r in rows] == ["tracked"] * 3 + ["skipped"] + ["tracked"] * 2
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["frames"], metrics["frames_tracked"], metrics["ate_pairs"]) == (6, 5, 5)
    assert metrics["ate_rmse_cm"] < 100 * STATIC_ATE_BOUND_M  # frame 4 matched against frame 2
