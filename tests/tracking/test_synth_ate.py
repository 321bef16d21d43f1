"""Short version of benches/tracking_ate.py: tracking alone on small `dags-slam synth`
sequences (320×240, 45 frames), ATE by the TUM protocol against the generator's ground truth."""

from __future__ import annotations

import pytest

from dags_slam.datasets import open_sequence
from dags_slam.eval import ate
from dags_slam.semantics.factory import make_segmenter
from dags_slam.synth import generate
from dags_slam.tracking import load_config, prior_from_segmenter, track_sequence

FRAMES = 45
SIZE = (320, 240)


@pytest.fixture(scope="module")
def sequences(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth_tracking")
    return {p: generate(p, root / p, frames=FRAMES, size=SIZE, seed=3) for p in
            ("static", "walking_xyz")}


def track(root, gt_masks):
    settings = load_config()
    seq = open_sequence(root)
    prior = None
    if gt_masks:
        prior = prior_from_segmenter(make_segmenter(gt_masks=True, sequence_dir=root), settings)
    run = track_sequence(seq, prior=prior, settings=settings)
    gt_t, gt_T = seq.groundtruth
    return ate(gt_t, gt_T, run.timestamps, run.world_from_camera), run


def test_static_scene_ate_below_one_centimetre(sequences):
    result, run = track(sequences["static"], gt_masks=False)
    assert "lost" not in run.states
    assert result.pairs == FRAMES
    assert result.rmse < 0.01, result.rmse


def test_walking_xyz_with_gt_masks(sequences):
    result, run = track(sequences["walking_xyz"], gt_masks=True)
    assert "lost" not in run.states
    assert result.rmse < 0.015, result.rmse
    # The people's features are rejected through the prior.
    assert max(s["n_rejected_dynamic"] for s in run.stats) > 0
