"""Kinect-like sensor model: depth noise, quantisation and holes; colour noise, exposure, blur.

Depth (``DepthModel.apply``), from the noise-free z-depth of the ray caster:
1. axial noise with sigma(z) = sigma0 + sigma2 (z - 0.4)^2 (Nguyen, Izadi, Lovell 2012, Kinect v1);
2. disparity quantisation: d = b fx / z rounded to 1/8 pixel (the Kinect's sub-pixel step, with
   the sensor's native 640x480 focal), so the depth step grows as z^2 / (8 b fx);
3. holes: projector shadows (a point is dropped when a nearer surface within its disparity
   difference blocks the projector, b metres to the side), random drop-outs at depth edges, on dark
   albedo and on grazing surfaces, sparse random drop-outs, and the range limits.
Colour (``ColourModel``): a global exposure gain that drifts over time (optional), Gaussian read
noise, optional motion blur along the per-pixel image motion during the exposure.

The same per-frame random stream is used for the normal and the actor-free frame, so their noise
agrees pixel for pixel wherever their noise-free inputs agree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import cv2
import numpy as np


@dataclass
class DepthModel:
    """Kinect-v1-like depth: ``fx`` is the output image's focal (projector-shadow widths in
    pixels); ``native_fx`` the sensor's own 640x480 focal, which sets the disparity quantisation
    so that depth steps do not depend on the rendered size (None: ``fx``)."""

    fx: float
    native_fx: Optional[float] = None
    depth_min: float = 0.4
    depth_max: float = 5.0
    sigma0: float = 0.0012
    sigma2: float = 0.0019
    baseline_m: float = 0.075
    subpixel: float = 8.0
    projector_shadow: bool = True
    edge_relative: float = 0.04
    edge_hole_prob: float = 0.5
    dark_albedo: float = 0.03
    dark_hole_prob: float = 0.7
    grazing_cos: float = 0.15
    grazing_hole_prob: float = 0.8
    dropout_prob: float = 0.002
    enabled: bool = True

    def sigma(self, z: np.ndarray) -> np.ndarray:
        """Axial noise standard deviation (metres) at depth z."""
        return self.sigma0 + self.sigma2 * (z - 0.4) ** 2

    def quantisation_step(self, z: np.ndarray) -> np.ndarray:
        """Depth step (metres) of the disparity quantisation at depth z."""
        return z * z / (self.subpixel * self.baseline_m * self._quant_fx)

    @property
    def _quant_fx(self) -> float:
        return self.native_fx if self.native_fx is not None else self.fx

    def quantise(self, z: np.ndarray) -> np.ndarray:
        bf = self.baseline_m * self._quant_fx
        with np.errstate(divide="ignore", invalid="ignore"):
            disparity = np.round(bf / z * self.subpixel) / self.subpixel
            out = np.where(disparity > 0, bf / disparity, 0.0)
        return out

    def shadow_mask(self, z: np.ndarray) -> np.ndarray:
        """Pixels the projector cannot light: a nearer surface to their right blocks it.

        Pixel u is shadowed when some v > u on its row has D(v) - D(u) >= v - u (disparity D in
        pixels), i.e. when max_{v > u} (D(v) - v) >= D(u) - u: one running maximum per row.
        """
        bf = self.baseline_m * self.fx
        finite = np.isfinite(z) & (z > 0)
        disparity = np.where(finite, bf / np.where(finite, z, 1.0), 0.0)
        f = disparity - np.arange(z.shape[1])[None, :]
        suffix_max = np.maximum.accumulate(f[:, ::-1], axis=1)[:, ::-1]
        beyond = np.full(z.shape, -np.inf)
        beyond[:, :-1] = suffix_max[:, 1:]
        return beyond >= f

    def draw(self, shape, rng: np.random.Generator) -> dict:
        """The per-frame random fields (drawn up front: the stream is content-independent)."""
        return {
            "gauss": rng.standard_normal(shape, dtype=np.float32),
            "edge": rng.random(shape, dtype=np.float32),
            "dark": rng.random(shape, dtype=np.float32),
            "graze": rng.random(shape, dtype=np.float32),
            "drop": rng.random(shape, dtype=np.float32),
        }

    def apply(
        self, z: np.ndarray, cos_incidence: np.ndarray, albedo_lum: np.ndarray,
        rng, noise: Optional[dict] = None,
    ) -> np.ndarray:
        """Measured depth (float32 metres, 0 = missing) from the noise-free z-depth ``z``.

        ``rng`` is a ``numpy.random.Generator`` (or None when ``noise`` from ``draw`` is given,
        which lets two renders of one frame share their noise).
        """
        noise = noise if noise is not None else self.draw(z.shape, rng)
        finite = np.isfinite(z)
        zf = np.where(finite, z, 0.0)
        valid = finite & (zf >= self.depth_min) & (zf <= self.depth_max)
        if not self.enabled:
            return np.where(valid, zf, 0.0).astype(np.float32)
        noisy = zf + self.sigma(zf) * noise["gauss"]
        out = self.quantise(np.maximum(noisy, 1e-3))
        holes = noise["drop"] < self.dropout_prob
        if self.projector_shadow:
            holes |= self.shadow_mask(np.where(finite, z, np.inf))
        big = np.where(finite, zf, 1e3).astype(np.float32)
        jump = np.zeros(z.shape, np.float32)
        dx = np.abs(big[:, 1:] - big[:, :-1])
        dy = np.abs(big[1:] - big[:-1])
        jump[:, 1:] = dx
        jump[:, :-1] = np.maximum(jump[:, :-1], dx)
        jump[1:] = np.maximum(jump[1:], dy)
        jump[:-1] = np.maximum(jump[:-1], dy)
        edges = (jump > self.edge_relative * big).astype(np.uint8)
        edges = cv2.dilate(edges, np.ones((3, 3), np.uint8)).astype(bool)
        holes |= edges & (noise["edge"] < self.edge_hole_prob)
        holes |= (albedo_lum < self.dark_albedo) & (noise["dark"] < self.dark_hole_prob)
        holes |= (np.abs(cos_incidence) < self.grazing_cos) & (
            noise["graze"] < self.grazing_hole_prob)
        return np.where(valid & ~holes, out, 0.0).astype(np.float32)


@dataclass
class ColourModel:
    noise_sigma: float = 2.0  # grey levels
    exposure_changes: bool = False
    exposure_amplitude: float = 0.25
    exposure_period_s: float = 7.0
    exposure_phase: float = 0.0

    def gain(self, t: float) -> float:
        """Global exposure gain at time t (1 when exposure changes are off)."""
        if not self.exposure_changes:
            return 1.0
        w = 2 * np.pi / self.exposure_period_s
        return float(1.0 + self.exposure_amplitude * (0.7 * np.sin(w * t + self.exposure_phase)
                                                      + 0.3 * np.sin(2.3 * w * t)))

    def apply(self, rgb: np.ndarray, t: float, rng, noise: Optional[np.ndarray] = None
              ) -> np.ndarray:
        """uint8 RGB from colour in [0, 1]; ``noise`` (from ``draw``) replaces drawing from rng."""
        noise = noise if noise is not None else self.draw(rgb.shape, rng)
        out = rgb.astype(np.float32) * np.float32(255.0 * self.gain(t))
        out += np.float32(self.noise_sigma) * noise
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)

    def draw(self, shape, rng: np.random.Generator) -> np.ndarray:
        return rng.standard_normal(shape, dtype=np.float32)


def motion_blur(rgb: np.ndarray, du: np.ndarray, dv: np.ndarray, taps: int) -> np.ndarray:
    """Average ``rgb`` along each pixel's image motion (du, dv) during the exposure (``taps``).

    (du, dv) is where the surface seen at the pixel was at the start of the exposure, relative to
    the pixel; sampling the sharp image along that segment approximates the sensor's integration.
    """
    h, w = rgb.shape[:2]
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    acc = np.zeros(rgb.shape, np.float32)
    for k in range(taps):
        frac = k / max(taps - 1, 1)
        acc += cv2.remap(rgb.astype(np.float32), u + frac * du.astype(np.float32),
                         v + frac * dv.astype(np.float32), cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    return acc / taps
