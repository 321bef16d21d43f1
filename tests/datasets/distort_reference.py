"""Independent numpy reference of Brown–Conrady distortion, written from the formula (not OpenCV,
not the engine): used by tests/datasets/test_undistort.py and benches/undistort_ate.py to make
distorted copies of synthetic sequences.

Model (OpenCV / TUM order k1 k2 p1 p2 k3), on normalised coordinates (x, y) = ((u - cx) / fx,
(v - cy) / fy) with r^2 = x^2 + y^2:

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

A distorted image shows at distorted pixel q the scene of the undistorted pixel p with
distort(p) = q; so to distort an image, each distorted pixel inverts the model (Newton's method,
vectorised) and samples the original there.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np

TUM_FR1 = (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
BONN = (0.039903, -0.099343, -0.000730, -0.000144, 0.0)
BONN_K = (542.822841, 542.576870, 315.593520, 237.756098)


def distort_normalised(x, y, d):
    k1, k2, p1, p2, k3 = d
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def undistort_normalised(xd, yd, d, iterations=50):
    """Invert :func:`distort_normalised` by Newton's method with a numeric Jacobian."""
    x, y = np.array(xd, dtype=np.float64), np.array(yd, dtype=np.float64)
    h = 1e-7
    for _ in range(iterations):
        fx, fy = distort_normalised(x, y, d)
        ex, ey = fx - xd, fy - yd
        if max(np.abs(ex).max(), np.abs(ey).max()) < 1e-13:
            break
        ax, ay = distort_normalised(x + h, y, d)
        bx, by = distort_normalised(x, y + h, d)
        j00, j10 = (ax - fx) / h, (ay - fy) / h
        j01, j11 = (bx - fx) / h, (by - fy) / h
        det = j00 * j11 - j01 * j10
        x = x - (j11 * ex - j01 * ey) / det
        y = y - (-j10 * ex + j00 * ey) / det
    fx, fy = distort_normalised(x, y, d)
    assert max(np.abs(fx - xd).max(), np.abs(fy - yd).max()) < 1e-10, "Newton did not converge"
    return x, y


def pixel_grid(width, height):
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return u, v


def distorted_source(K, d, width, height):
    """For each undistorted pixel, its position (u_d, v_d) in the distorted image."""
    fx, fy, cx, cy = K
    u, v = pixel_grid(width, height)
    xd, yd = distort_normalised((u - cx) / fx, (v - cy) / fy, d)
    return fx * xd + cx, fy * yd + cy


def undistorted_source(K, d, width, height):
    """For each distorted pixel, the undistorted pixel (u, v) it shows."""
    fx, fy, cx, cy = K
    u, v = pixel_grid(width, height)
    x, y = undistort_normalised((u - cx) / fx, (v - cy) / fy, d)
    return fx * x + cx, fy * y + cy


def inside(u, v, width, height):
    return (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)


def sample_bilinear(image, u, v):
    """Bilinear samples of an (H, W, C) or (H, W) image at float positions (edge-clamped)."""
    height, width = image.shape[:2]
    uc = np.clip(u, 0, width - 1)
    vc = np.clip(v, 0, height - 1)
    u0 = np.minimum(np.floor(uc).astype(int), width - 2)
    v0 = np.minimum(np.floor(vc).astype(int), height - 2)
    a, b = uc - u0, vc - v0
    img = image.astype(np.float64)
    if img.ndim == 3:
        a, b = a[..., None], b[..., None]
    top = img[v0, u0] * (1 - a) + img[v0, u0 + 1] * a
    bottom = img[v0 + 1, u0] * (1 - a) + img[v0 + 1, u0 + 1] * a
    return top * (1 - b) + bottom * b


def nearest_index(u, v, width, height):
    """Nearest pixel (round half up) of float positions, clipped into the image."""
    return (
        np.clip(np.floor(u + 0.5).astype(int), 0, width - 1),
        np.clip(np.floor(v + 0.5).astype(int), 0, height - 1),
    )


def distort_frame(rgb, depth_png, K, d, source=None):
    """The distorted images of an undistorted colour (H, W, 3) and raw uint16 depth (H, W):
    colour bilinear, depth nearest (0 outside the original). ``source``: a precomputed
    :func:`undistorted_source` of the same camera."""
    height, width = depth_png.shape
    su, sv = source if source is not None else undistorted_source(K, d, width, height)
    ok = inside(su, sv, width, height)
    colour = np.clip(np.round(sample_bilinear(rgb, su, sv)), 0, 255).astype(np.uint8)
    colour[~ok] = 0
    nu, nv = nearest_index(su, sv, width, height)
    depth = np.where(ok, depth_png[nv, nu], 0).astype(np.uint16)
    return colour, depth


def band_limit(folder: Path, sigma: float) -> None:
    """Blur a sequence folder's colour images in place (a Gaussian optics PSF of ``sigma`` px)."""
    for path in sorted((folder / "rgb").glob("*.png")):
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(path), cv2.GaussianBlur(image, (0, 0), sigma))


def distort_sequence(src: Path, dst: Path, K, d, write_yaml: bool) -> Path:
    """Copy a ``dags-slam synth`` folder with its colour and depth images distorted.

    ``write_yaml``: rewrite intrinsics.yaml with ``distortion``; otherwise drop it (the folder
    name must then give the calibration). Masks and static renders are not copied.
    """
    dst.mkdir(parents=True)
    for name in ("rgb.txt", "depth.txt", "groundtruth.txt"):
        shutil.copy(src / name, dst / name)
    for folder in ("rgb", "depth"):
        (dst / folder).mkdir()
    source = None
    for rgb_path in sorted((src / "rgb").glob("*.png")):
        depth_path = src / "depth" / rgb_path.name
        rgb = cv2.imread(str(rgb_path), cv2.IMREAD_UNCHANGED)
        depth = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
        if source is None:
            source = undistorted_source(K, d, depth.shape[1], depth.shape[0])
        colour, raw = distort_frame(rgb, depth, K, d, source)
        cv2.imwrite(str(dst / "rgb" / rgb_path.name), colour)
        cv2.imwrite(str(dst / "depth" / rgb_path.name), raw)
    if write_yaml:
        text = (src / "intrinsics.yaml").read_text()
        text += f"distortion: [{', '.join(repr(float(v)) for v in d)}]\n"
        (dst / "intrinsics.yaml").write_text(text)
    return dst
