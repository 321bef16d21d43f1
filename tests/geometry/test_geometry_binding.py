"""The Rust geometry reaches Python intact: checked against scipy and independent numpy code."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dags_slam import geometry


def numpy_umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool):
    """Textbook Umeyama (1991) in numpy, a second implementation for the cross-check."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    u, d, vt = np.linalg.svd(cov)
    s = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s[2, 2] = -1
    r = u @ s @ vt
    scale = np.trace(np.diag(d) @ s) / xs.var(0).sum() if with_scale else 1.0
    return r, mu_d - scale * r @ mu_s, scale


def test_so3_exp_matches_scipy():
    rng = np.random.default_rng(0)
    for _ in range(20):
        phi = rng.normal(size=3)
        expected = Rotation.from_rotvec(phi).as_matrix()
        np.testing.assert_allclose(geometry.so3_exp(phi), expected, atol=1e-12)
        back = geometry.so3_log(expected)
        np.testing.assert_allclose(
            Rotation.from_rotvec(back).as_matrix(), expected, atol=1e-12
        )


def test_se3_exp_log_round_trip_and_translation_first():
    rng = np.random.default_rng(1)
    for _ in range(20):
        xi = rng.normal(scale=0.7, size=6)
        t = geometry.se3_exp(xi)
        assert t.shape == (4, 4)
        np.testing.assert_allclose(t[3], [0, 0, 0, 1])
        np.testing.assert_allclose(t[:3, :3], Rotation.from_rotvec(xi[3:]).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(geometry.se3_log(t), xi, atol=1e-9)
    pure = geometry.se3_exp(np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(pure[:3, 3], [0.1, -0.2, 0.3])


@pytest.mark.parametrize("with_scale", [False, True])
def test_umeyama_agrees_with_numpy_and_recovers_transform(with_scale):
    rng = np.random.default_rng(2)
    src = rng.uniform(-2, 2, size=(100, 3))
    r_true = Rotation.from_rotvec([0.3, -0.8, 1.9]).as_matrix()
    t_true = np.array([0.5, -1.0, 2.0])
    s_true = 1.7 if with_scale else 1.0
    dst = s_true * src @ r_true.T + t_true
    r, t, s = geometry.umeyama(src, dst, with_scale)
    np.testing.assert_allclose(r, r_true, atol=1e-10)
    np.testing.assert_allclose(t, t_true, atol=1e-10)
    assert s == pytest.approx(s_true, abs=1e-10)
    noisy = dst + rng.normal(scale=0.05, size=dst.shape)
    r, t, s = geometry.umeyama(src, noisy, with_scale)
    r2, t2, s2 = numpy_umeyama(src, noisy, with_scale)
    np.testing.assert_allclose(r, r2, atol=1e-10)
    np.testing.assert_allclose(t, t2, atol=1e-10)
    assert s == pytest.approx(s2, abs=1e-10)


def test_umeyama_errors_are_value_errors():
    pts = np.random.default_rng(3).normal(size=(5, 3))
    with pytest.raises(ValueError, match="src"):
        geometry.umeyama(pts[:, :2].copy(), pts)
    with pytest.raises(ValueError, match="at least 3"):
        geometry.umeyama(pts[:2], pts[:2])
    bad = pts.copy()
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        geometry.umeyama(pts, bad)


def test_project_points_formula_and_behind_camera():
    fx, fy, cx, cy = 535.4, 539.2, 320.1, 247.6
    pts = np.array([[0.2, -0.1, 2.0], [0.0, 0.0, -1.0]])
    uv = geometry.project_points(pts, fx, fy, cx, cy)
    np.testing.assert_allclose(uv[0], [fx * 0.1 + cx, fy * -0.05 + cy])
    assert np.isnan(uv[1]).all()


def test_backproject_real_tum_frame(shared):
    import cv2

    depth_png = cv2.imread(str(shared / "data/tum_frame/TUM_depth.png"), cv2.IMREAD_UNCHANGED)
    assert depth_png.dtype == np.uint16
    depth = depth_png.astype(np.float32) / 5000.0
    fx, fy, cx, cy = 535.4, 539.2, 320.1, 247.6
    xyz, idx = geometry.backproject_depth(depth, fx, fy, cx, cy)
    valid = np.flatnonzero(depth.ravel() > 0)
    np.testing.assert_array_equal(idx, valid)
    v, u = np.divmod(idx, depth.shape[1])
    z = depth.ravel()[idx]
    np.testing.assert_allclose(xyz[:, 2], z)
    np.testing.assert_allclose(xyz[:, 0], (u - cx) / fx * z, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(xyz[:, 1], (v - cy) / fy * z, rtol=1e-5, atol=1e-6)
    # Re-projection lands on the source pixel centres.
    uv = geometry.project_points(xyz.astype(np.float64), fx, fy, cx, cy)
    np.testing.assert_allclose(uv[:, 0], u, atol=1e-3)
    np.testing.assert_allclose(uv[:, 1], v, atol=1e-3)
    with pytest.raises(ValueError, match="fx"):
        geometry.backproject_depth(depth, -1.0, fy, cx, cy)
