"""The mapping loss L_G against an independent numpy implementation of SPEC's formulas
(Mapping): L_pho, L_depth, L_MP and L_edge (Canny edges by OpenCV, the warp, bilinear sampling
and the Huber kernel written out here) on a tiny scene rendered by `dags_slam.raster.render`;
finite differences of L_MP's gradient by value. (The gradients of L_pho / L_depth / L_edge
through the rasteriser are checked by finite differences in Rust: `mapping::losses`.)"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dags_slam import _core, raster

W, H = 48, 36
FX = FY = 40.0
CX, CY = 23.5, 17.5


def scene(seed: int = 3, n: int = 60):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.9, 0.9, n)
    y = rng.uniform(-0.6, 0.6, n)
    z = rng.uniform(1.8, 2.6, n)
    g = {
        "means": np.stack([x, y, z], 1).astype(np.float32),
        "log_scales": np.log(rng.uniform(0.04, 0.12, (n, 3))).astype(np.float32),
        "quats": rng.normal(size=(n, 4)).astype(np.float32),
        "opacity_logits": rng.uniform(0.5, 3.0, n).astype(np.float32),
        "sh": rng.normal(0, 0.6, (n, 1, 3)).astype(np.float32),
        "motion_prob": rng.uniform(0, 1, n).astype(np.float32),
    }
    return g


def camera(world_from_camera=None):
    return {"fx": FX, "fy": FY, "cx": CX, "cy": CY, "width": W, "height": H,
            "world_from_camera": np.eye(4) if world_from_camera is None else world_from_camera}


def targets(seed: int = 4):
    rng = np.random.default_rng(seed)
    rgb = rng.uniform(0, 1, (H, W, 3)).astype(np.float32)
    depth = rng.uniform(1.9, 2.4, (H, W)).astype(np.float32)
    depth[rng.uniform(size=(H, W)) < 0.1] = 0.0
    return rgb, depth


def pose(tx=0.0, ty=0.0, tz=0.0, rz=0.0):
    c, s = np.cos(rz), np.sin(rz)
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    m[:3, 3] = [tx, ty, tz]
    return m


def numpy_losses(out, rgb, depth, weighting="mp", mask=None, depth_min_alpha=0.5):
    """SPEC, Mapping: L_pho and L_depth with w(u) (stop-gradient)."""
    color, d_acc, alpha = out["color"], out["depth"], out["alpha"]
    if weighting == "mp":
        w = out["static_weight"].astype(np.float64)
    elif weighting == "none":
        w = np.ones((H, W))
    else:
        w = np.where(mask, 0.0, 1.0)
    pho = np.mean(w * np.abs(color.astype(np.float64) - rgb).sum(2) / 3.0)
    valid = (depth > 0) & (alpha > depth_min_alpha)
    d = d_acc[valid] / alpha[valid]
    dep = np.mean(w[valid] * np.abs(d - depth[valid]))
    return pho, dep


def numpy_edge(out_j, gray_i, depth_i, j_from_i, reference="transferred", delta=0.02,
               depth_min_alpha=0.5, weighting="mp"):
    """L_edge: Canny edges of frame i with depth, warped into j, bilinear D_j and w_j, Huber."""
    edges = cv2.Canny(gray_i, 50, 150) > 0
    vs, us = np.nonzero(edges & (depth_i > 0))
    z = depth_i[vs, us].astype(np.float64)
    p_i = np.stack([(us - CX) / FX * z, (vs - CY) / FY * z, z], 1)
    p_j = p_i @ j_from_i[:3, :3].T + j_from_i[:3, 3]
    front = p_j[:, 2] > 0
    u = FX * p_j[:, 0] / p_j[:, 2] + CX
    v = FY * p_j[:, 1] / p_j[:, 2] + CY
    x0, y0 = np.floor(u), np.floor(v)
    inside = front & (x0 >= 0) & (y0 >= 0) & (x0 + 1 < W) & (y0 + 1 < H)
    alpha = out_j["alpha"].astype(np.float64)
    expected = np.where(alpha > 0, out_j["depth"] / np.maximum(alpha, 1e-30), 0.0)
    w_img = (out_j["static_weight"].astype(np.float64) if weighting == "mp"
             else np.ones((H, W)))
    residuals = []
    for k in np.nonzero(inside)[0]:
        xa, ya = int(x0[k]), int(y0[k])
        fx, fy = u[k] - xa, v[k] - ya
        corners = [(ya, xa), (ya, xa + 1), (ya + 1, xa), (ya + 1, xa + 1)]
        bil = [(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy]
        if any(alpha[c] <= depth_min_alpha for c in corners):
            continue
        d_j = sum(b * expected[c] for b, c in zip(bil, corners))
        w_j = sum(b * w_img[c] for b, c in zip(bil, corners))
        ref = p_j[k, 2] if reference == "transferred" else z[k]
        residuals.append(w_j * (d_j - ref))
    r = np.abs(np.asarray(residuals))
    huber = np.where(r <= delta, 0.5 * r**2, delta * (r - 0.5 * delta))
    per_pixel = float(huber.sum()) / (out_j["depth"].size)
    return float(huber.mean()), per_pixel, len(residuals), int(edges[depth_i > 0].sum())


@pytest.mark.parametrize("weighting", ["mp", "none", "hard_mask"])
def test_photometric_and_depth_terms_match_numpy(weighting):
    g = scene()
    rgb, depth = targets()
    mask = np.zeros((H, W), bool)
    mask[5:20, 10:30] = True
    out = raster.render(g, camera(), backend="cpu")
    got = _core.mapping_loss(g, camera(), rgb, depth, weighting=weighting,
                             instance_mask=mask if weighting == "hard_mask" else None)
    pho, dep = numpy_losses(out, rgb, depth, weighting, mask)
    assert got["pho"] == pytest.approx(pho, rel=1e-5)
    assert got["depth"] == pytest.approx(dep, rel=1e-5)
    assert got["depth_pixels"] == int(((depth > 0) & (out["alpha"] > 0.5)).sum())
    assert got["total"] == pytest.approx(0.9 * pho + 0.1 * dep, rel=1e-5)


def test_motion_regulariser_matches_numpy_and_its_finite_difference():
    g = scene()
    rng = np.random.default_rng(9)
    previous = (g["means"] + rng.normal(0, 0.01, g["means"].shape)).astype(np.float32)
    rgb, depth = targets()
    got = _core.mapping_loss(g, camera(), rgb, depth, previous_means=previous)

    def l_mp(means):
        d = means.astype(np.float64) - previous
        return np.mean((1.0 - g["motion_prob"]) * (d**2).sum(1))

    assert got["mp"] == pytest.approx(l_mp(g["means"]), rel=1e-5)
    # The analytic gradient 2 (1 − M)(μ − μ_prev) / N against a central difference.
    n = g["means"].shape[0]
    analytic = 2 * (1 - g["motion_prob"][:, None]) * (g["means"] - previous) / n
    eps = 1e-4
    for k, a in [(0, 0), (7, 2), (31, 1)]:
        plus, minus = g["means"].astype(np.float64), g["means"].astype(np.float64)
        plus[k, a] += eps
        minus[k, a] -= eps
        fd = (l_mp(plus) - l_mp(minus)) / (2 * eps)
        assert fd == pytest.approx(analytic[k, a], rel=1e-4, abs=1e-9)


@pytest.mark.parametrize("reference", ["transferred", "sensor_i"])
def test_edge_term_matches_numpy(reference):
    g = scene(n=120)
    # Frame i: a textured grey image with a depth map; frame j is rendered 4 cm away.
    rng = np.random.default_rng(2)
    gray = np.zeros((H, W), np.uint8)
    gray[:, W // 2:] = 200
    gray[H // 3: 2 * H // 3, 8:20] = 90
    gray = np.clip(gray.astype(int) + rng.integers(-3, 4, gray.shape), 0, 255).astype(np.uint8)
    depth_i = rng.uniform(2.0, 2.2, (H, W)).astype(np.float32)
    depth_i[:3, :] = 0.0
    world_from_j = pose(tx=0.04, rz=0.02)
    j_from_i = np.linalg.inv(world_from_j)  # camera i at the world origin
    rgb, depth = targets()
    cam_j = camera(world_from_j)
    out_j = raster.render(g, cam_j, backend="cpu")
    mean, per_pixel, count, points = numpy_edge(out_j, gray, depth_i, j_from_i, reference)
    for normalisation, value in (("samples", mean), ("pixels", per_pixel)):
        got = _core.mapping_loss(g, cam_j, rgb, depth, edge_gray=gray, edge_depth=depth_i,
                                 camera_j_from_i=j_from_i, edge_reference=reference,
                                 edge_normalisation=normalisation)
        assert got["edge_points"] == points > 20
        assert got["edge_samples"] == count > 10
        assert got["edge"] == pytest.approx(value, rel=1e-4)


def test_bad_loss_inputs_are_errors_naming_the_field():
    g = scene()
    rgb, depth = targets()
    with pytest.raises(ValueError, match="target_rgb"):
        _core.mapping_loss(g, camera(), rgb[:5], depth)
    with pytest.raises(ValueError, match="weighting"):
        _core.mapping_loss(g, camera(), rgb, depth, weighting="soft")
    with pytest.raises(ValueError, match="all three"):
        _core.mapping_loss(g, camera(), rgb, depth, edge_gray=np.zeros((H, W), np.uint8))
    with pytest.raises(ValueError, match="previous_means"):
        _core.mapping_loss(g, camera(), rgb, depth, previous_means=np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError, match="depth_min_alpha"):
        _core.mapping_loss(g, camera(), rgb, depth, depth_min_alpha=1.5)
    with pytest.raises(ValueError, match="huber_delta"):
        _core.mapping_loss(g, camera(), rgb, depth, huber_delta=float("nan"))
    with pytest.raises(ValueError, match="lambdas"):
        _core.mapping_loss(g, camera(), rgb, depth, lambdas=(0.9, -0.1, 500.0, 300.0))
    with pytest.raises(ValueError, match="edge_normalisation"):
        _core.mapping_loss(g, camera(), rgb, depth, edge_normalisation="mean")
