"""``generate``: write a synthetic dynamic RGB-D sequence in the SPEC's TUM-layout format.

Output folder (SPEC, File formats): ``rgb/`` ``depth/`` (uint16, factor ``depth_scale``),
``depth_clean/`` (the same frames' noise-free ray-cast z-depth, actors included, before the sensor
model: no noise, quantisation, holes or range limits; 0 only where no surface is hit or beyond
the uint16 range, 13.1 m at factor 5000),
``rgb.txt`` ``depth.txt`` ``groundtruth.txt`` (scene frame, ``t tx ty tz qx qy qz qw``),
``intrinsics.yaml``, ``masks/<stem>.png`` (uint16 instance ids) + ``masks/classes.json`` (COCO id,
-1 for the balloon and the carried box), ``dynamic/<stem>.png`` (uint8 255 where the visible surface
moves faster than 1 cm/s), ``static/rgb`` + ``static/depth`` (the same frames without actors,
through the same sensor model and random stream) + ``static/depth_clean`` (their noise-free
depth, as ``depth_clean/``), ``static_cloud.ply`` (x y z float32: the static
surfaces sampled on a <= 1 cm grid, kept where some frame sees them) and ``synth.json`` (preset,
seed, trajectory source, scene_from_input transform, room layout, actors and their scripts).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from dags_slam.datasets import write_trajectory
from dags_slam.errors import DatasetError
from dags_slam.synth.config import TUM_SEQUENCES, SynthConfig, preset_config
from dags_slam.synth.raycast import Box, Camera, Card, Ellipsoid, RoomBox, world_dirs
from dags_slam.synth.scene import (
    FrameRender,
    SyntheticScene,
    build_actors,
    build_layout,
    hang_posters,
    load_cutouts,
)
from dags_slam.synth.sensor import ColourModel, DepthModel, motion_blur
from dags_slam.synth.trajectory import (
    procedural_trajectory,
    read_tum_trajectory,
    resample,
    scene_from_input,
)

GENERATOR_VERSION = 2  # 2: depth_clean/ and static/depth_clean/ added


def tum_gt_dirs() -> list[Path]:
    """Where real TUM ground-truth files are looked for, in order."""
    dirs = []
    env = os.environ.get("DAGS_TUM_GT")
    if env:
        dirs.append(Path(env))
    shared = os.environ.get("DAGS_SHARED")
    if shared:
        dirs.append(Path(shared) / "data" / "tum_gt")
    dirs.append(Path.cwd().parent / "shared" / "data" / "tum_gt")
    dirs.append(Path.cwd() / "shared" / "data" / "tum_gt")
    repo = Path(__file__).resolve().parents[3]
    dirs.append(repo.parent / "shared" / "data" / "tum_gt")
    return dirs


def default_people_dir() -> Optional[Path]:
    """``$DAGS_SHARED/data/images/people`` or ``../shared/data/images/people`` where present."""
    bases = [Path(os.environ["DAGS_SHARED"])] if os.environ.get("DAGS_SHARED") else []
    bases += [Path.cwd().parent / "shared", Path(__file__).resolve().parents[4] / "shared"]
    for base in bases:
        candidate = base / "data" / "images" / "people"
        if candidate.is_dir():
            return candidate
    return None


def find_tum_trajectory(name: str) -> Optional[Path]:
    fname = f"rgbd_dataset_freiburg3_{name}-groundtruth.txt"
    for d in tum_gt_dirs():
        if (d / fname).is_file():
            return d / fname
    return None


def scaled_intrinsics(cfg: SynthConfig, width: int, height: int) -> Camera:
    """TUM fr3 intrinsics for a ``width`` x ``height`` image (pixel centres at integers).

    The focal lengths scale with the width (pixels stay as square as TUM's); the principal
    point keeps its relative position, so another aspect ratio crops or extends the view
    vertically instead of stretching it.
    """
    s = width / 640.0
    return Camera(
        cfg.fx * s,
        cfg.fy * s,
        (cfg.cx + 0.5) * s - 0.5,
        (cfg.cy + 0.5) * height / 480.0 - 0.5,
        width,
        height,
    )


def load_trajectory(cfg: SynthConfig, trajectory: Optional[Path], seed: int):
    """(stamps, world_from_camera, source description)."""
    if trajectory is not None:
        stamps, poses = read_tum_trajectory(Path(trajectory))
        return stamps, poses, {"source": "file", "path": str(Path(trajectory).resolve())}
    if cfg.trajectory in TUM_SEQUENCES:
        found = find_tum_trajectory(cfg.trajectory)
        if found is not None:
            stamps, poses = read_tum_trajectory(found)
            return (
                stamps,
                poses,
                {
                    "source": "file",
                    "path": str(found.resolve()),
                    "tum_sequence": f"freiburg3_{cfg.trajectory}",
                },
            )
        stamps, poses = procedural_trajectory(cfg.trajectory, seed)
        print(
            f"dags-slam synth: real TUM trajectory for {cfg.trajectory!r} not found "
            "(set DAGS_TUM_GT or pass --trajectory); using a procedural one that mimics it",
            file=sys.stderr,
        )
        return (
            stamps,
            poses,
            {
                "source": "procedural",
                "mimics": f"freiburg3_{cfg.trajectory}",
                "note": "real TUM file not found (set DAGS_TUM_GT or pass --trajectory)",
            },
        )
    raise DatasetError(f"no trajectory named {cfg.trajectory!r}; pass trajectory=FILE")


def _window(stamps: np.ndarray, start: float, frames: Optional[int], fps: float, path: str):
    if not np.isfinite(start) or start < 0:
        raise DatasetError(f"start must be >= 0 seconds, got {start}")
    t0 = stamps[0] + start
    span = stamps[-1] - t0
    if span < 0:
        raise DatasetError(
            f"{path}: start {start:.2f} s is past the trajectory's end "
            f"({stamps[-1] - stamps[0]:.2f} s long)"
        )
    available = int(np.floor(span * fps + 1e-6)) + 1
    if frames is None:
        frames = available
    if frames < 1:
        raise DatasetError(f"frames must be >= 1, got {frames}")
    if frames > available:
        raise DatasetError(
            f"{path}: {frames} frames at {fps:g} Hz from {start:.2f} s need "
            f"{(frames - 1) / fps:.2f} s, the trajectory has {span:.2f} s left"
        )
    ts = np.round(t0 + np.arange(frames) / fps, 6)
    return np.minimum(ts, stamps[-1])


def write_ply_points(path: Path, points: np.ndarray) -> None:
    """Binary little-endian PLY with float32 x y z (written by the Rust core, dags_slam.io)."""
    from dags_slam.io import write_point_cloud

    write_point_cloud(path, points)


def sample_static_surfaces(primitives, spacing: float) -> np.ndarray:
    """Points on every static surface on a grid with at most ``spacing`` between neighbours."""
    chunks = []

    def grid(a_len, b_len):
        na = int(np.ceil(a_len / spacing)) + 1
        nb = int(np.ceil(b_len / spacing)) + 1
        a, b = np.meshgrid(np.linspace(0, a_len, na), np.linspace(0, b_len, nb), indexing="ij")
        return a.ravel(), b.ravel()

    for prim in primitives:
        if isinstance(prim, RoomBox):
            lo, hi = prim.lo, prim.hi
            size = hi - lo
            for axis in range(3):
                u_ax, v_ax = [a for a in range(3) if a != axis]
                a, b = grid(size[u_ax], size[v_ax])
                for value in (lo[axis], hi[axis]):
                    pts = np.empty((len(a), 3))
                    pts[:, axis] = value
                    pts[:, u_ax] = lo[u_ax] + a
                    pts[:, v_ax] = lo[v_ax] + b
                    chunks.append(pts)
        elif isinstance(prim, Box):
            size = 2 * prim.half
            for axis in range(3):
                u_ax, v_ax = [a for a in range(3) if a != axis]
                a, b = grid(size[u_ax], size[v_ax])
                for sign in (-1, 1):
                    local = np.empty((len(a), 3))
                    local[:, axis] = sign * prim.half[axis]
                    local[:, u_ax] = a - prim.half[u_ax]
                    local[:, v_ax] = b - prim.half[v_ax]
                    chunks.append(prim.world_from_local(local))
        elif isinstance(prim, Ellipsoid):
            r = float(prim.radii.max())
            n_lat = int(np.ceil(np.pi * r / spacing)) + 1
            lat = np.linspace(-np.pi / 2, np.pi / 2, n_lat)
            for la in lat:
                n_lon = max(int(np.ceil(2 * np.pi * r * np.cos(la) / spacing)), 1)
                lon = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
                unit = np.stack(
                    [
                        np.cos(la) * np.cos(lon),
                        np.cos(la) * np.sin(lon),
                        np.full_like(lon, np.sin(la)),
                    ],
                    axis=1,
                )
                chunks.append(prim.world_from_local(unit))
        elif isinstance(prim, Card):
            a, b = grid(prim.size[0], prim.size[1])
            row, col = prim._texel(a / prim.size[0], b / prim.size[1])
            keep = prim.opaque[row, col]
            local = np.stack([a[keep] / prim.size[0], b[keep] / prim.size[1],
                              np.zeros(int(keep.sum()))], axis=1)
            chunks.append(prim.world_from_local(local))
    return np.concatenate(chunks) if chunks else np.zeros((0, 3))


_VOXEL_BITS = 21


def voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """int64 keys of the ``voxel``-sized cells holding ``points`` (coordinates within +-20 km)."""
    cells = np.floor(points / voxel).astype(np.int64) + (1 << (_VOXEL_BITS - 1))
    return (cells[:, 0] << (2 * _VOXEL_BITS)) | (cells[:, 1] << _VOXEL_BITS) | cells[:, 2]


def seen_voxels(camera: Camera, poses, depths, depth_min, depth_max, voxel) -> np.ndarray:
    """Sorted unique keys of the voxels holding a surface point seen (noise-free) in some view."""
    from dags_slam.synth.raycast import world_dirs

    keys = []
    for pose, depth in zip(poses, depths):
        valid = np.isfinite(depth) & (depth >= depth_min) & (depth <= depth_max)
        d = world_dirs(camera, pose)
        z = depth[valid]
        pts = np.stack([pose[i, 3] + d[i][valid] * z for i in range(3)], axis=1)
        keys.append(np.unique(voxel_keys(pts, voxel)))
    return np.unique(np.concatenate(keys)) if keys else np.zeros(0, np.int64)


def visible_points(
    points, camera: Camera, poses, depths, depth_min, depth_max, voxel: float = 0.02
) -> np.ndarray:
    """Mask of surface ``points`` inside a ``voxel`` cell that some view sees (noise-free depth).

    Back-projecting each view's depth costs one pass over its pixels instead of projecting every
    surface sample into every view; the voxel (2 cm, twice the sample spacing) absorbs the pixel
    footprint, so a visible surface is kept whole and a hidden one (behind furniture, outside all
    views, beyond the range limit) is dropped up to a 2 cm margin.
    """
    seen = seen_voxels(camera, poses, depths, depth_min, depth_max, voxel)
    return np.isin(voxel_keys(points, voxel), seen, assume_unique=False)


def camera_motion_flow(
    camera: Camera,
    points: np.ndarray,
    velocity: np.ndarray,
    pose_before: np.ndarray,
    exposure: float,
):
    """Pixel offsets to where each seen surface point was at the start of the exposure."""
    h, w = camera.height, camera.width
    moved = points.reshape(-1, 3) - velocity.reshape(-1, 3) * exposure
    cam_from_world = np.linalg.inv(pose_before)
    pc = moved @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
    z = np.maximum(pc[:, 2], 1e-3)
    u = camera.fx * pc[:, 0] / z + camera.cx
    v = camera.fy * pc[:, 1] / z + camera.cy
    vv, uu = np.mgrid[0:h, 0:w]
    return (u.reshape(h, w) - uu), (v.reshape(h, w) - vv)


@dataclass
class SensorFrame:
    """One frame after the sensor model: what ``generate`` writes."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, 0 = missing
    static_rgb: np.ndarray
    static_depth: np.ndarray
    instance: np.ndarray  # (H, W) uint16
    dynamic: np.ndarray  # (H, W) uint8, 255 = moving surface
    depth_clean: Optional[np.ndarray] = None  # (H, W) float32 noise-free z-depth, 0 = no hit
    static_depth_clean: Optional[np.ndarray] = None  # the same without actors


class SynthSequence:
    """A prepared synthetic sequence: camera, scene-frame poses, scene and sensor models.

    ``render(i)`` is the noise-free ray-cast of frame i (``FrameRender``); ``sensor(i)`` applies
    the depth and colour models (deterministic for the seed and i).
    """

    def __init__(
        self,
        preset: str,
        cfg: SynthConfig,
        seed: int,
        camera: Camera,
        stamps_in,
        poses_in,
        ts,
        source: dict,
        people_dir: Optional[Path],
    ):
        self.preset, self.cfg, self.seed, self.camera = preset, cfg, int(seed), camera
        self.timestamps = ts
        self.source = source
        poses_window = resample(stamps_in, poses_in, ts)
        self.scene_from_input = scene_from_input(poses_window, cfg.camera_height)
        self.poses = self.scene_from_input @ poses_window
        self.times = ts - ts[0]
        self.layout = build_layout(self.poses[:, :3, 3], np.random.default_rng([seed, 1]))
        tau, poses = self.times, self.poses

        def cam_position(times):
            return np.stack([np.interp(times, tau, poses[:, i, 3]) for i in range(3)], axis=1)

        def cam_forward(times):
            return np.stack([np.interp(times, tau, poses[:, i, 2]) for i in range(3)], axis=1)

        if (cfg.cutouts or cfg.posters) and people_dir is None:
            people_dir = default_people_dir()
        if cfg.posters:
            hang_posters(self.layout, load_cutouts(people_dir, "posters"))
        self.actors = build_actors(
            cfg,
            self.layout,
            np.random.default_rng([seed, 2]),
            0.0,
            float(tau[-1]),
            cam_position,
            cam_forward,
            people_dir,
        )
        self.scene = SyntheticScene(
            camera,
            self.layout.primitives,
            self.actors,
            self.layout.light,
            cfg.ambient,
            cfg.diffuse,
            cfg.velocity_dt,
        )
        # SynthConfig carries every DepthModel field under the same name but these three.
        passed = {f.name for f in dataclasses.fields(DepthModel)} - {"fx", "native_fx", "enabled"}
        self.depth_model = DepthModel(
            fx=camera.fx,
            native_fx=cfg.fx,
            enabled=cfg.depth_noise,
            **{name: getattr(cfg, name) for name in passed},
        )
        self.colour_model = ColourModel(
            noise_sigma=cfg.rgb_noise_sigma,
            exposure_changes=cfg.exposure_changes,
            exposure_amplitude=cfg.exposure_amplitude,
            exposure_period_s=cfg.exposure_period_s,
            exposure_phase=float(np.random.default_rng([seed, 3]).uniform(0, 2 * np.pi)),
        )
        self.poses_before = None
        if cfg.motion_blur:
            before_ts = np.maximum(ts - cfg.exposure_time_s, stamps_in[0])
            self.poses_before = self.scene_from_input @ resample(stamps_in, poses_in, before_ts)

    def __len__(self) -> int:
        return len(self.timestamps)

    def render(self, i: int, with_actors: bool = True) -> FrameRender:
        pose, t = self.poses[i], float(self.times[i])
        fr = self.scene.render(pose, t, with_actors)
        n = self.cfg.pixel_samples
        if n <= 1:
            return fr
        # Box filter over the pixel: an n x n grid of sub-pixel rays, each through a camera whose
        # principal point is shifted so that pixel u casts the ray of u + offset.
        rgb = np.zeros_like(fr.rgb)
        static_rgb = np.zeros_like(fr.static_rgb)
        cam = self.camera
        for oy in (np.arange(n) + 0.5) / n - 0.5:
            for ox in (np.arange(n) + 0.5) / n - 0.5:
                shifted = dataclasses.replace(cam, cx=cam.cx - ox, cy=cam.cy - oy)
                sub = self.scene.render(pose, t, with_actors, camera=shifted)
                rgb += sub.rgb
                static_rgb += sub.static_rgb
        return dataclasses.replace(fr, rgb=rgb / n**2, static_rgb=static_rgb / n**2)

    def sensor(self, i: int, fr: Optional[FrameRender] = None) -> SensorFrame:
        cfg, seed = self.cfg, self.seed
        fr = fr if fr is not None else self.render(i)
        # One noise draw per frame, shared by the normal and the actor-free frame.
        depth_noise = self.depth_model.draw(fr.depth.shape, np.random.default_rng([seed, i, 99]))
        depth = self.depth_model.apply(
            fr.depth, fr.cos_incidence, fr.albedo_lum, None, depth_noise
        )
        static_depth = self.depth_model.apply(
            fr.static_depth, fr.static_cos, fr.static_albedo_lum, None, depth_noise
        )
        rgb_lin, static_lin = fr.rgb, fr.static_rgb
        if self.poses_before is not None:
            du, dv = camera_motion_flow(
                self.camera, fr.points, fr.velocity, self.poses_before[i], cfg.exposure_time_s
            )
            rgb_lin = motion_blur(rgb_lin, du, dv, cfg.blur_taps)
            d = world_dirs(self.camera, self.poses[i])
            z = np.where(np.isfinite(fr.static_depth), fr.static_depth, 0.0)
            points_s = np.stack([self.poses[i][k, 3] + d[k] * z for k in range(3)], axis=-1)
            du, dv = camera_motion_flow(
                self.camera,
                points_s,
                np.zeros_like(points_s),
                self.poses_before[i],
                cfg.exposure_time_s,
            )
            static_lin = motion_blur(static_lin, du, dv, cfg.blur_taps)
        t = float(self.times[i])
        colour_noise = self.colour_model.draw(fr.rgb.shape, np.random.default_rng([seed, i, 98]))
        rgb = self.colour_model.apply(rgb_lin, t, None, colour_noise)
        static_rgb = self.colour_model.apply(static_lin, t, None, colour_noise)
        dynamic = ((fr.instance > 0) & (fr.speed > cfg.dynamic_speed)).astype(np.uint8) * 255
        return SensorFrame(
            rgb,
            depth,
            static_rgb,
            static_depth,
            fr.instance.astype(np.uint16),
            dynamic,
            clean_depth(fr.depth, cfg.depth_scale),
            clean_depth(fr.static_depth, cfg.depth_scale),
        )


def clean_depth(z: np.ndarray, scale: float) -> np.ndarray:
    """Noise-free z-depth as written to ``depth_clean/``: float32 metres, 0 where nothing is hit
    (or deeper than a uint16 PNG at factor ``scale`` holds). No range limits, no holes."""
    keep = np.isfinite(z) & (z > 0) & (z <= 65535.0 / scale)
    return np.where(keep, z, 0.0).astype(np.float32)


def prepare(
    preset: str,
    frames: Optional[int] = None,
    size: tuple[int, int] = (640, 480),
    seed: int = 0,
    trajectory: Optional[Path] = None,
    start: float = 0.0,
    people_dir: Optional[Path] = None,
    **overrides,
) -> SynthSequence:
    """Set a sequence up without writing anything (``generate`` renders and writes it)."""
    cfg = preset_config(preset, overrides)
    width, height = int(size[0]), int(size[1])
    if width < 8 or height < 8 or width > 4096 or height > 4096:
        raise DatasetError(f"size must be between 8x8 and 4096x4096, got {width}x{height}")
    stamps, poses_in, source = load_trajectory(cfg, trajectory, seed)
    ts = _window(stamps, float(start), frames, cfg.fps, source.get("path", "trajectory"))
    source.update(start_s=float(start), first_timestamp=float(ts[0]))
    camera = scaled_intrinsics(cfg, width, height)
    return SynthSequence(preset, cfg, seed, camera, stamps, poses_in, ts, source, people_dir)


def generate(
    preset: str,
    out: Path,
    frames: Optional[int] = None,
    size: tuple[int, int] = (640, 480),
    seed: int = 0,
    trajectory: Optional[Path] = None,
    start: float = 0.0,
    people_dir: Optional[Path] = None,
    progress: bool = False,
    **overrides,
) -> Path:
    """Render preset ``preset`` into folder ``out`` and return it (see module docstring).

    ``size`` is (width, height); ``frames`` None renders the whole trajectory from ``start``
    (seconds after its first pose) at ``fps`` (30 Hz). ``overrides`` are ``SynthConfig`` fields.
    """
    t_wall = time.perf_counter()
    seq = prepare(preset, frames, size, seed, trajectory, start, people_dir, **overrides)
    cfg, camera, ts, poses = seq.cfg, seq.camera, seq.timestamps, seq.poses
    width, height = camera.width, camera.height
    out = _prepare_output(Path(out))
    png = [cv2.IMWRITE_PNG_COMPRESSION, int(cfg.png_compression)]
    view_every = max(1, int(np.ceil(len(ts) / max(cfg.cloud_views, 1))))
    cloud_poses, cloud_depths = [], []
    stems = [f"{t:.6f}" for t in ts]
    dynamic_share, hole_share, seen_instances = [], [], set()
    t_render = 0.0
    iterator = range(len(ts))
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc=f"synth {preset}", unit="frame")
    # PNG encoding releases the GIL: two writer threads overlap it with the next frame's render.
    writer = ThreadPoolExecutor(max_workers=2)
    pending: list = []
    try:
        for i in iterator:
            t0 = time.perf_counter()
            fr = seq.render(i)
            frame = seq.sensor(i, fr)
            t_render += time.perf_counter() - t0
            stem = stems[i]
            scale = cfg.depth_scale
            jobs = [
                (out / "rgb" / f"{stem}.png", frame.rgb[..., ::-1]),
                (out / "depth" / f"{stem}.png", _depth_png(frame.depth, scale)),
                (out / "depth_clean" / f"{stem}.png", _depth_png(frame.depth_clean, scale)),
                (out / "static" / "rgb" / f"{stem}.png", frame.static_rgb[..., ::-1]),
                (out / "static" / "depth" / f"{stem}.png", _depth_png(frame.static_depth, scale)),
                (
                    out / "static" / "depth_clean" / f"{stem}.png",
                    _depth_png(frame.static_depth_clean, scale),
                ),
                (out / "masks" / f"{stem}.png", frame.instance),
                (out / "dynamic" / f"{stem}.png", frame.dynamic),
            ]
            pending.extend(writer.submit(_write_png, path, img, png) for path, img in jobs)
            while len(pending) > 32:  # about four frames in flight
                pending.pop(0).result()
            dynamic_share.append(float((frame.dynamic > 0).mean()))
            hole_share.append(float((frame.depth == 0).mean()))
            seen_instances.update(int(k) for k in np.unique(frame.instance) if k)
            if i % view_every == 0 or i == len(ts) - 1:
                cloud_poses.append(poses[i])
                cloud_depths.append(fr.static_depth.astype(np.float32))
    finally:
        for job in pending:
            job.result()
        writer.shutdown()
    _write_index(out / "rgb.txt", "color images", ts, stems, "rgb")
    _write_index(out / "depth.txt", "depth maps", ts, stems, "depth")
    write_trajectory(out / "groundtruth.txt", ts, poses)
    with (out / "intrinsics.yaml").open("w") as fh:
        fh.write(
            f"fx: {camera.fx:.6f}\nfy: {camera.fy:.6f}\ncx: {camera.cx:.6f}\n"
            f"cy: {camera.cy:.6f}\nwidth: {width}\nheight: {height}\n"
            f"depth_scale: {cfg.depth_scale:g}\n"
        )
    actors, layout = seq.actors, seq.layout
    classes = {str(k + 1): int(a.coco_class) for k, a in enumerate(actors.actors)}
    (out / "masks" / "classes.json").write_text(json.dumps(classes, indent=1) + "\n")

    t_cloud = time.perf_counter()
    surface = sample_static_surfaces(layout.primitives, cfg.cloud_spacing)
    keep = visible_points(surface, camera, cloud_poses, cloud_depths, cfg.depth_min, cfg.depth_max)
    write_ply_points(out / "static_cloud.ply", surface[keep])
    t_cloud = time.perf_counter() - t_cloud

    meta = {
        "generator": "dags-slam synth",
        "version": GENERATOR_VERSION,
        "preset": preset,
        "seed": int(seed),
        "created_by": "dags_slam.synth.generate",
        "size": [width, height],
        "frames": int(len(ts)),
        "fps": cfg.fps,
        "trajectory": seq.source,
        "scene_from_input": seq.scene_from_input.tolist(),
        "intrinsics": {
            "fx": camera.fx,
            "fy": camera.fy,
            "cx": camera.cx,
            "cy": camera.cy,
            "width": width,
            "height": height,
            "depth_scale": cfg.depth_scale,
        },
        "layout": layout.describe(),
        "actors": [{"instance_id": k + 1, **a.describe()} for k, a in enumerate(actors.actors)],
        "visible_instances": sorted(seen_instances),
        "config": {k: v for k, v in dataclasses.asdict(cfg).items() if k != "extra"},
        "stats": {
            "dynamic_pixel_share": float(np.mean(dynamic_share)),
            "depth_hole_share": float(np.mean(hole_share)),
            "static_cloud_points": int(keep.sum()),
            "render_s": round(t_render, 3),
            "static_cloud_s": round(t_cloud, 3),
            "total_s": round(time.perf_counter() - t_wall, 3),
        },
    }
    (out / "synth.json").write_text(json.dumps(meta, indent=1, default=_json_default) + "\n")
    return out


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    raise TypeError(type(obj))


_OUTPUT_DIRS = ("rgb", "depth", "depth_clean", "masks", "dynamic", "static")
_OUTPUT_FILES = ("rgb.txt", "depth.txt", "groundtruth.txt", "intrinsics.yaml", "static_cloud.ply",
                 "synth.json")


def _prepare_output(out: Path) -> Path:
    """Create ``out``; an earlier synth output there is replaced, any other content refused."""
    if out.exists() and not out.is_dir():
        raise DatasetError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not (out / "synth.json").is_file():
            raise DatasetError(
                f"{out}: folder is not empty and holds no synth.json; refusing to write a "
                "sequence into it (choose a new or empty folder)"
            )
        for name in _OUTPUT_DIRS:
            if (out / name).is_dir():
                shutil.rmtree(out / name)
        for name in _OUTPUT_FILES:
            (out / name).unlink(missing_ok=True)
    for sub in (
        "rgb", "depth", "depth_clean", "masks", "dynamic", "static/rgb", "static/depth",
        "static/depth_clean",
    ):
        (out / sub).mkdir(parents=True, exist_ok=True)
    return out


def _write_png(path: Path, image: np.ndarray, params) -> None:
    if not cv2.imwrite(str(path), np.ascontiguousarray(image), params):
        raise DatasetError(f"{path}: could not write PNG")


def _depth_png(depth: np.ndarray, scale: float) -> np.ndarray:
    return np.clip(np.round(depth * scale), 0, 65535).astype(np.uint16)


def _write_index(path: Path, what: str, ts, stems, folder: str) -> None:
    with path.open("w") as fh:
        fh.write(f"# {what}\n# file: 'dags-slam synth'\n# timestamp filename\n")
        for t, stem in zip(ts, stems):
            fh.write(f"{t:.6f} {folder}/{stem}.png\n")
