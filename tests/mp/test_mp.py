"""Python side of the MP engine: config round trip and get/set, one update on numpy arrays
against hand-computed values, scheduler decisions, and clear errors on bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from dags_slam import mp

REPO = Path(__file__).resolve().parents[2]


def test_yaml_file_matches_defaults_and_every_field_is_listed():
    cfg = mp.MpConfig.from_yaml(REPO / "configs" / "mp.yaml")
    assert cfg == mp.MpConfig()
    on_disk = yaml.safe_load((REPO / "configs" / "mp.yaml").read_text())
    assert on_disk == mp.config_to_dict(cfg)


def test_get_set_and_dict_round_trip():
    cfg = mp.MpConfig()
    assert cfg.get("temporal.alpha_min") == pytest.approx(0.05)
    assert cfg.get("scheduler.policy") == "on_demand"
    cfg.set("scheduler.policy", "fixed_n")
    cfg.set("temporal.alpha_min", 0.1)
    cfg.set("semantic.class_overrides.dog", 0.25)
    d = mp.config_to_dict(cfg)
    assert d["scheduler"]["policy"] == "fixed_n"
    assert d["semantic"]["class_overrides"] == {"dog": 0.25}
    assert mp.config_from_dict(d) == cfg
    partial = mp.config_from_dict({"temporal": {"mode": "instant"}})
    assert partial.get("temporal.mode") == "instant"
    assert partial.get("temporal.alpha_max") == pytest.approx(0.6)


def test_config_errors_name_the_field():
    cfg = mp.MpConfig()
    with pytest.raises(KeyError, match="alpha_mn"):
        cfg.set("temporal.alpha_mn", 0.1)
    with pytest.raises(ValueError, match="alpha_min"):
        cfg.set("temporal.alpha_min", "high")
    with pytest.raises(ValueError, match="alpha_max"):
        cfg.set("temporal.alpha_min", 0.9)
    with pytest.raises(ValueError, match="persn"):
        cfg.set("semantic.class_overrides.persn", 1.0)
    with pytest.raises(ValueError, match="unknown field"):
        mp.config_from_dict({"temporal": {"alpha_mn": 0.1}})
    with pytest.raises(ValueError, match="missing.yaml"):
        mp.MpConfig.from_yaml(REPO / "configs" / "missing.yaml")


def _entropy(m: float) -> float:
    return -m * math.log(m + 1e-6) - (1 - m) * math.log(1 - m + 1e-6)


def test_update_on_numpy_arrays_hand_values():
    cfg = mp.MpConfig()
    engine = mp.MpEngine(cfg, 4)
    engine.motion_prob = np.full(4, 0.2, dtype=np.float32)
    ids = np.zeros((20, 40), dtype=np.uint16)
    ids[:, :10] = 1  # a person (COCO 0, confidence 0.9) covers x < 10
    report = engine.update(
        gaussian_uv=np.array([[30, 11], [5, 5], [20, 5], [30, 10]], dtype=np.float32),
        visible=np.array([True, True, True, False]),
        feature_uv=np.array([[30, 10], [35, 15]], dtype=np.float32),
        feature_level=np.array([0, 0], dtype=np.uint8),
        feature_error=np.array([0.5, np.nan], dtype=np.float32),
        image_width=40,
        image_height=20,
        instance_ids=ids,
        instances={1: (0, 0.9)},
    )
    # Feature 0: alone, e = 0.5 -> MP_geo = 0.5 / e_min = 0.2, Gamma_geo = 1, K = 1 / 1.1.
    m_p = 0.05 / 11 + 0.2 * 10 / 11
    assert report["feature_mp"][0] == pytest.approx(m_p, abs=1e-6)
    assert report["feature_mp"][1] == pytest.approx(0.05)  # no match: K = 0, MP_ins(bg)
    u_tilde = _entropy(0.2) / (math.log(2) + 0.25)
    alpha = 0.05 + 0.55 * (1 - u_tilde)
    m = engine.motion_prob
    assert m[0] == pytest.approx(0.2 + alpha * (m_p - 0.2), abs=1e-5)
    assert m[1] == pytest.approx(0.2 + alpha * 0.8, abs=1e-5)  # featureless, in the person mask
    assert m[2] == pytest.approx(0.2) and m[3] == pytest.approx(0.2)
    assert engine.uncertainty[0] == pytest.approx(u_tilde, abs=1e-5)
    assert np.isnan(engine.last_observation[2])
    assert report["tau"] == pytest.approx(0.5)
    assert report["visible"] == 3 and report["observed"] == 2
    assert report["flip_ratio"] is None
    assert not engine.dynamic.any()


def test_update_rejects_bad_input():
    engine = mp.MpEngine(mp.MpConfig(), 2)
    args = dict(
        gaussian_uv=np.zeros((2, 2), dtype=np.float32),
        visible=np.array([True, True]),
        feature_uv=np.zeros((1, 2), dtype=np.float32),
        feature_level=np.zeros(1, dtype=np.uint8),
        feature_error=np.zeros(1, dtype=np.float32),
        image_width=8,
        image_height=6,
    )
    with pytest.raises(ValueError, match="gaussian uv"):
        engine.update(**{**args, "gaussian_uv": np.zeros((3, 2), dtype=np.float32)})
    with pytest.raises(ValueError, match="feature 0 level"):
        engine.update(**{**args, "feature_level": np.array([9], dtype=np.uint8)})
    with pytest.raises(ValueError, match="instance_ids"):
        engine.update(**args, instance_ids=np.zeros((5, 8), dtype=np.uint16), instances={})
    ids = np.zeros((6, 8), dtype=np.uint16)
    ids[0, 0] = 3
    with pytest.raises(ValueError, match="id 3 has no class"):
        engine.update(**args, instance_ids=ids, instances={})
    with pytest.raises(ValueError, match=r"motion_prob\[1\]"):
        engine.motion_prob = np.array([0.1, 1.5], dtype=np.float32)


def test_scheduler_decisions_and_log():
    cfg = mp.MpConfig()
    sched = mp.MpScheduler(cfg)
    assert sched.decide(0, None, 0.0)["reason"] == "initial"
    d = sched.decide(1, 0.2, 0.3)  # S = 0.25 <= 0.35
    assert not d["segment"] and d["score"] == pytest.approx(0.25)
    d = sched.decide(2, 0.4, 0.4)  # S = 0.4 > 0.35
    assert d["segment"] and d["reason"] == "score"
    assert sched.calls == 2
    assert [x["keyframe"] for x in sched.decisions()] == [0, 1, 2]


def test_scheduler_staleness_trigger_through_the_binding():
    # Off by default (the paper's rule); with a trigger, On-Demand segments above it.
    off = mp.MpScheduler(mp.MpConfig())
    on = mp.MpScheduler(mp.MpConfig.from_yaml_str("scheduler: {staleness_trigger: 0.01}\n"))
    for s in (off, on):
        s.decide(0, None, 0.0)
    assert off.decide(1, 0.1, 0.1, staleness=0.03)["reason"] == "skip"
    d = on.decide(1, 0.1, 0.1, staleness=0.03)  # S = 0.1, but 3 % stands outside the masks
    assert d["segment"] and d["reason"] == "staleness" and d["staleness"] == pytest.approx(0.03)
    assert on.decide(2, 0.1, 0.1, staleness=0.005)["reason"] == "skip"
    assert on.decide(3, 0.1, 0.1)["staleness"] is None
    with pytest.raises(ValueError, match="staleness"):
        on.decide(4, 0.1, 0.1, staleness=1.5)
    with pytest.raises(ValueError, match="staleness_trigger"):
        mp.MpConfig.from_yaml_str("scheduler: {staleness_trigger: 2.0}\n")
