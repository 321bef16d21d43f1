"""Camera trajectories for the synthetic benchmark: TUM files, resampling, procedural motion.

- ``read_tum_trajectory`` reads a TUM ground-truth file (``t tx ty tz qx qy qz qw``).
- ``resample`` evaluates a trajectory at new timestamps: SLERP for rotations and linear
  interpolation for positions (scipy's ``Slerp``), as the issue asks (30 Hz).
- ``scene_from_input`` expresses a trajectory in the scene frame: z up (the mean of the cameras'
  "up" = -y axes), x along the mean horizontal viewing direction, origin under the mean camera
  position, floor at z = 0 with the mean camera ``camera_height`` above it.
- ``procedural_trajectory`` makes a hand-held motion that mimics a TUM fr3 walking sequence when
  the real file is not available (statistics documented in docs/synth.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from dags_slam.errors import DatasetError


def read_tum_trajectory(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(timestamps (N,), world_from_camera (N, 4, 4)) from a TUM trajectory file.

    Parsing is the datasets module's ``read_trajectory``; here the poses are also put in time
    order with repeated stamps dropped (SLERP needs strictly increasing times).
    """
    from dags_slam.datasets import read_trajectory

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: trajectory file not found")
    stamps, poses = read_trajectory(path)
    order = np.argsort(stamps, kind="stable")
    stamps, poses = stamps[order], poses[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0])
    stamps, poses = stamps[keep], poses[keep]
    if len(stamps) < 2:
        raise DatasetError(f"{path}: needs at least two poses with distinct timestamps")
    return stamps, poses


def resample(stamps: np.ndarray, poses: np.ndarray, new_stamps: np.ndarray) -> np.ndarray:
    """Poses at ``new_stamps`` (inside [stamps[0], stamps[-1]]): SLERP + linear translation."""
    new_stamps = np.asarray(new_stamps, dtype=np.float64)
    if new_stamps.min() < stamps[0] - 1e-9 or new_stamps.max() > stamps[-1] + 1e-9:
        raise DatasetError(
            f"requested times {new_stamps.min():.3f}..{new_stamps.max():.3f} leave the trajectory "
            f"span {stamps[0]:.3f}..{stamps[-1]:.3f}"
        )
    clipped = np.clip(new_stamps, stamps[0], stamps[-1])
    rotations = Slerp(stamps, Rotation.from_matrix(poses[:, :3, :3]))(clipped)
    out = np.tile(np.eye(4), (len(clipped), 1, 1))
    out[:, :3, :3] = rotations.as_matrix()
    for axis in range(3):
        out[:, axis, 3] = np.interp(clipped, stamps, poses[:, axis, 3])
    return out


def scene_from_input(poses: np.ndarray, camera_height: float = 1.35) -> np.ndarray:
    """4x4 transform taking the input trajectory's world frame to the scene frame."""
    up = -poses[:, :3, 1].mean(axis=0)
    if np.linalg.norm(up) < 1e-6:
        up = np.array([0.0, 0.0, 1.0])
    up /= np.linalg.norm(up)
    forward = poses[:, :3, 2].mean(axis=0)
    forward -= up * (forward @ up)
    if np.linalg.norm(forward) < 1e-6:
        forward = np.cross(up, [1.0, 0.0, 0.0])
        if np.linalg.norm(forward) < 1e-6:
            forward = np.cross(up, [0.0, 1.0, 0.0])
    forward /= np.linalg.norm(forward)
    left = np.cross(up, forward)
    rot = np.stack([forward, left, up])  # rows: scene axes in input coordinates
    centre = rot @ poses[:, :3, 3].mean(axis=0)
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = -centre + np.array([0.0, 0.0, camera_height])
    return out


# Motion statistics of the TUM fr3 walking sequences (from their ground truth):
# per-axis translation amplitude (m), rotation amplitude (deg, roll/pitch/yaw), dominant period (s).
_PROCEDURAL = {
    "walking_xyz": dict(trans=(0.35, 0.35, 0.2), rot=(3.0, 4.0, 5.0), period=6.0),
    "walking_static": dict(trans=(0.01, 0.01, 0.01), rot=(0.3, 0.3, 0.3), period=8.0),
    "walking_rpy": dict(trans=(0.05, 0.05, 0.05), rot=(15.0, 20.0, 25.0), period=5.0),
    "walking_halfsphere": dict(trans=(0.0, 0.0, 0.0), rot=(0.0, 0.0, 0.0), period=12.0),
}


def procedural_trajectory(
    kind: str, seed: int, duration: float = 40.0, rate: float = 100.0
) -> tuple[np.ndarray, np.ndarray]:
    """A hand-held motion mimicking TUM fr3 ``kind``, in a z-up frame (camera at ~1.4 m).

    Sums of a few incommensurate sinusoids per axis plus a small high-frequency hand jitter;
    ``walking_halfsphere`` moves on a 1 m half-sphere around a point 1.2 m ahead while looking at
    it. Deterministic for ``seed``.
    """
    if kind not in _PROCEDURAL:
        raise DatasetError(f"no procedural trajectory named {kind!r}")
    rng = np.random.default_rng([seed, 4242])
    stats = _PROCEDURAL[kind]
    t = np.arange(0.0, duration, 1.0 / rate)
    w0 = 2 * np.pi / stats["period"]

    def wave(amplitude):
        freqs = w0 * rng.uniform(0.6, 1.7, size=3)
        phases = rng.uniform(0, 2 * np.pi, size=3)
        weights = np.array([0.6, 0.3, 0.1])
        return amplitude * (weights[:, None] * np.sin(freqs[:, None] * t + phases[:, None])).sum(0)

    jitter = 0.002 * np.cumsum(rng.normal(size=(len(t), 3)), axis=0) / np.sqrt(rate)
    jitter -= np.linspace(jitter[0], jitter[-1], len(t))
    # Base orientation: looking along +y with z up (camera x = +x, y = -z, z = +y).
    base = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    poses = np.tile(np.eye(4), (len(t), 1, 1))
    if kind == "walking_halfsphere":
        target = np.array([0.0, 1.2, 1.0])
        azim = 0.9 * np.sin(w0 * t + rng.uniform(0, 6.3))
        elev = 0.35 + 0.25 * np.sin(0.7 * w0 * t + rng.uniform(0, 6.3))
        centre = target + np.stack(
            [np.sin(azim) * np.cos(elev), -np.cos(azim) * np.cos(elev), np.sin(elev)], axis=1
        )
        for i in range(len(t)):
            z = target - centre[i]
            z /= np.linalg.norm(z)
            x = np.cross(z, [0.0, 0.0, 1.0])
            x /= np.linalg.norm(x)
            y = np.cross(z, x)
            poses[i, :3, :3] = np.stack([x, y, z], axis=1)
        poses[:, :3, 3] = centre + jitter
    else:
        trans = stats["trans"]
        pos = np.stack([wave(trans[0]), wave(trans[1]), 1.4 + wave(trans[2])], axis=1) + jitter
        angles = np.stack([wave(np.deg2rad(a)) for a in stats["rot"]], axis=1)
        local = Rotation.from_euler("zxy", angles).as_matrix()
        poses[:, :3, :3] = base @ local
        poses[:, :3, 3] = pos
    return t, poses
