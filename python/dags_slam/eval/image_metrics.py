"""View-synthesis metrics: PSNR, SSIM, depth L1, LPIPS (SPEC, Evaluation), full-frame or masked.

Images are (H, W, 3) RGB, either uint8 (divided by 255) or float in [0, 1]; the data range is 1.

* PSNR = 10 log10(1 / MSE), MSE over all pixels and channels (``inf`` for identical images).
* SSIM (Wang et al. 2004) with SPEC's pinned parameters: Gaussian window σ = 1.5 truncated at
  3.5 σ (radius 5, so 11 x 11), K1 = 0.01, K2 = 0.03, population (co)variances, computed per
  channel and averaged. Borders: the local statistics are filtered with mirror-reflected padding
  (``scipy.ndimage`` mode ``reflect``, i.e. ``d c b a | a b c d``), and the SSIM map is averaged
  after cropping (11 - 1) / 2 = 5 pixels on every side, so only full-window values count. This
  is exactly scikit-image's ``structural_similarity(gaussian_weights=True, sigma=1.5,
  use_sample_covariance=False, data_range=1.0, channel_axis=-1)``; written here with
  ``scipy.ndimage`` so the masked variant can average the same SSIM map over a region.
* Masked ("static region") variants take ``mask`` = True on pixels that count (the ground-truth
  dynamic mask removed): PSNR's MSE and depth L1 average over those pixels; SSIM averages its
  (cropped) map over them (windows near the mask edge still see the masked-out pixels).
* Depth L1 = mean |D - D_gt| in metres over pixels with valid reference depth (> 0, finite); a
  rendered depth of 0 there (nothing rendered) counts as an error of D_gt.
* LPIPS needs torch, the ``lpips`` package and AlexNet weights already on disk; nothing is ever
  downloaded. Without them :func:`lpips_distance` returns ``None`` and the reason is reported by
  :func:`lpips_availability` ("unavailable", never a made-up number).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Optional, Tuple

import numpy as np
from scipy.ndimage import gaussian_filter

SSIM_SIGMA = 1.5
SSIM_TRUNCATE = 3.5
SSIM_RADIUS = int(SSIM_TRUNCATE * SSIM_SIGMA + 0.5)  # 5: an 11 x 11 window
SSIM_K1 = 0.01
SSIM_K2 = 0.03


def to_float_image(image: np.ndarray) -> np.ndarray:
    """uint8 → float64 / 255; float stays (as float64). Shape (H, W) or (H, W, C)."""
    array = np.asarray(image)
    if array.dtype == np.uint8:
        return array.astype(np.float64) / 255.0
    if not np.issubdtype(array.dtype, np.floating):
        raise ValueError(f"images must be uint8 or float in [0, 1], got {array.dtype}")
    return array.astype(np.float64)


def _pair(rendered: np.ndarray, reference: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    a = to_float_image(rendered)
    b = to_float_image(reference)
    if a.shape != b.shape:
        raise ValueError(f"image shapes differ: {a.shape} vs {b.shape}")
    if a.ndim == 2:
        a, b = a[:, :, None], b[:, :, None]
    if a.ndim != 3:
        raise ValueError(f"expected (H, W) or (H, W, C) images, got {a.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("images contain NaN or infinite values")
    return a, b


def _check_mask(mask: Optional[np.ndarray], shape: Tuple[int, int]) -> Optional[np.ndarray]:
    if mask is None:
        return None
    m = np.asarray(mask, dtype=bool)
    if m.shape != shape:
        raise ValueError(f"mask shape {m.shape} does not match image {shape}")
    if not m.any():
        raise ValueError("mask selects no pixel")
    return m


def psnr(rendered: np.ndarray, reference: np.ndarray, mask: Optional[np.ndarray] = None) -> float:
    """PSNR in dB for data range 1 (``mask``: pixels that count)."""
    a, b = _pair(rendered, reference)
    m = _check_mask(mask, a.shape[:2])
    squared = (a - b) ** 2
    mse = float(squared.mean() if m is None else squared[m].mean())
    return float("inf") if mse == 0.0 else float(10.0 * np.log10(1.0 / mse))


def ssim_map(rendered: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-pixel SSIM (H, W, C), before border cropping."""
    a, b = _pair(rendered, reference)
    if min(a.shape[:2]) < 2 * SSIM_RADIUS + 1:
        raise ValueError(f"SSIM needs images of at least 11 x 11 pixels, got {a.shape[:2]}")
    c1 = SSIM_K1**2
    c2 = SSIM_K2**2
    out = np.empty_like(a)
    for ch in range(a.shape[2]):
        x = a[:, :, ch]
        y = b[:, :, ch]

        def blur(img: np.ndarray) -> np.ndarray:
            return gaussian_filter(img, SSIM_SIGMA, mode="reflect", truncate=SSIM_TRUNCATE)

        mx, my = blur(x), blur(y)
        vx = blur(x * x) - mx * mx
        vy = blur(y * y) - my * my
        cxy = blur(x * y) - mx * my
        out[:, :, ch] = ((2 * mx * my + c1) * (2 * cxy + c2)) / (
            (mx * mx + my * my + c1) * (vx + vy + c2)
        )
    return out


def ssim(rendered: np.ndarray, reference: np.ndarray, mask: Optional[np.ndarray] = None) -> float:
    """Mean SSIM over the 5-pixel-cropped map (and over ``mask`` pixels when given)."""
    full = ssim_map(rendered, reference)
    r = SSIM_RADIUS
    cropped = full[r:-r, r:-r, :]
    if mask is None:
        return float(cropped.mean())
    m = _check_mask(mask, full.shape[:2])[r:-r, r:-r]
    if not m.any():
        raise ValueError("mask selects no pixel away from the 5-pixel SSIM border")
    return float(cropped[m].mean())


def depth_l1(
    rendered_depth: np.ndarray, reference_depth: np.ndarray, mask: Optional[np.ndarray] = None
) -> float:
    """Mean absolute depth error (m) over pixels with valid reference depth (and ``mask``)."""
    d = np.asarray(rendered_depth, dtype=np.float64)
    g = np.asarray(reference_depth, dtype=np.float64)
    if d.shape != g.shape or d.ndim != 2:
        raise ValueError(f"depth maps must be (H, W) of equal shape: {d.shape} vs {g.shape}")
    valid = np.isfinite(g) & (g > 0)
    if mask is not None:
        valid &= _check_mask(mask, g.shape)
    if not np.all(np.isfinite(d[valid])):
        raise ValueError("rendered depth contains NaN or infinite values")
    if not valid.any():
        raise ValueError("no pixel has valid reference depth")
    return float(np.abs(d[valid] - g[valid]).mean())


_ALEXNET_CHECKPOINT = "alexnet-owt-7be5be79.pth"
_lpips_model = None


def lpips_availability() -> Tuple[bool, str]:
    """Whether LPIPS can run here without downloading anything, and why not."""
    for module in ("torch", "lpips"):
        if importlib.util.find_spec(module) is None:
            return False, f"unavailable: Python package '{module}' is not installed"
    import torch

    checkpoint = Path(torch.hub.get_dir()) / "checkpoints" / _ALEXNET_CHECKPOINT
    if not checkpoint.is_file():
        return False, f"unavailable: AlexNet weights not found at {checkpoint}"
    return True, "available"


def lpips_distance(rendered: np.ndarray, reference: np.ndarray) -> Optional[float]:
    """LPIPS (AlexNet) or ``None`` when :func:`lpips_availability` says it cannot run."""
    available, _ = lpips_availability()
    if not available:
        return None
    import lpips
    import torch

    global _lpips_model
    if _lpips_model is None:
        _lpips_model = lpips.LPIPS(net="alex", verbose=False).eval()
    a, b = _pair(rendered, reference)

    def tensor(img: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(img.transpose(2, 0, 1)[None].astype(np.float32) * 2.0 - 1.0)

    with torch.no_grad():
        return float(_lpips_model(tensor(a), tensor(b)).item())
