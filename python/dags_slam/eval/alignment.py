"""Least-squares rigid / similarity alignment of point sets (Umeyama 1991; Horn 1987 without scale).

Finds ``scale, R, t`` minimising ``sum ||target_i - (scale R source_i + t)||^2`` with ``R`` a proper
rotation (the SVD reflection fix). Used by ATE (SPEC, Evaluation: SE(3) without scale, Sim(3) as
an option). Written in numpy here, independent of the Rust ``geometry::align::umeyama``, so the
evaluation does not depend on the compiled core and the two implementations check each other.
"""

from __future__ import annotations

from typing import Tuple

import numpy as np


def umeyama_alignment(
    source: np.ndarray, target: np.ndarray, with_scale: bool = False
) -> Tuple[float, np.ndarray, np.ndarray]:
    """Return ``(scale, R (3,3), t (3,))`` with ``target ≈ scale * R @ source + t``.

    ``source`` and ``target`` are (N, 3) with N ≥ 3; ``scale`` is 1 unless ``with_scale``.
    """
    src = np.asarray(source, dtype=np.float64)
    dst = np.asarray(target, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"expected two (N, 3) arrays, got {src.shape} and {dst.shape}")
    if src.shape[0] < 3:
        raise ValueError(f"alignment needs at least 3 point pairs, got {src.shape[0]}")
    if not (np.all(np.isfinite(src)) and np.all(np.isfinite(dst))):
        raise ValueError("alignment input contains NaN or infinite values")
    mean_src = src.mean(axis=0)
    mean_dst = dst.mean(axis=0)
    src_c = src - mean_src
    dst_c = dst - mean_dst
    covariance = dst_c.T @ src_c / src.shape[0]
    u, singular, vt = np.linalg.svd(covariance)
    sign = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0.0:
        sign[2] = -1.0
    rotation = u @ np.diag(sign) @ vt
    scale = 1.0
    if with_scale:
        variance_src = np.mean(np.sum(src_c**2, axis=1))
        if variance_src <= 0.0:
            raise ValueError("cannot estimate a scale: the source points coincide")
        scale = float(np.dot(singular, sign) / variance_src)
    translation = mean_dst - scale * rotation @ mean_src
    return scale, rotation, translation
