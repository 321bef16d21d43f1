"""Property-based fuzzing of the engine's Python bindings (hypothesis).

Every example feeds a binding values drawn from ordinary numbers, 0, +-1e38, extremes, NaN and
Inf, zero and negative sizes, wrong dtypes and shapes, and asserts:

- no hang: a watchdog (``faulthandler.dump_traceback_later(..., exit=True)``) is armed per
  example; it fires even while Rust holds the thread (an endless loop in the engine) and ends
  the run with the stack of the hanging call;
- no panic: pyo3's ``PanicException`` derives from ``BaseException``, so it escapes the
  ``except (ValueError, TypeError)`` below and fails the test;
- the outcome is either a ``ValueError`` / ``TypeError`` or, for finite input, a finite output
  (NaN only where documented: ``project_points`` rows of points that do not project).

Example counts are set so that the whole file runs in well under a minute on two cores.
"""

from __future__ import annotations

import contextlib
import faulthandler
import functools
import os
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from dags_slam import _core, raster

# Casting the drawn float64 extremes to float32 overflows on purpose (Inf inputs).
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")

#: Seconds one example may take before the watchdog ends the run.
EXAMPLE_TIMEOUT_S = 20.0

FUZZ = settings(
    max_examples=120,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
SLOW_FUZZ = settings(FUZZ, max_examples=40)


#: Where the watchdog writes: the terminal's stderr, not pytest's capture (which is lost when
#: the watchdog ends the process).
_WATCHDOG_STREAM: dict[str, object] = {}


@pytest.fixture(scope="module", autouse=True)
def _uncaptured_stderr(pytestconfig):
    capman = pytestconfig.pluginmanager.getplugin("capturemanager")
    with capman.global_and_fixture_disabled() if capman else contextlib.nullcontext():
        stream = os.fdopen(os.dup(2), "w")
    _WATCHDOG_STREAM["file"] = stream
    yield
    _WATCHDOG_STREAM.clear()
    stream.close()


@contextlib.contextmanager
def watchdog():
    stream = _WATCHDOG_STREAM.get("file", sys.stderr)
    faulthandler.dump_traceback_later(EXAMPLE_TIMEOUT_S, exit=True, file=stream)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def guarded(test):
    """Runs each example under the watchdog."""

    @functools.wraps(test)
    def wrapper(*args, **kwargs):
        with watchdog():
            return test(*args, **kwargs)

    return wrapper


EXTREMES = [0.0, -0.0, 1e38, -1e38, 3e38, 1e308, -1e308, 1e-308, np.nan, np.inf, -np.inf]
#: Any float a user might pass, extremes over-represented.
values = st.one_of(
    st.floats(-10.0, 10.0),
    st.sampled_from(EXTREMES),
    st.floats(allow_nan=True, allow_infinity=True),
)
finite_values = st.one_of(st.floats(-10.0, 10.0), st.floats(allow_nan=False, allow_infinity=False))


#: Plausible scenes: Gaussians in front of the camera with moderate parameters.
plausible = st.floats(-3.0, 3.0, width=32)


def float_arrays(shape, dtype=np.float64, elements=values):
    if dtype is np.float32 and elements is not plausible:
        # Drawn in float64 and cast: hypothesis refuses float32 elements that round or overflow,
        # and these tests want exactly those (Inf from overflow, rounded extremes).
        return hnp.arrays(np.float64, shape, elements=values).map(
            lambda a: a.astype(np.float32)
        )
    return hnp.arrays(dtype, shape, elements=elements)


#: Objects a wrongly typed array argument may be: other dtypes, shapes, lists, None, scalars.
wrong_arrays = st.one_of(
    hnp.arrays(
        st.sampled_from([np.float32, np.float64, np.int64, np.uint8, np.uint16, np.bool_]),
        hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4),
    ),
    st.just(None),
    st.just("text"),
    st.just([[1.0, 2.0], [3.0, 4.0]]),
    st.floats(allow_nan=True),
)
sizes = st.one_of(st.integers(-3, 40), st.sampled_from([0, -1, 2**31, 2**40, -(2**63)]))


def is_finite(*arrays) -> bool:
    return all(np.all(np.isfinite(np.asarray(a, dtype=np.float64))) for a in arrays)


REFUSED = None


def call(fn, *args, **kwargs):
    """The result, or ``REFUSED`` (None) when the binding refused the input with
    ValueError/TypeError."""
    try:
        return fn(*args, **kwargs)
    except (ValueError, TypeError):
        return REFUSED


def accepted(fn, *args, **kwargs) -> bool:
    """Whether a call returning None on success went through (False: ValueError/TypeError)."""
    try:
        fn(*args, **kwargs)
    except (ValueError, TypeError):
        return False
    return True


def rotation(axis, angle):
    a = np.asarray(axis, float)
    n = np.linalg.norm(a)
    a = a / n if n > 1e-6 else np.array([0.0, 0.0, 1.0])
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


axes = st.tuples(*[st.floats(-1, 1)] * 3)
angles = st.one_of(st.floats(0, np.pi), st.just(np.pi), st.floats(np.pi - 1e-6, np.pi))


# --- so3 / se3 ---------------------------------------------------------------------------------


@FUZZ
@given(phi=float_arrays(3))
@guarded
def test_so3_exp(phi):
    r = call(_core.so3_exp, phi)
    if is_finite(phi):
        assert r is not None and is_finite(r)
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-9)
    else:
        assert r is None


@FUZZ
@given(m=float_arrays((3, 3)), axis=axes, angle=angles, noise=st.floats(-1e-3, 1e-3))
@guarded
def test_so3_log(m, axis, angle, noise):
    for candidate in (m, rotation(axis, angle) + noise, -rotation(axis, angle)):
        phi = call(_core.so3_log, candidate)
        if phi is not None:
            assert is_finite(phi) and np.linalg.norm(phi) <= np.pi + 1e-12
            assert np.allclose(_core.so3_exp(phi), candidate, atol=1e-3)
    exact = rotation(axis, angle)
    phi = _core.so3_log(exact)
    assert np.allclose(_core.so3_exp(phi), exact, atol=1e-9)


@FUZZ
@given(xi=float_arrays(6), m=float_arrays((4, 4)))
@guarded
def test_se3_exp_log(xi, m):
    t = call(_core.se3_exp, xi)
    if t is not None:
        assert is_finite(t)
        back = call(_core.se3_log, t)
        assert back is None or is_finite(back)
    elif is_finite(xi):
        # Refused finite input: only when the translation overflows float64.
        assert np.max(np.abs(xi[:3])) > 1e300
    out = call(_core.se3_log, m)
    assert out is None or is_finite(out)


@FUZZ
@given(arg=wrong_arrays)
@guarded
def test_geometry_wrong_types(arg):
    for fn in (_core.so3_exp, _core.so3_log, _core.se3_exp, _core.se3_log):
        out = call(fn, arg)
        assert out is None or is_finite(out)


# --- alignment, projection, back-projection ----------------------------------------------------


@FUZZ
@given(
    src=float_arrays(st.tuples(st.integers(0, 6), st.just(3))),
    noise=float_arrays(st.tuples(st.integers(0, 6), st.just(3)), elements=finite_values),
    with_scale=st.booleans(),
)
@guarded
def test_umeyama(src, noise, with_scale):
    dst = src[: len(noise)] + noise[: len(src)]
    out = call(_core.umeyama, src[: len(dst)], dst, with_scale)
    if out is not None:
        r, t, s = out
        assert is_finite(r, t, s) and np.allclose(r.T @ r, np.eye(3), atol=1e-6)


@FUZZ
@given(
    points=float_arrays(st.tuples(st.integers(0, 5), st.just(3))),
    intrinsics=st.tuples(values, values, values, values),
)
@guarded
def test_project_points(points, intrinsics):
    uv = call(_core.project_points, points, *intrinsics)
    if uv is None:
        return
    assert uv.shape == (len(points), 2) and not np.any(np.isinf(uv))
    fx, fy, cx, cy = intrinsics
    with np.errstate(all="ignore"):
        expect_u = fx * (points[:, 0] / points[:, 2]) + cx
        expect_v = fy * (points[:, 1] / points[:, 2]) + cy
    projectable = (points[:, 2] > 0) & np.isfinite(expect_u) & np.isfinite(expect_v)
    assert np.array_equal(np.isfinite(uv).all(axis=1), projectable)


@FUZZ
@given(
    depth=float_arrays(
        st.tuples(st.integers(0, 4), st.integers(0, 4)), np.float32, values.map(np.float32)
    ),
    intrinsics=st.tuples(values, values, values, values),
    limits=st.tuples(values, values),
)
@guarded
def test_backproject_depth(depth, intrinsics, limits):
    out = call(_core.backproject_depth, depth, *intrinsics, *limits)
    if out is not None:
        xyz, idx = out
        assert is_finite(xyz) and len(xyz) == len(idx)
        assert np.all((idx >= 0) & (idx < depth.size))


# --- epipolar ----------------------------------------------------------------------------------


poses = st.one_of(
    float_arrays((4, 4)),
    st.builds(
        lambda axis, angle, t, flip: np.block(
            [[rotation(axis, angle) * (-1 if flip else 1), np.array(t)[:, None]],
             [np.zeros((1, 3)), np.ones((1, 1))]]
        ),
        axes, angles, st.tuples(values, values, values), st.booleans(),
    ),
)


@FUZZ
@given(pose=poses, intrinsics=st.tuples(values, values, values, values))
@guarded
def test_fundamental_from_pose(pose, intrinsics):
    f = call(_core.fundamental_from_pose, *intrinsics, pose)
    if f is not None:
        assert is_finite(f)


@FUZZ
@given(
    pose=poses,
    uv=float_arrays(st.tuples(st.integers(0, 10), st.just(4))),
    depth=st.one_of(st.none(), float_arrays(10)),
    threshold=values,
    baseline=values,
    fundamental=st.one_of(st.none(), float_arrays((3, 3))),
)
@guarded
def test_epipolar_verify(pose, uv, depth, threshold, baseline, fundamental):
    n = len(uv)
    out = call(
        _core.epipolar_verify, 500.0, 500.0, 320.0, 240.0, pose,
        np.arange(n, dtype=np.uint64) % 3, uv[:, :2].copy(), uv[:, 2:].copy(),
        None if depth is None else depth[:n].copy(), threshold, baseline, fundamental,
    )
    if out is not None:
        ids, dist, count, static, method = out
        assert method in ("epipolar", "depth_transfer")
        assert len(ids) == len(dist) == len(count) == len(static)


@FUZZ
@given(
    uv=float_arrays(st.tuples(st.integers(0, 12), st.just(4))),
    threshold=values,
    iterations=sizes,
    seed=sizes,
)
@guarded
def test_fundamental_ransac(uv, threshold, iterations, seed):
    out = call(
        _core.fundamental_ransac, uv[:, :2].copy(), uv[:, 2:].copy(), threshold,
        iterations if iterations < 1000 else 5, seed,
    )
    if out is not None:
        f, inliers = out
        assert is_finite(f) and len(inliers) == len(uv)


# --- MP engine and scheduler -------------------------------------------------------------------


@FUZZ
@given(
    n=sizes,
    m=values,
    extend_n=sizes,
    uv=float_arrays(st.tuples(st.integers(0, 6), st.just(2)), np.float32, values.map(np.float32)),
    features=float_arrays(
        st.tuples(st.integers(0, 6), st.just(3)), np.float32, values.map(np.float32)
    ),
    image=st.tuples(sizes, sizes),
)
@guarded
def test_mp_engine(n, m, extend_n, uv, features, image):
    engine = call(_core.MpEngine, _core.MpConfig(), n if n < 1000 else 3)
    if engine is None:
        assert n < 0 or n >= 1000
        return
    before = len(engine)
    count = extend_n if extend_n < 1000 else 2
    if accepted(engine.extend, count, m):
        assert 0.0 <= m <= 1.0 and len(engine) == before + count
    else:
        assert len(engine) == before
    assert is_finite(engine.motion_prob)
    k = len(engine)
    gaussian_uv = np.resize(uv, (k, 2)) if len(uv) else np.zeros((k, 2), np.float32)
    w, h = image
    report = call(
        engine.update, gaussian_uv, np.ones(k, bool), features[:, :2].copy(),
        np.zeros(len(features), np.uint8), features[:, 2].copy(),
        w if w < 1000 else 8, h if h < 1000 else 8,
    )
    if report is not None:
        assert is_finite(engine.motion_prob, report["feature_mp"], report["tau"])
        assert np.all((engine.motion_prob >= 0) & (engine.motion_prob <= 1))


@FUZZ
@given(steps=st.lists(st.tuples(sizes, st.one_of(st.none(), values), values), max_size=6))
@guarded
def test_mp_scheduler(steps):
    scheduler = _core.MpScheduler(_core.MpConfig())
    recorded = 0
    for keyframe, u_bar, r_t in steps:
        d = call(scheduler.decide, keyframe, u_bar, r_t)
        if d is None:
            continue
        recorded += 1
        assert 0 <= r_t <= 1 and (u_bar is None or 0 <= u_bar <= 1)
        assert np.isfinite(d["score"])
    assert len(scheduler.decisions()) == recorded


# --- rasteriser --------------------------------------------------------------------------------


def gaussian_dicts(elements):
    return st.integers(0, 3).flatmap(
        lambda n: st.fixed_dictionaries(
            {
                "means": float_arrays((n, 3), np.float32, elements),
                "log_scales": float_arrays((n, 3), np.float32, elements),
                "quats": float_arrays((n, 4), np.float32, elements),
                "opacity_logits": float_arrays((n,), np.float32, elements),
                "sh": float_arrays((n, 1, 3), np.float32, elements),
            }
        )
    )


f32_values = values.map(np.float32)


@st.composite
def cameras(draw):
    w = draw(st.sampled_from([1, 3, 8, 16, -1, 0]))
    h = draw(st.sampled_from([1, 5, 8, 0]))
    f = draw(st.one_of(st.floats(1.0, 100.0), st.sampled_from([0.0, -5.0, 1e38, np.nan])))
    pose = draw(st.one_of(st.just(np.eye(4)), poses))
    pose = pose.copy()
    if draw(st.booleans()):
        pose[2, 3] = -3.0 if np.all(np.isfinite(pose)) else pose[2, 3]
    return {"fx": f, "fy": f, "cx": w / 2, "cy": h / 2, "width": w, "height": h,
            "world_from_camera": pose}


def check_render(out, camera):
    assert is_finite(*out.values())
    assert out["color"].shape == (camera["height"], camera["width"], 3)


@FUZZ
@given(g=st.one_of(gaussian_dicts(f32_values), gaussian_dicts(plausible)), camera=cameras())
@guarded
def test_render_cpu(g, camera):
    out = call(raster.render, g, camera, "cpu")
    if out is not None:
        check_render(out, camera)


@SLOW_FUZZ
@given(
    g=st.one_of(gaussian_dicts(f32_values), gaussian_dicts(plausible)),
    camera=cameras(),
    scale=st.sampled_from([1.0, 1e10, 3e38, -1e38, np.nan]),
)
@guarded
def test_render_backward_cpu(g, camera, scale):
    w, h = camera["width"], camera["height"]
    grads = None
    if w > 0 and h > 0:
        grads = {"color": np.full((h, w, 3), scale, np.float32),
                 "depth": np.full((h, w), scale, np.float32)}
    out = call(raster.render_backward, g, camera, grads or {}, "cpu")
    if out is not None:
        assert is_finite(*out.values())
        assert abs(scale) <= 1e10 or grads is None


@settings(FUZZ, max_examples=8)
@given(g=gaussian_dicts(plausible), log_scale=st.sampled_from([-30.0, 0.0, 10.0, 19.5, 30.0]))
@guarded
def test_render_wgpu_matches_cpu(g, log_scale):
    """A few small scenes on the wgpu backend: same acceptance and outputs as the CPU one."""
    g = dict(g)
    g["means"] = np.abs(g["means"]) + np.float32(0.5)
    g["log_scales"] = np.full_like(g["log_scales"], log_scale)
    camera = {"fx": 20.0, "fy": 20.0, "cx": 8.0, "cy": 6.0, "width": 16, "height": 12,
              "world_from_camera": np.eye(4)}
    cpu = call(raster.render, g, camera, "cpu")
    try:
        gpu = raster.render(g, camera, "wgpu")
    except ValueError as e:
        if "unavailable" in str(e):
            pytest.skip(f"no wgpu adapter: {e}")
        assert cpu is None, f"wgpu refused what the CPU rendered: {e}"
        return
    assert cpu is not None
    for key in ("color", "alpha", "depth"):
        np.testing.assert_allclose(gpu[key], cpu[key], atol=2e-4, rtol=1e-3)


# --- Tracker.track ------------------------------------------------------------------------------


@st.composite
def frames(draw, w, h):
    kind = draw(st.sampled_from(["ok", "wrong_rgb", "wrong_depth", "values"]))
    rgb = draw(hnp.arrays(np.uint8, (h, w, 3)))
    depth = draw(float_arrays((h, w), np.float32, st.floats(0.0, 5.0, width=32)))
    prior = None
    if kind == "wrong_rgb":
        rgb = draw(wrong_arrays)
    elif kind == "wrong_depth":
        depth = draw(wrong_arrays)
    elif kind == "values":
        depth = draw(float_arrays((h, w), np.float32, f32_values))
        prior = draw(st.one_of(st.none(), float_arrays((h, w), np.float32, f32_values)))
    return rgb, depth, prior


#: Image sizes for the tracker: small, zero, negative or beyond u32 (never a huge allocation).
tracker_sizes = st.one_of(st.integers(-3, 40), st.sampled_from([0, -1, -(2**63), 2**70]))


@settings(FUZZ, max_examples=30)
@given(
    size=st.tuples(tracker_sizes, tracker_sizes),
    intrinsics=st.tuples(values, values),
    data=st.data(),
)
@guarded
def test_tracker_track(size, intrinsics, data):
    w, h = size
    fx, cx = intrinsics
    tracker = call(_core.Tracker, fx, fx, cx, cx, w, h)
    if tracker is None:
        tracker = _core.Tracker(40.0, 40.0, 16.0, 12.0, 32, 24)
        w, h = 32, 24
    elif w * h > 64 * 64:
        return
    for _ in range(2):
        rgb, depth, prior = data.draw(frames(w, h))
        timestamp = data.draw(values)
        out = call(tracker.track, timestamp, rgb, depth, prior)
        if out is not None:
            assert is_finite(out["camera_from_world"], out["world_from_camera"])
            assert out["state"] in ("initialised", "tracking", "recovered", "relocalised", "lost")
