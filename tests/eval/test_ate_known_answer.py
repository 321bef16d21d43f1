"""Known-answer ATE: a real ground truth moved by a known SE(3) (or Sim(3)) plus Gaussian noise.

With est_i = R gt_i + t + n_i, the true inverse transform leaves residuals R^T n_i, so
ATE <= RMS(n) always; the optimal alignment additionally absorbs the noise's mean and, to first
order, its component along the 3 infinitesimal rotations of the centred trajectory. That residual
("realised noise RMS after alignment") is computed here by a linear least-squares projection, and
the exact optimum independently by nonlinear least squares (scipy) started at the true transform.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from dags_slam.datasets import read_trajectory
from dags_slam.eval import ate

SIGMA = 0.01  # m


@pytest.fixture(scope="module")
def groundtruth(shared):
    return read_trajectory(
        shared / "data" / "tum_gt" / "rgbd_dataset_freiburg3_walking_xyz-groundtruth.txt"
    )


def moved(poses, rotation, translation, scale=1.0):
    out = poses.copy()
    out[:, :3, :3] = rotation @ poses[:, :3, :3]
    out[:, :3, 3] = scale * poses[:, :3, 3] @ rotation.T + translation
    return out


def skew_stack(points):
    """(N, 3) → (3N, 3): rows of -[p]_x, the derivative of R p w.r.t. a small rotation vector."""
    x, y, z = points.T
    zero = np.zeros_like(x)
    blocks = np.stack(
        [np.stack([zero, z, -y], 1), np.stack([-z, zero, x], 1), np.stack([y, -x, zero], 1)], 1
    )
    return blocks.reshape(-1, 3)


def test_ate_equals_noise_rms_after_alignment(groundtruth):
    stamps, gt = groundtruth
    rng = np.random.default_rng(42)
    rotation = Rotation.from_euler("zyx", [40.0, -25.0, 10.0], degrees=True).as_matrix()
    translation = np.array([1.5, -0.7, 2.2])
    noise = rng.normal(0.0, SIGMA, size=(stamps.size, 3))
    est = moved(gt, rotation, translation)
    est[:, :3, 3] += noise
    result = ate(stamps, gt, stamps, est)
    assert result.pairs == stamps.size

    noise_rms = np.sqrt(np.mean(np.sum(noise**2, axis=1)))
    assert result.rmse <= noise_rms  # the true transform is one candidate alignment

    # First order: the alignment removes the noise (in the gt frame) mean and its projection on
    # infinitesimal rotations about the centroid of the trajectory.
    residual = noise @ rotation  # R^T n_i as rows
    residual = residual - residual.mean(axis=0)
    centred = gt[:, :3, 3] - gt[:, :3, 3].mean(axis=0)
    basis = skew_stack(centred)
    coeffs, *_ = np.linalg.lstsq(basis, residual.ravel(), rcond=None)
    after_alignment = residual.ravel() - basis @ coeffs
    predicted = np.sqrt(np.sum(after_alignment**2) / stamps.size)
    assert result.rmse == pytest.approx(predicted, rel=1e-4)
    assert result.rmse < noise_rms * (1 - 1e-5)  # alignment absorbed some noise, not none

    # Exact optimum by an independent method: nonlinear least squares over (rotvec, t).
    gt_xyz = gt[:, :3, 3]
    est_xyz = est[:, :3, 3]

    def residuals(params):
        rot = Rotation.from_rotvec(params[:3]).as_matrix()
        return (est_xyz @ rot.T + params[3:] - gt_xyz).ravel()

    start = np.concatenate(
        [Rotation.from_matrix(rotation.T).as_rotvec(), -rotation.T @ translation]
    )
    fit = least_squares(residuals, start, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    optimum = np.sqrt(np.sum(fit.fun**2) / stamps.size)
    assert result.rmse == pytest.approx(optimum, rel=1e-9)
    # The aligning transform is the inverse of the applied one up to the noise.
    assert np.allclose(result.gt_from_est[:3, :3], rotation.T, atol=2e-3)
    assert np.allclose(result.gt_from_est[:3, 3], -rotation.T @ translation, atol=1e-2)


def test_noise_free_motion_gives_zero_ate(groundtruth):
    stamps, gt = groundtruth
    rotation = Rotation.from_rotvec([0.3, -1.2, 2.0]).as_matrix()
    est = moved(gt, rotation, np.array([-3.0, 4.0, 0.5]))
    # A 1 ms offset (under half the smallest ground-truth spacing, 2.5 ms) keeps every pair.
    result = ate(stamps, gt, stamps + 0.001, est)
    assert result.pairs == stamps.size
    assert result.rmse < 1e-9 and result.max < 1e-9


@pytest.mark.parametrize("scale", [0.37, 2.5])
def test_sim3_recovers_known_scale(groundtruth, scale):
    stamps, gt = groundtruth
    rotation = Rotation.from_euler("xyz", [-70.0, 15.0, 120.0], degrees=True).as_matrix()
    translation = np.array([0.2, 0.3, -0.4])
    est = moved(gt, rotation, translation, scale)
    exact = ate(stamps, gt, stamps, est, sim3=True)
    assert exact.scale == pytest.approx(1.0 / scale, rel=1e-10)
    assert exact.rmse < 1e-9
    rigid = ate(stamps, gt, stamps, est)
    assert rigid.scale == 1.0 and rigid.rmse > 0.05  # SE(3) cannot absorb the scale

    rng = np.random.default_rng(7)
    noisy = est.copy()
    noisy[:, :3, 3] += rng.normal(0.0, SIGMA * scale, size=(stamps.size, 3))
    result = ate(stamps, gt, stamps, noisy, sim3=True)
    # Noise on the estimate biases the least-squares scale low by about var(noise) / var(est)
    # (0.3 % for this 1 cm noise on walking_xyz); check the exact optimum independently.
    assert result.scale == pytest.approx(1.0 / scale, rel=1e-2)
    gt_xyz, est_xyz = gt[:, :3, 3], noisy[:, :3, 3]

    def residuals(params):
        rot = Rotation.from_rotvec(params[:3]).as_matrix()
        return (params[6] * est_xyz @ rot.T + params[3:6] - gt_xyz).ravel()

    start = np.concatenate(
        [Rotation.from_matrix(rotation.T).as_rotvec(), -rotation.T @ translation / scale,
         [1.0 / scale]]
    )
    fit = least_squares(residuals, start, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert result.scale == pytest.approx(fit.x[6], rel=1e-8)
    assert result.rmse == pytest.approx(np.sqrt(np.sum(fit.fun**2) / stamps.size), rel=1e-8)
    noise = noisy[:, :3, 3] - est[:, :3, 3]
    assert result.rmse <= np.sqrt(np.mean(np.sum(noise**2, axis=1))) / scale
