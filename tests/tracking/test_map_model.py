"""The map model through Python (docs/map.md): the map config, the MP loop on a small
`walking_xyz` sequence (keyframe views, the Gaussian map with its one M, e(p) per keyframe,
bounded keyframe images, pose write-back, reorder) and the prior source's identity with the
tracker's previous behaviour."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from dags_slam import _core
from dags_slam.datasets import open_sequence
from dags_slam.semantics.factory import make_segmenter
from dags_slam.synth import generate
from dags_slam.tracking import load_config, prior_from_segmenter, track_sequence

FRAMES = 30
SIZE = (320, 240)


@pytest.fixture(scope="module")
def walking(tmp_path_factory):
    return generate("walking_xyz", tmp_path_factory.mktemp("map_model") / "seq", frames=FRAMES,
                    size=SIZE, seed=5)


def settings_for(feature_mp: str, window: int = 3, sampled: int = 2):
    s = load_config()
    s.map.set("feature_mp", feature_mp)
    s.map.set("images.window", window)
    s.map.set("images.sampled_older", sampled)
    return s


def test_map_config_yaml_and_errors(tmp_path):
    assert load_config().map == _core.MapConfig()
    cfg = _core.MapConfig.from_yaml_str("feature_mp: map\nimages: {window: 4}\n")
    assert cfg.get("feature_mp") == "map" and cfg.get("images.window") == 4
    cfg = _core.MapConfig.from_yaml_str("feature_mp: map_and_prior\nmp_update: false\n"
                                        "recovery: {same_surface_m: 0.0}\n")
    assert cfg.get("feature_mp") == "map_and_prior" and cfg.get("mp_update") is False
    assert cfg.get("recovery.same_surface_m") == 0.0
    with pytest.raises(ValueError, match="same_surface_m"):
        _core.MapConfig.from_yaml_str("recovery: {same_surface_m: -0.1}\n")
    with pytest.raises(ValueError, match="seeding.stride"):
        _core.MapConfig.from_yaml_str("seeding: {stride: 0}\n", "bad.yaml")
    with pytest.raises(ValueError, match="nope"):
        _core.MapConfig.from_yaml_str("nope: 1\n")
    bad = tmp_path / "map.yaml"
    bad.write_text("images: {window: 0}\n")
    with pytest.raises(ValueError, match="map.yaml"):
        _core.MapConfig.from_yaml(bad)


@pytest.fixture(scope="module")
def loop_run(walking):
    seq = open_sequence(walking)
    settings = settings_for("map")
    prior = prior_from_segmenter(make_segmenter(gt_masks=True, sequence_dir=walking), settings)
    return seq, track_sequence(seq, prior=prior, settings=settings)


def test_mp_loop_fills_the_gaussian_map(loop_run):
    seq, run = loop_run
    assert len(run.tracked) == FRAMES
    reports = [s["mp"] for s in run.stats if "mp" in s]
    keyframes = [s for s in run.stats if s["is_keyframe"]]
    assert len(reports) == len(keyframes) == run.tracker.keyframe_count >= 3
    g = run.tracker.gaussian_map()
    # Every Gaussian was seeded from keyframe depth or densified in a region static recovery
    # verified (docs/map.md).
    assert len(g) == sum(r["seeded"] + r["recovery_densified"] for r in reports) > 1000
    m = g.motion_prob
    assert m.shape == (len(g),) and np.all((m >= 0) & (m <= 1))
    # Gaussians seeded from the people (class 0 masks, mu = 1) carry a high M, the room a low
    # one: some, but far from all, are above 0.5.
    high = np.mean(m > 0.5)
    assert 0.0 < high < 0.5
    assert g.means.shape == (len(g), 3) and g.sh.shape == (len(g), 1, 3)
    assert np.all(g.origin_keyframe < run.tracker.keyframe_count)
    # e(p) at keyframes: NaN or a finite non-negative pixel error, some of each after the first.
    e = keyframes[-1]["feature_errors"]
    assert e.shape == (keyframes[-1]["n_features"],)
    assert np.isfinite(e).any() and np.isnan(e).any() and np.all(e[np.isfinite(e)] >= 0)
    assert keyframes[-1]["covisible_keyframe"] is not None


def test_memory_report_accounts_for_what_the_views_show(loop_run):
    seq, run = loop_run
    report = run.tracker.memory_report()
    kfs = run.tracker.keyframes()
    g = run.tracker.gaussian_map()
    assert report.keyframes == len(kfs) and report.gaussians == len(g)
    assert report.keyframes_with_images == run.tracker.keyframes_with_images
    assert report.features == sum(len(k.feature_point_ids) for k in kfs)
    # Images at least as the views count them (priors come on top), features at 72 B or
    # more each, Gaussians at least their float parameters and M (3+3+4+1+3+1 floats).
    assert report.image_bytes >= run.tracker.keyframe_image_bytes > 0
    assert report.keyframe_bytes >= 72 * report.features
    assert report.gaussian_bytes >= 4 * 15 * len(g)
    assert report.points > 0 and report.point_bytes >= 100 * report.points
    assert report.mapping_target_keyframes == report.mapping_target_bytes == 0  # no mapping
    assert report.total_bytes == (report.keyframe_bytes + report.point_bytes
                                  + report.image_bytes + report.gaussian_bytes)
    assert "MiB" in repr(report)


def test_keyframe_views_and_bounded_images(loop_run):
    seq, run = loop_run
    kfs = run.tracker.keyframes()
    assert [k.id for k in kfs] == list(range(len(kfs)))
    with_images = [k for k in kfs if k.has_images]
    assert len(with_images) == run.tracker.keyframes_with_images <= 3 + 2
    assert all(k.has_images for k in kfs[-3:])
    w, h = SIZE
    assert run.tracker.keyframe_image_bytes == len(with_images) * w * h * (3 + 1 + 4)
    k = with_images[-1]
    assert k.rgb.shape == (h, w, 3) and k.gray.shape == (h, w) and k.depth.dtype == np.float32
    dropped = [k for k in kfs if not k.has_images]
    if dropped:
        assert dropped[0].rgb is None and dropped[0].depth is None
    # The keyframe's image is the frame it was made from.
    frame = next(f for f in (seq[i] for i in range(len(seq))) if f.timestamp == k.timestamp)
    np.testing.assert_array_equal(k.rgb, frame.rgb)
    assert np.allclose(k.world_from_camera @ k.camera_from_world, np.eye(4))
    assert k.feature_uv.shape == (len(k.feature_point_ids), 2)


def test_pose_write_back_and_reorder(loop_run):
    _, run = loop_run
    tracker = run.tracker
    before = tracker.gaussian_map()
    ids0, _, linked_mp = tracker.map_points()
    assert np.any(linked_mp > 0), "map points read M through their links"
    perm = tracker.reorder_gaussians()
    after = tracker.gaussian_map()
    # The links were remapped: every point still reads the same Gaussians' M.
    ids1, _, linked_after = tracker.map_points()
    np.testing.assert_array_equal(ids0, ids1)
    np.testing.assert_allclose(linked_after, linked_mp, rtol=0, atol=1e-12)
    assert not np.array_equal(perm, np.arange(len(perm))), "the seeded order was not Morton order"
    assert sorted(perm.tolist()) == list(range(len(before)))
    np.testing.assert_array_equal(after.means[perm], before.means)
    np.testing.assert_array_equal(after.motion_prob[perm], before.motion_prob)
    np.testing.assert_array_equal(after.origin_pixel[perm], before.origin_pixel)
    ids, pos, _ = tracker.map_points()
    kf = tracker.keyframes()[1]
    shift = np.eye(4)
    shift[0, 3] = 0.05
    moved = tracker.set_keyframe_pose(1, shift @ kf.camera_from_world)
    assert moved > 0
    ids2, pos2, _ = tracker.map_points()
    common, a, b = np.intersect1d(ids, ids2, return_indices=True)
    delta = pos2[b] - pos[a]
    changed = np.linalg.norm(delta, axis=1) > 1e-9
    assert changed.sum() == moved
    with pytest.raises(ValueError, match="keyframe"):
        tracker.set_keyframe_pose(10_000, np.eye(4))


# SHA-256 of the TUM trajectory files the tracker before the map model (commit f4b9555) wrote
# for `golden_walking` without a prior and with --gt-masks. `feature_mp: prior` must reproduce
# them byte for byte; a deliberate change of tracking updates them and says why in its commit.
GOLDEN_TRAJECTORY_SHA256 = {
    False: "ac5e36468b3805434df9506df60e9faf3179b0bf8c5a45aed19936f7d08baae3",
    True: "cc3346797e32bba4440820268324cc695721331a6099223f5261f0a996d7923b",
}


@pytest.fixture(scope="module")
def golden_walking(tmp_path_factory, shared):
    trajectory = shared / "data" / "tum_gt" / "rgbd_dataset_freiburg3_walking_xyz-groundtruth.txt"
    return generate("walking_xyz", tmp_path_factory.mktemp("golden") / "seq", frames=FRAMES,
                    size=SIZE, seed=5, trajectory=trajectory)


@pytest.mark.parametrize("gt_masks", [False, True])
def test_prior_source_reproduces_the_previous_tracker_byte_for_byte(golden_walking, gt_masks,
                                                                    tmp_path):
    settings = load_config()
    assert settings.map.get("feature_mp") == "prior"
    seq = open_sequence(golden_walking)
    prior = (prior_from_segmenter(make_segmenter(gt_masks=True, sequence_dir=golden_walking),
                                  settings) if gt_masks else None)
    run = track_sequence(seq, prior=prior, settings=settings)
    path = tmp_path / "trajectory.txt"
    run.write(path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == GOLDEN_TRAJECTORY_SHA256[gt_masks]


def test_prior_source_makes_no_gaussians(walking):
    """Under `prior` no Gaussian is made and the trajectory does not depend on the map
    config's image retention."""
    seq = open_sequence(walking)
    runs = [track_sequence(seq, settings=settings_for("prior", window=w, sampled=s))
            for w, s in ((3, 2), (10, 10))]
    assert len(runs[0].tracker.gaussian_map()) == 0
    np.testing.assert_array_equal(runs[0].world_from_camera, runs[1].world_from_camera)


def background_motion_probabilities(walking, occlusion_margin_m, corruption=None, **map_fields):
    """M of the Gaussians seeded on pixels that the generator's dynamic mask calls background,
    after the MP loop ran over the sequence with the generator's masks (``corruption``: a
    corrupted-prior preset name), ``map_fields`` set in the map config."""
    seq = open_sequence(walking)
    from dags_slam.mapping import load_mapping_config
    from dags_slam.semantics.corruption import preset

    settings = settings_for("map")
    settings.map.set("occlusion_margin_m", occlusion_margin_m)
    for key, value in map_fields.items():
        settings.map.set(key, value)
    settings.mapping = load_mapping_config()
    settings.mapping.set("iterations", 2)
    segmenter = make_segmenter(gt_masks=True, sequence_dir=walking, frames=seq,
                               corruption=preset(corruption, 0) if corruption else None)
    prior = prior_from_segmenter(segmenter, settings)
    run = track_sequence(seq, prior=prior, settings=settings)
    g = run.tracker.gaussian_map()
    frames = [i for i, s in enumerate(run.stats) if s["is_keyframe"]]
    background = np.array([
        not seq[frames[k]].dynamic_mask[v, u]
        for k, (u, v) in zip(g.origin_keyframe, g.origin_pixel)
    ])
    return g.motion_prob[background]


@pytest.fixture(scope="module")
def walking_crossing(tmp_path_factory):
    return generate("walking_xyz", tmp_path_factory.mktemp("crossing") / "seq", frames=40,
                    size=SIZE, seed=1)


def test_background_hidden_by_a_person_takes_no_dynamic_observation(walking_crossing):
    # A person walks in front of mapped background before the map holds them: the render
    # alone calls the background visible inside their mask. With the depth check it is
    # occluded and keeps its M (40 frames in which the actors cross the mapped room).
    with_check = background_motion_probabilities(walking_crossing, 0.1)
    without = background_motion_probabilities(walking_crossing, 0.0)
    assert len(with_check) > 10000
    share, share_without = float(np.mean(with_check > 0.5)), float(np.mean(without > 0.5))
    assert share < 0.6 * share_without, (share, share_without)
    assert share < 0.06


def test_background_in_a_depth_hole_beside_a_person_is_occluded(walking_crossing):
    # The generator's sensor loses depth along the actors' outlines. Background there is
    # hidden by the person next to the hole, which the pixel alone cannot tell.
    pixel_only = background_motion_probabilities(walking_crossing, 0.1,
                                                 occlusion_hole_radius_px=0,
                                                 observation_depth_margin_m=0.0)
    window = background_motion_probabilities(walking_crossing, 0.1,
                                             occlusion_hole_radius_px=3,
                                             observation_depth_margin_m=0.0)
    share, share_pixel = float(np.mean(window > 0.5)), float(np.mean(pixel_only > 0.5))
    assert share < 0.7 * share_pixel, (share, share_pixel)


def test_a_spread_mask_gives_the_background_behind_the_person_no_observation(walking_crossing):
    # Severe corruption dilates the masks onto the background behind the actors: read without
    # the pixels well behind each mask's median depth, that background keeps a low M.
    as_given = background_motion_probabilities(walking_crossing, 0.1, "severe",
                                               observation_depth_margin_m=0.0)
    refined = background_motion_probabilities(walking_crossing, 0.1, "severe",
                                              observation_depth_margin_m=0.5)
    share, share_given = float(np.mean(refined > 0.5)), float(np.mean(as_given > 0.5))
    assert share < 0.6 * share_given, (share, share_given)
