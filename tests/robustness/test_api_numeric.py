"""Bad numeric input to the engine's Python API: each case is one distinct kind of bad input and
asserts the exact exception type and a message naming the argument or field and what is wrong.

Covers geometry (so3/se3 maps, umeyama, projection, back-projection), epipolar verification,
the MP engine and scheduler, the rasteriser and ``Tracker.track``.
"""

from __future__ import annotations

import numpy as np
import pytest

from dags_slam import _core, raster

W, H = 32, 24
FX = FY = 40.0
CX, CY = 15.5, 11.5


def _gaussians(**overrides):
    g = {
        "means": np.array([[0.0, 0.0, 2.0]], np.float32),
        "log_scales": np.full((1, 3), -2.0, np.float32),
        "quats": np.array([[1.0, 0.0, 0.0, 0.0]], np.float32),
        "opacity_logits": np.array([2.0], np.float32),
        "sh": np.zeros((1, 1, 3), np.float32),
    }
    g.update(overrides)
    return g


def _camera(**overrides):
    c = {"fx": FX, "fy": FY, "cx": CX, "cy": CY, "width": W, "height": H}
    c["world_from_camera"] = np.eye(4)
    c.update(overrides)
    return c


def _pose(rotation=None, translation=(0.1, 0.0, 0.0), last_row=(0.0, 0.0, 0.0, 1.0)):
    m = np.eye(4)
    if rotation is not None:
        m[:3, :3] = rotation
    m[:3, 3] = translation
    m[3] = last_row
    return m


def _nan_at(shape, index):
    a = np.eye(*shape) if len(shape) == 2 and shape[0] == shape[1] else np.zeros(shape)
    a[index] = np.nan
    return a


def _frame():
    rgb = np.zeros((H, W, 3), np.uint8)
    depth = np.full((H, W), 2.0, np.float32)
    return rgb, depth


def _epipolar(**kwargs):
    n = 3
    args = {
        "fx": FX,
        "fy": FY,
        "cx": CX,
        "cy": CY,
        "camera2_from_camera1": _pose(),
        "gaussian_ids": np.arange(n, dtype=np.uint64),
        "uv1": np.full((n, 2), 10.0),
        "uv2": np.full((n, 2), 11.0),
    }
    args.update(kwargs)
    return _core.epipolar_verify(**args)


def _mp_update(engine, **kwargs):
    n = len(engine)
    args = {
        "gaussian_uv": np.zeros((n, 2), np.float32),
        "visible": np.ones(n, bool),
        "feature_uv": np.zeros((0, 2), np.float32),
        "feature_level": np.zeros(0, np.uint8),
        "feature_error": np.zeros(0, np.float32),
        "image_width": W,
        "image_height": H,
    }
    args.update(kwargs)
    return engine.update(**args)


REFLECTION = np.diag([1.0, 1.0, -1.0])

# (id, callable, exception type, regex the message must match)
CASES = [
    # --- so3 / se3 -----------------------------------------------------------------------
    ("so3_log_minus_identity", lambda: _core.so3_log(-np.eye(3)), ValueError,
     r"rotation: not a rotation matrix: determinant -1"),
    ("so3_log_reflection", lambda: _core.so3_log(REFLECTION), ValueError,
     r"rotation: not a rotation matrix: determinant -1"),
    ("so3_log_ones", lambda: _core.so3_log(np.ones((3, 3))), ValueError,
     r"rotation: not a rotation matrix: max \|RᵀR − I\|"),
    ("so3_log_zeros", lambda: _core.so3_log(np.zeros((3, 3))), ValueError,
     r"rotation: not a rotation matrix: max \|RᵀR − I\|"),
    ("so3_log_scaled_rotation", lambda: _core.so3_log(2.0 * np.eye(3)), ValueError,
     r"rotation: not a rotation matrix"),
    ("so3_log_nan", lambda: _core.so3_log(_nan_at((3, 3), (1, 2))), ValueError,
     r"rotation: non-finite value at index 5"),
    ("so3_log_inf", lambda: _core.so3_log(np.full((3, 3), np.inf)), ValueError,
     r"rotation: non-finite value at index 0"),
    ("so3_log_wrong_shape", lambda: _core.so3_log(np.eye(4)), ValueError,
     r"rotation: expected shape \(3, 3\), got \[4, 4\]"),
    ("so3_log_int_dtype", lambda: _core.so3_log(np.eye(3, dtype=np.int64)), TypeError,
     r"rotation: expected a float64 numpy array of shape \(3, 3\), got int64"),
    ("so3_log_list", lambda: _core.so3_log([[1.0, 0, 0], [0, 1, 0], [0, 0, 1]]), TypeError,
     r"rotation: expected a float64 numpy array .* got list"),
    ("so3_exp_nan", lambda: _core.so3_exp(np.array([np.nan, 0.0, 0.0])), ValueError,
     r"phi: non-finite value at index 0"),
    ("so3_exp_wrong_length", lambda: _core.so3_exp(np.zeros(4)), ValueError,
     r"phi: expected shape \(3,\), got \[4\]"),
    ("so3_exp_float32", lambda: _core.so3_exp(np.zeros(3, np.float32)), TypeError,
     r"phi: expected a float64 numpy array of shape \(3,\), got float32"),
    ("se3_log_nan", lambda: _core.se3_log(_nan_at((4, 4), (0, 0))), ValueError,
     r"transform: non-finite value at index 0"),
    ("se3_log_inf_translation", lambda: _core.se3_log(_pose(translation=(0, 0, np.inf))),
     ValueError, r"transform: non-finite value at index 11"),
    ("se3_log_bad_last_row", lambda: _core.se3_log(_pose(last_row=(0, 0, 1, 1))), ValueError,
     r"transform: not a rigid transform: last row"),
    ("se3_log_reflection", lambda: _core.se3_log(_pose(rotation=REFLECTION)), ValueError,
     r"transform rotation block: not a rotation matrix: determinant -1"),
    ("se3_exp_nan", lambda: _core.se3_exp(np.array([0, 0, 0, 0, np.inf, 0.0])), ValueError,
     r"xi: non-finite value at index 4"),
    ("se3_exp_overflow", lambda: _core.se3_exp(np.array([1.5e308, 1.5e308, 0, 0, 0, np.pi / 2])),
     ValueError, r"xi: too large, the result overflows float64"),
    # --- alignment, projection ------------------------------------------------------------
    ("umeyama_huge_coordinates",
     lambda: _core.umeyama(np.full((4, 3), 1e200) * np.arange(1, 5)[:, None], np.eye(4, 3)),
     ValueError, r"umeyama src\[0\]: \|coordinate\| must not exceed 1e150"),
    ("umeyama_nan_dst", lambda: _core.umeyama(np.eye(4, 3), _nan_at((4, 3), (2, 1))),
     ValueError, r"dst: non-finite value at index 7"),
    ("umeyama_float32", lambda: _core.umeyama(np.eye(4, 3, dtype=np.float32), np.eye(4, 3)),
     TypeError, r"src: expected a float64 numpy array of shape \(N, 3\), got float32"),
    ("project_negative_fx", lambda: _core.project_points(np.ones((1, 3)), -1.0, FY, CX, CY),
     ValueError, r"invalid camera fx: must be positive and finite, got -1"),
    ("project_nan_fy", lambda: _core.project_points(np.ones((1, 3)), FX, np.nan, CX, CY),
     ValueError, r"invalid camera fy: must be positive and finite, got NaN"),
    ("project_string_cx", lambda: _core.project_points(np.ones((1, 3)), FX, FY, "a", CY),
     TypeError, r"cx: expected a number, got str"),
    ("project_nan_point", lambda: _core.project_points(_nan_at((2, 3), (1, 2)), FX, FY, CX, CY),
     ValueError, r"points_camera: non-finite value at index 5"),
    ("backproject_nan_min_depth",
     lambda: _core.backproject_depth(np.ones((2, 2), np.float32), FX, FY, CX, CY, np.nan),
     ValueError, r"invalid min_depth: must be finite and >= 0, got NaN"),
    ("backproject_max_below_min",
     lambda: _core.backproject_depth(np.ones((2, 2), np.float32), FX, FY, CX, CY, 2.0, 1.0),
     ValueError, r"invalid max_depth: must be >= min_depth \(2\), got 1"),
    ("backproject_float64_depth",
     lambda: _core.backproject_depth(np.ones((2, 2)), FX, FY, CX, CY), TypeError,
     r"depth: expected a float32 numpy array of shape \(H, W\), got float64"),
    ("backproject_empty_image",
     lambda: _core.backproject_depth(np.ones((0, 5), np.float32), FX, FY, CX, CY), ValueError,
     r"depth: expected shape \(H, W\) with H in 1"),
    # --- epipolar -------------------------------------------------------------------------
    ("fundamental_reflection_pose",
     lambda: _core.fundamental_from_pose(FX, FY, CX, CY, _pose(rotation=-np.eye(3))),
     ValueError, r"camera2_from_camera1 rotation block: not a rotation matrix: determinant -1"),
    ("epipolar_nan_pose", lambda: _epipolar(camera2_from_camera1=_nan_at((4, 4), (1, 3))),
     ValueError, r"camera2_from_camera1: non-finite value at index 7"),
    ("epipolar_reflection_pose", lambda: _epipolar(camera2_from_camera1=_pose(REFLECTION)),
     ValueError, r"camera2_from_camera1 rotation block: not a rotation matrix: determinant"),
    ("epipolar_nan_threshold", lambda: _epipolar(threshold_px=np.nan), ValueError,
     r"invalid epipolar threshold_px: must be finite and > 0, got NaN"),
    ("epipolar_negative_baseline", lambda: _epipolar(min_baseline_m=-1.0), ValueError,
     r"invalid epipolar min_baseline_m: must be finite and >= 0, got -1"),
    ("epipolar_nan_fundamental", lambda: _epipolar(fundamental=_nan_at((3, 3), (2, 2))),
     ValueError, r"fundamental: non-finite value at index 8"),
    ("ransac_negative_iterations",
     lambda: _core.fundamental_ransac(np.zeros((8, 2)), np.zeros((8, 2)), 1.0, -1), ValueError,
     r"iterations: must be an integer in \[1, \d+\], got -1"),
    ("ransac_negative_seed",
     lambda: _core.fundamental_ransac(np.zeros((8, 2)), np.zeros((8, 2)), seed=-5), ValueError,
     r"seed: must be an integer in \[0, \d+\], got -5"),
    ("ransac_float_iterations",
     lambda: _core.fundamental_ransac(np.zeros((8, 2)), np.zeros((8, 2)), iterations=2.5),
     TypeError, r"iterations: expected an integer, got float"),
    ("epipolar_int64_ids", lambda: _epipolar(gaussian_ids=np.arange(3)), TypeError,
     r"gaussian_ids: expected a uint64 numpy array of shape \(N,\), got int64"),
    ("epipolar_float32_depth", lambda: _epipolar(depth1=np.ones(3, np.float32)), TypeError,
     r"depth1: expected a float64 numpy array of shape \(N,\), got float32"),
    ("ransac_float32_uv",
     lambda: _core.fundamental_ransac(np.zeros((8, 2), np.float32), np.zeros((8, 2))),
     TypeError, r"uv1: expected a float64 numpy array of shape \(N, 2\), got float32"),
    ("fundamental_float32_pose",
     lambda: _core.fundamental_from_pose(FX, FY, CX, CY, np.eye(4, dtype=np.float32)),
     TypeError, r"camera2_from_camera1: expected a float64 numpy array of shape \(4, 4\)"),
    ("fundamental_extreme_intrinsics",
     lambda: _core.fundamental_from_pose(1.0, 2.0, 1e308, 0.0, _pose(translation=(0, 0, 0))),
     ValueError, r"fundamental_from_pose: degenerate input \(F overflows f64"),
    # --- MP engine and scheduler ----------------------------------------------------------
    ("mp_engine_negative_count", lambda: _core.MpEngine(_core.MpConfig(), -1), ValueError,
     r"num_gaussians: must be an integer in \[0, \d+\], got -1"),
    ("mp_extend_nan", lambda: _core.MpEngine(_core.MpConfig(), 2).extend(3, float("nan")),
     ValueError, r"invalid motion_prob: must lie in \[0, 1\], got NaN"),
    ("mp_extend_above_one", lambda: _core.MpEngine(_core.MpConfig(), 2).extend(3, 1.5),
     ValueError, r"invalid motion_prob: must lie in \[0, 1\], got 1.5"),
    ("mp_extend_negative_n", lambda: _core.MpEngine(_core.MpConfig(), 2).extend(-1, 0.5),
     ValueError, r"n: must be an integer in \[0, \d+\], got -1"),
    ("mp_update_zero_width",
     lambda: _mp_update(_core.MpEngine(_core.MpConfig(), 2), image_width=0), ValueError,
     r"image_width: must be an integer in \[1, \d+\], got 0"),
    ("mp_update_float64_uv",
     lambda: _mp_update(_core.MpEngine(_core.MpConfig(), 2), gaussian_uv=np.zeros((2, 2))),
     TypeError, r"gaussian_uv: expected a float32 numpy array of shape \(N, 2\), got float64"),
    ("mp_update_int32_instance_ids",
     lambda: _mp_update(_core.MpEngine(_core.MpConfig(), 2),
                        instance_ids=np.zeros((H, W), np.int32)),
     TypeError, r"instance_ids: expected a uint16 numpy array of shape \(24, 32\), got int32"),
    ("mp_retain_int_mask",
     lambda: _core.MpEngine(_core.MpConfig(), 2).retain(np.ones(2, np.int64)), TypeError,
     r"keep: expected a bool numpy array of shape \(N,\), got int64"),
    ("scheduler_nan_u_bar",
     lambda: _core.MpScheduler(_core.MpConfig()).decide(0, float("nan"), 0.5), ValueError,
     r"invalid u_bar: must lie in \[0, 1\], got NaN"),
    ("scheduler_r_t_above_one",
     lambda: _core.MpScheduler(_core.MpConfig()).decide(0, None, 2.0), ValueError,
     r"invalid r_t: must lie in \[0, 1\], got 2"),
    ("scheduler_negative_keyframe",
     lambda: _core.MpScheduler(_core.MpConfig()).decide(-1, 0.5, 0.5), ValueError,
     r"keyframe: must be an integer in \[0, 4294967295\], got -1"),
    # --- rasteriser -----------------------------------------------------------------------
    ("render_log_scale_beyond_bound",
     lambda: raster.render(_gaussians(log_scales=np.full((1, 3), 30.0)), _camera(), "cpu"),
     ValueError, r"gaussians.log_scales\[0\]: 30.0 exceeds the largest accepted log-scale 20"),
    ("render_huge_mean",
     lambda: raster.render(_gaussians(means=np.array([[1e20, 0.0, 2.0]])), _camera(), "cpu"),
     ValueError, r"gaussians.means\[0\]: \|1e20\| exceeds the largest accepted magnitude 1e15"),
    ("render_huge_fx", lambda: raster.render(_gaussians(), _camera(fx=1e12), "cpu"), ValueError,
     r"invalid camera fx: \|1000000000000\| exceeds the largest accepted value 1e8 pixels"),
    ("render_far_camera",
     lambda: raster.render(_gaussians(), _camera(world_from_camera=_pose(translation=(1e20, 0, 0))),
                           "cpu"),
     ValueError, r"camera.world_from_camera translation: \|100000000000000000000\| exceeds"),
    ("render_reflected_camera",
     lambda: raster.render(_gaussians(), _camera(world_from_camera=_pose(REFLECTION)), "cpu"),
     ValueError, r"camera\['world_from_camera'\] rotation block: not a rotation matrix"),
    ("render_backward_huge_gradient",
     lambda: raster.render_backward(_gaussians(), _camera(),
                                    {"color": np.full((H, W, 3), 3e38, np.float32)}, "cpu"),
     ValueError, r"grads.color\[0\]: \|3e38\| exceeds the largest accepted magnitude 1e10"),
    # --- Tracker --------------------------------------------------------------------------
    ("tracker_negative_width", lambda: _core.Tracker(FX, FY, CX, CY, -1, H), ValueError,
     r"width: must be an integer in \[1, 4294967295\], got -1"),
    ("tracker_huge_height", lambda: _core.Tracker(FX, FY, CX, CY, W, 2**70), ValueError,
     r"height: must be an integer in \[1, 4294967295\], got 1180591620717411303424"),
    ("track_float64_rgb",
     lambda: _core.Tracker(FX, FY, CX, CY, W, H).track(0.0, _frame()[0].astype(float),
                                                       _frame()[1]),
     TypeError, r"rgb: expected a uint8 numpy array of shape \(24, 32, 3\), got float64"),
    ("track_float64_depth",
     lambda: _core.Tracker(FX, FY, CX, CY, W, H).track(0.0, _frame()[0],
                                                       _frame()[1].astype(float)),
     TypeError, r"depth: expected a float32 numpy array of shape \(24, 32\), got float64"),
    ("track_uint8_prior",
     lambda: _core.Tracker(FX, FY, CX, CY, W, H).track(0.0, *_frame(), np.zeros((H, W), np.uint8)),
     TypeError, r"motion_prior: expected a float32 numpy array of shape \(24, 32\), got uint8"),
    ("tracker_set_mp_int64_ids",
     lambda: _core.Tracker(FX, FY, CX, CY, W, H).set_motion_probabilities(np.arange(3),
                                                                           np.zeros(3)),
     TypeError, r"ids: expected a uint64 numpy array of shape \(N,\), got int64"),
    ("track_negative_depth",
     lambda: _core.Tracker(FX, FY, CX, CY, W, H).track(
         0.0, _frame()[0], np.where(np.arange(H * W).reshape(H, W) == 40, -1.0, 2.0)
         .astype(np.float32)),
     ValueError, r"depth\[40\] = -1: depth must be >= 0 metres \(0 = missing\)"),
    ("track_prior_above_one",
     lambda: _core.Tracker(FX, FY, CX, CY, W, H).track(
         0.0, *_frame(), np.full((H, W), 1.5, np.float32)),
     ValueError, r"motion prior\[0\] = 1.5: a probability must lie in \[0, 1\]"),
]


@pytest.mark.parametrize(("call", "error", "message"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_numeric_input_is_named(call, error, message):
    with pytest.raises(error, match=message) as info:
        call()
    # Exactly the documented type: never a PanicException or an OverflowError subclass.
    assert type(info.value) is error


def test_case_ids_are_distinct():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids)) >= 35


def test_refused_input_changes_no_state():
    engine = _core.MpEngine(_core.MpConfig(), 2)
    with pytest.raises(ValueError):
        engine.extend(3, float("nan"))
    assert len(engine) == 2
    scheduler = _core.MpScheduler(_core.MpConfig())
    with pytest.raises(ValueError):
        scheduler.decide(0, float("nan"), 0.5)
    assert scheduler.decisions() == [] and scheduler.calls == 0
