"""The full system end to end on short generated sequences: `dags-slam run` outputs against
independent recomputation (ATE from the written files, PLY read back, the keyframe store's
refined poses), deterministic repeatability, `dags_slam.System` fed frame by frame against
`run`, config sections and errors, bad frames and failing segmenters, the rerun recording,
and `dags-slam demo`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dags_slam import SlamConfig, System, io
from dags_slam.cli import main
from dags_slam.datasets import open_sequence, read_trajectory
from dags_slam.errors import DagsError
from dags_slam.eval import ate_from_files
from dags_slam.frames import read_frames_tsv
from dags_slam.semantics.factory import make_segmenter
from dags_slam.synth import generate

FRAMES = 30
SIZE = (160, 120)


@pytest.fixture(scope="module")
def walking(tmp_path_factory):
    return generate("walking_xyz", tmp_path_factory.mktemp("system") / "seq", frames=FRAMES,
                    size=SIZE, seed=4)


def run_cli(seq, out, *extra):
    return main(["run", str(seq), "--out", str(out), *extra])


def test_run_writes_every_output(walking, tmp_path):
    out = tmp_path / "run"
    assert run_cli(walking, out, "--gt-masks") == 0
    for name in ("trajectory.txt", "frames.tsv", "map.ply", "metrics.json", "report.md",
                 "trajectory.png", "ate_over_time.png", "mp_scheduler.png"):
        assert (out / name).is_file(), name
    stamps, poses = read_trajectory(out / "trajectory.txt")
    rows = read_frames_tsv(out / "frames.tsv")
    assert len(rows) == FRAMES and len(stamps) == FRAMES
    assert all(r.status in ("tracked", "recovered", "relocalised") for r in rows)
    metrics = json.loads((out / "metrics.json").read_text())
    # The reported ATE is the evaluation toolkit's on the written files.
    again = ate_from_files(walking / "groundtruth.txt", out / "trajectory.txt")
    assert metrics["ate_rmse_cm"] == pytest.approx(100 * again.rmse, abs=1e-6)
    assert metrics["ate_rmse_cm"] < 3.0
    assert metrics["frames"] == FRAMES and metrics["tracked_share"] == 1.0
    assert 1 <= metrics["segmentation_calls"] <= metrics["keyframes"] + 1
    assert metrics["max_mapping_queue"] <= 2
    assert metrics["mapping_backend"] == "cpu"  # configs/mapping.yaml's default
    for key in ("fps", "latency_ms", "gaussians", "peak_rss_mb", "static_psnr", "psnr",
                "depth_l1_cm", "flip_ratio"):
        assert key in metrics, key
    ply = io.read_ply(out / "map.ply")
    assert len(ply["means"]) == metrics["static_gaussians"] > 0
    assert np.all(ply["motion_prob"] <= metrics["tau"] + 1e-6)
    report = (out / "report.md").read_text()
    assert "![trajectory](trajectory.png)" in report
    renders = list((out / "frames").glob("*.png"))
    assert renders and all(f"frames/{p.name}" in report for p in renders)


def test_deterministic_runs_write_identical_trajectories(walking, tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for out in (a, b):
        assert run_cli(walking, out, "--gt-masks", "--deterministic", "--no-eval") == 0
    assert (a / "trajectory.txt").read_bytes() == (b / "trajectory.txt").read_bytes()
    assert io.read_ply(a / "map.ply")["means"].tobytes() == \
        io.read_ply(b / "map.ply")["means"].tobytes()
    assert run_cli(walking, c, "--gt-masks", "--no-eval") == 0
    det = json.loads((a / "metrics.json").read_text())
    conc = json.loads((c / "metrics.json").read_text())
    assert det["mode"] == "deterministic" and conc["mode"] == "concurrent"
    assert conc["tracked_share"] == 1.0
    # Concurrent mode reorders work, not the method: same accuracy class.
    assert conc["ate_rmse_cm"] < max(2 * det["ate_rmse_cm"], det["ate_rmse_cm"] + 0.5)
    # Saved after half the frames and resumed: the uninterrupted run's trajectory file.
    half, rest = tmp_path / "half", tmp_path / "rest"
    session = tmp_path / "half.session"
    assert run_cli(walking, half, "--gt-masks", "--deterministic", "--no-eval",
                   "--frames", str(FRAMES // 2), "--save-session", str(session)) == 0
    assert run_cli(walking, rest, "--gt-masks", "--deterministic", "--no-eval",
                   "--resume", str(session)) == 0
    assert (rest / "trajectory.txt").read_bytes() == (a / "trajectory.txt").read_bytes()
    assert (rest / "frames.tsv").read_bytes() == (a / "frames.tsv").read_bytes()


def _config(tmp_path, text):
    path = tmp_path / "cfg.yaml"
    path.write_text(text)
    return path


def test_keyframes_sit_at_refined_poses_and_frames_follow_their_reference(walking, tmp_path):
    cfg = SlamConfig.from_yaml(_config(tmp_path, "mapping: {refine_poses: true}\n"
                                       "system: {mode: deterministic}\n"))
    seq = open_sequence(walking)
    seg = make_segmenter(gt_masks=True, sequence_dir=walking, frames=seq)
    run = System(cfg, segmenter=seg).run(seq)
    keyframes = {k.id: k for k in run.tracker.keyframes()}
    moved = 0
    for record in run.frames:
        event = run.tracked[record.index]
        if event["keyframe_id"] is not None:
            kf = keyframes[event["keyframe_id"]]
            np.testing.assert_allclose(record.world_from_camera, kf.world_from_camera,
                                       atol=1e-9)
            moved += not np.allclose(kf.world_from_camera, event["world_from_camera"],
                                     atol=1e-9)
        else:
            ref = keyframes[event["reference_keyframe"]]
            expected = np.linalg.inv(event["camera_from_reference"] @ ref.camera_from_world)
            np.testing.assert_allclose(record.world_from_camera, expected, atol=1e-9)
    assert moved >= 1, "pose refinement moved no keyframe: the check above tested nothing"


def test_frames_fed_one_by_one_equal_a_sequence_run(walking):
    seq = open_sequence(walking)
    cfg = SlamConfig.default()
    cfg.set("system.mode", "deterministic")
    whole = System(cfg, segmenter=make_segmenter(gt_masks=True, sequence_dir=walking,
                                                 frames=seq)).run(seq)
    system = System(cfg, segmenter=make_segmenter(gt_masks=True, sequence_dir=walking,
                                                  frames=seq),
                    intrinsics=seq.intrinsics, frames=seq.__getitem__)
    mapped = 0
    for index in range(len(seq)):
        for event in system.track(seq[index], index):
            if event["event"] == "mapped":
                # Deterministic: the live copy is the map right after this keyframe's stages.
                live = system.gaussian_map()
                assert len(live) == event["mapping"]["gaussians"]
                assert live.motion_prob.shape == (len(live),)
                mapped += 1
    assert mapped >= 2
    last_live = system.gaussian_map()
    one_by_one = system.finish()
    np.testing.assert_array_equal(one_by_one.world_from_camera, whole.world_from_camera)
    assert one_by_one.stats["segmentation_calls"] == whole.stats["segmentation_calls"]
    assert len(one_by_one.tracker.gaussian_map()) == len(whole.tracker.gaussian_map())
    final = one_by_one.tracker.gaussian_map()
    np.testing.assert_array_equal(last_live.means, final.means)
    np.testing.assert_array_equal(last_live.motion_prob, final.motion_prob)
    with pytest.raises(DagsError, match="not running"):
        system.gaussian_map()


def test_config_sections_and_their_errors(tmp_path):
    cfg = SlamConfig.from_yaml(_config(tmp_path, "mapping: {iterations: 7}\n"
                                       "system: {max_mapping_queue: 3}\n"
                                       "mp: {scheduler: {policy: always}}\n"
                                       "tracking: {pose: {use_motion_prob: false}}\n"
                                       "map: {recovery: {enabled: false}}\n"))
    assert cfg.mapping.get("iterations") == 7
    assert cfg.system.get("max_mapping_queue") == 3
    assert str(cfg.mp.get("scheduler.policy")) == "always"
    assert cfg.tracking.get("pose.use_motion_prob") is False
    assert cfg.map.get("recovery.enabled") is False
    with pytest.raises(DagsError, match=r"cfg\.yaml.*section `mp`.*polcy"):
        SlamConfig.from_yaml(_config(tmp_path, "mp: {scheduler: {polcy: always}}\n"))
    # The run profile sits under the user's file.
    assert str(cfg.map.get("feature_mp")) == "map_and_prior"
    assert SlamConfig.from_yaml(_config(tmp_path, "mapping: null\n")).mapping is None
    with pytest.raises(DagsError, match=r"cfg\.yaml.*unknown section.*mappnig"):
        SlamConfig.from_yaml(_config(tmp_path, "mappnig: {iterations: 3}\n"))
    with pytest.raises(DagsError, match=r"cfg\.yaml.*system.*max_mapping_queue"):
        SlamConfig.from_yaml(_config(tmp_path, "system: {max_mapping_queue: 0}\n"))
    with pytest.raises(DagsError, match=r"cfg\.yaml.*section `system`.*mode"):
        SlamConfig.from_yaml(_config(tmp_path, "system: {mode: parallel}\n"))
    with pytest.raises(DagsError, match="missing.yaml"):
        SlamConfig.from_yaml(tmp_path / "missing.yaml")


class _Failing:
    """Serves the generator's masks but raises at frame `at`."""

    def __init__(self, inner, at):
        self.inner, self.at = inner, at

    def segment_frame(self, frame, index=None):
        if index == self.at:
            raise OSError(f"masks/{index:06d}.png: unreadable")
        return self.inner.segment_frame(frame, index=index)


@pytest.mark.parametrize("mode", ["concurrent", "deterministic"])
def test_a_failing_segmenter_stops_or_is_skipped(walking, mode):
    seq = open_sequence(walking)
    cfg = SlamConfig.default()
    cfg.set("system.mode", mode)
    cfg.set("mp.scheduler.policy", "always")
    inner = make_segmenter(gt_masks=True, sequence_dir=walking, frames=seq)
    first = System(cfg, segmenter=inner).run(seq)
    at = first.keyframe_frames[2]
    system = System(cfg, segmenter=_Failing(inner, at))
    with pytest.raises(DagsError, match=rf"frame {at}.*OSError.*unreadable"):
        system.run(seq, on_bad_frame="stop")
    assert system.last_run is not None and len(system.last_run.frames) == FRAMES
    warned = []
    run = System(cfg, segmenter=_Failing(inner, at)).run(seq, on_bad_frame="skip",
                                                         warn=warned.append)
    assert len(run.tracked_frames) == FRAMES
    assert any(str(at) in w and "unreadable" in w for w in warned), warned
    assert run.errors and run.errors[0][0] == at


def test_a_corrupt_frame_is_skipped_or_stops_the_run(walking, tmp_path):
    import shutil

    seq_dir = tmp_path / "seq"
    shutil.copytree(walking, seq_dir)
    victim = sorted((seq_dir / "rgb").glob("*.png"))[7]
    victim.write_bytes(b"not a png")
    out = tmp_path / "stop"
    assert run_cli(seq_dir, out, "--gt-masks", "--no-eval") == 2
    rows = read_frames_tsv(out / "frames.tsv")
    assert len(rows) == FRAMES and rows[7].status == "skipped" and "stopped" in rows[7].note
    out = tmp_path / "skip"
    assert run_cli(seq_dir, out, "--gt-masks", "--no-eval", "--on-bad-frame", "skip") == 0
    rows = read_frames_tsv(out / "frames.tsv")
    assert rows[7].status == "skipped" and victim.name in rows[7].note
    assert sum(r.status == "tracked" for r in rows) == FRAMES - 1
    assert len(read_trajectory(out / "trajectory.txt")[0]) == FRAMES - 1


def test_rerun_recording_is_written(walking, tmp_path):
    rrd = tmp_path / "rec" / "run.rrd"
    assert run_cli(walking, tmp_path / "out", "--gt-masks", "--no-eval", "--rerun",
                   str(rrd)) == 0
    data = rrd.read_bytes()
    assert data[:4] == b"RRF2" and len(data) > 10_000
    # The entities are in the file (rerun stores entity paths as plain text).
    for entity in (b"world/camera", b"world/gaussians", b"scheduler/score",
                   b"timing/mapping_ms"):
        assert entity in data, entity


def test_demo_runs_the_full_system(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "24", "--size", "160x120"]) == 0
    captured = capsys.readouterr()
    assert "Mild corruption" in captured.err
    for text in ("ATE RMSE", "static PSNR", "segmentation calls", "FPS"):
        assert text in captured.out, text
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["prior"] == "gt-masks" and metrics["prior_corruption"] == "mild"
    assert (out / "sequence" / "groundtruth.txt").is_file()


def test_a_saved_session_continues_as_the_uninterrupted_run(walking, tmp_path):
    seq = open_sequence(walking)
    cfg = SlamConfig.default()
    cfg.set("system.mode", "deterministic")

    def seg():
        return make_segmenter(gt_masks=True, sequence_dir=walking, frames=seq)

    whole = System(cfg, segmenter=seg()).run(seq)
    first = System(cfg, segmenter=seg()).run(seq, limit=FRAMES // 2)
    path = first.save(tmp_path / "half.session")
    resumed = System.load(path, cfg, segmenter=seg(), frames=seq.__getitem__)
    rest = resumed.run(seq)
    np.testing.assert_array_equal(rest.world_from_camera, whole.world_from_camera)
    assert [f.status for f in rest.frames] == [f.status for f in whole.frames]
    assert rest.keyframe_frames == whole.keyframe_frames
    assert rest.stats["segmentation_calls"] == whole.stats["segmentation_calls"]
    assert rest.stats["frames"] == whole.stats["frames"] == FRAMES
    np.testing.assert_array_equal(rest.tracker.gaussian_map().means,
                                  whole.tracker.gaussian_map().means)
    a, b = rest.write(tmp_path / "a" / "trajectory.txt"), whole.write(
        tmp_path / "b" / "trajectory.txt")
    assert a.read_bytes() == b.read_bytes()

    # Damaged or foreign files are refused with the file named.
    data = path.read_bytes()
    (tmp_path / "cut.session").write_bytes(data[: len(data) // 3])
    with pytest.raises(DagsError, match="cut.session.*truncated"):
        System.load(tmp_path / "cut.session", cfg)
    (tmp_path / "notes.session").write_text("hello")
    with pytest.raises(DagsError, match="not a dags-slam session"):
        System.load(tmp_path / "notes.session", cfg)
    with pytest.raises(DagsError, match="missing.session"):
        System.load(tmp_path / "missing.session", cfg)
