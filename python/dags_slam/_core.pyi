"""Type stubs of the compiled engine ``dags_slam._core``."""

import numpy as np
import numpy.typing as npt

__version__: str

def so3_exp(phi: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Rotation matrix (3, 3) exp(phi) of a rotation vector phi (3,), any finite phi.

    ValueError (naming ``phi``) on NaN/Inf or a wrong shape; TypeError on a non-float64 array.
    """

def so3_log(rotation: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Rotation vector (3,) log(R), with norm in [0, pi] (theta = pi included), of a rotation
    matrix (3, 3).

    ``rotation`` must be finite with max |R^T R - I| <= 1e-4 and |det R - 1| <= 1e-4
    (``dags_core::geometry::ROTATION_TOLERANCE``); otherwise ValueError naming ``rotation`` and
    the failed property (a reflection such as -I reports its determinant). No iterative fit.
    """

def se3_exp(xi: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Transform (4, 4) exp(xi) of a twist xi = (rho, phi) (6,), translation first.

    ValueError naming ``xi`` on NaN/Inf or when the translation overflows float64.
    """

def se3_log(transform: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Twist (6,) log(T), translation first, of a rigid transform (4, 4).

    ``transform`` is validated like ``so3_log``'s rotation, with last row [0, 0, 0, 1]; errors
    name ``transform``.
    """

def umeyama(
    src: npt.NDArray[np.float64], dst: npt.NDArray[np.float64], with_scale: bool = False
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float]:
    """Least-squares (R, t, s) with dst ~ s R src + t; src, dst are (N, 3), N >= 3.

    Raises ValueError on mismatched shapes, NaN/Inf, |coordinates| > 1e150, coincident or
    collinear points; TypeError on non-float64 arrays.
    """

def project_points(
    points_camera: npt.NDArray[np.float64], fx: float, fy: float, cx: float, cy: float
) -> npt.NDArray[np.float64]:
    """Pixels (N, 2) of camera-frame points (N, 3); NaN rows for points with z <= 0 or whose
    pixel position overflows float64. ValueError on NaN/Inf points or invalid intrinsics."""

def backproject_depth(
    depth: npt.NDArray[np.float32],
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    min_depth: float = 0.0,
    max_depth: float = ...,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]:
    """Camera-frame points (N, 3) and flat pixel indices (N,) of valid depths (H, W) in metres
    (0 or NaN = missing). ``min_depth`` must be finite and >= 0, ``max_depth`` >= min_depth."""

# --- COCO class table (dags_core::mp::classes; mu per class: MpConfig.class_prior) ------------

def coco_class_names() -> list[str]:
    """The 80 COCO class names in YOLO's 0-based index order (person = 0)."""

def coco_class_name(class_id: int) -> str | None:
    """Name of a 0-based COCO class id; None outside 0..80 (including -1)."""

def coco_class_id(name: str) -> int | None:
    """0-based COCO id of an exact (lower-case) class name; None for other names."""

def coco_motion_group(class_id: int) -> str | None:
    """Motion group of a COCO class id (person, animal, vehicle, hand_held, chair, furniture:
    the mu fields of MpConfig's ``semantic``); None outside 0..80."""

def coco_motion_groups() -> list[str]:
    """Every motion group name, in table order."""

# --- tracking ---------------------------------------------------------------------------------

class TrackingConfig:
    """Tracking front-end configuration with the defaults of ``configs/tracking.yaml`` (serde in
    the engine: unknown fields, wrong types and out-of-range values raise ValueError naming the
    file and the field; missing fields keep the defaults; YAML 1.2 numbers)."""

    def __init__(self) -> None: ...
    @staticmethod
    def from_yaml(path: str | os.PathLike[str]) -> TrackingConfig:
        """Reads and validates a YAML file (ValueError naming the file and the field)."""
    @staticmethod
    def from_yaml_str(text: str, origin: str = "<string>") -> TrackingConfig:
        """Parses YAML text (same rules as ``from_yaml``); ``origin`` names it in errors."""
    def to_yaml(self) -> str:
        """The whole configuration as YAML text."""
    def get(self, key: str) -> Any:
        """Value at a dotted path (``"pose.use_motion_prob"``); a section gives a dict."""
    def set(self, key: str, value: Any) -> None:
        """Sets and validates the value at a dotted path (KeyError unknown, ValueError invalid)."""
    def __getattr__(self, name: str) -> Any:
        """A top-level field or section (a dict copy): ``config.min_inliers``, ``config.pose``."""
    def __eq__(self, other: object) -> bool: ...

class MapConfig:
    """Map-model configuration (``configs/map.yaml``): ``feature_mp`` ('map' | 'prior' |
    'map_and_prior'), ``covisible_min_baseline_m`` (t* for e(p)), ``images`` (window,
    sampled_older, seed: which keyframes keep their images), ``seeding`` (Gaussians from
    keyframe depth), ``recovery`` (epipolar static recovery) and ``mp_update`` (false: SPEC's
    w/o backend)."""

    def __init__(self) -> None: ...
    @staticmethod
    def from_yaml(path: str | os.PathLike[str]) -> MapConfig: ...
    @staticmethod
    def from_yaml_str(text: str, origin: str = "<string>") -> MapConfig: ...
    def to_yaml(self) -> str: ...
    def get(self, key: str) -> object:
        """The value at a dotted path, e.g. ``"images.window"``."""
    def set(self, key: str, value: object) -> None:
        """Set and validate a dotted path (ValueError naming the field, KeyError if unknown)."""

class MappingConfig:
    """Mapping back-end configuration (``configs/mapping.yaml``): ``iterations`` per keyframe,
    ``downscale`` (mapping resolution), ``refine_poses``, ``reorder_every_keyframes``, ``seed``,
    ``backend`` ('cpu' | 'wgpu' | 'auto'), ``loss`` (pho, depth, mp, edge λs; mp_reliability
    'scale' | 'constant'; weighting 'mp' | 'none' | 'hard_mask'; depth_min_alpha,
    edge_huber_m, edge_depth 'transferred' | 'sensor_i', canny_low / canny_high), ``lr``
    (Adam rates per group and for poses, beta1, beta2, epsilon), ``window`` (newest,
    covisible, random) and ``densify`` (3DGS clone / split / prune thresholds)."""

    def __init__(self) -> None: ...
    @staticmethod
    def from_yaml(path: str | os.PathLike[str]) -> MappingConfig: ...
    @staticmethod
    def from_yaml_str(text: str, origin: str = "<string>") -> MappingConfig: ...
    def to_yaml(self) -> str: ...
    def get(self, key: str) -> object:
        """The value at a dotted path, e.g. ``"loss.weighting"``."""
    def set(self, key: str, value: object) -> None:
        """Set and validate a dotted path (ValueError naming the field, KeyError if unknown)."""

def mapping_loss(
    gaussians: dict[str, npt.NDArray[np.float32]],
    camera: dict[str, object],
    target_rgb: npt.NDArray[np.float32],
    target_depth: npt.NDArray[np.float32],
    weighting: str = "mp",
    instance_mask: npt.NDArray[np.bool_] | None = None,
    previous_means: npt.NDArray[np.float32] | None = None,
    edge_gray: npt.NDArray[np.uint8] | None = None,
    edge_depth: npt.NDArray[np.float32] | None = None,
    camera_j_from_i: npt.NDArray[np.float64] | None = None,
    edge_reference: str = "transferred",
    edge_normalisation: str = "pixels",
    lambdas: tuple[float, float, float, float] = (0.9, 0.1, 500.0, 300.0),
    huber_delta: float = 0.02,
    canny: tuple[float, float] = (50.0, 150.0),
    depth_min_alpha: float = 0.5,
) -> dict[str, float]:
    """L_G of one view as the mapping back-end computes it (SPEC, Mapping): renders
    ``gaussians`` at ``camera`` (the ``dags_slam.raster.render`` layouts) on the CPU and returns
    pho, depth, mp (needs ``previous_means``), edge (needs keyframe i's ``edge_gray``,
    ``edge_depth`` and ``camera_j_from_i``), total, depth_pixels, edge_samples, edge_points."""

class Keyframe:
    """A snapshot of one keyframe of the store."""

    id: int
    timestamp: float
    had_prior: bool
    @property
    def camera_from_world(self) -> npt.NDArray[np.float64]: ...
    @property
    def world_from_camera(self) -> npt.NDArray[np.float64]: ...
    @property
    def feature_uv(self) -> npt.NDArray[np.float32]:
        """(F, 2) keypoints, level-0 pixels."""
    @property
    def feature_point_ids(self) -> npt.NDArray[np.int64]:
        """(F,) map point per feature, -1 for none."""
    @property
    def has_images(self) -> bool: ...
    @property
    def rgb(self) -> npt.NDArray[np.uint8] | None:
        """(H, W, 3), None once the retention rule dropped it."""
    @property
    def gray(self) -> npt.NDArray[np.uint8] | None: ...
    @property
    def depth(self) -> npt.NDArray[np.float32] | None: ...

class MemoryReport:
    """Heap bytes the tracker's state holds, by component (vector capacities: what the
    allocator keeps, without its own overhead or anything on the Python side)."""

    keyframes: int
    keyframes_with_images: int
    features: int
    keyframe_bytes: int
    """Keyframe records and their features (features only for the relocalisation set)."""
    points: int
    point_bytes: int
    """Map points with their Gaussian links and patch references."""
    image_bytes: int
    """Keyframe images and instance priors (bounded by the retention rule)."""
    gaussians: int
    gaussian_bytes: int
    """Parameters, M state, Adam moments, densification statistics, origins."""
    mapping_target_keyframes: int
    mapping_target_bytes: int
    """Mapping's per-keyframe targets and edge samples."""
    total_bytes: int

class GaussianMapView:
    """A snapshot of the Gaussian map (numpy copies)."""

    def __len__(self) -> int: ...
    @property
    def means(self) -> npt.NDArray[np.float32]:
        """(N, 3) world means."""
    @property
    def log_scales(self) -> npt.NDArray[np.float32]: ...
    @property
    def quats(self) -> npt.NDArray[np.float32]:
        """(N, 4) (w, x, y, z)."""
    @property
    def opacity_logits(self) -> npt.NDArray[np.float32]: ...
    @property
    def sh(self) -> npt.NDArray[np.float32]:
        """(N, K, 3) SH coefficients."""
    @property
    def motion_prob(self) -> npt.NDArray[np.float32]:
        """(N,) M in [0, 1] (the one store of M)."""
    @property
    def dynamic(self) -> npt.NDArray[np.bool_]:
        """(N,) labels M > tau after the last MP update."""
    @property
    def uncertainty(self) -> npt.NDArray[np.float32]: ...
    @property
    def origin_keyframe(self) -> npt.NDArray[np.uint32]:
        """(N,) keyframe each Gaussian was created at."""
    @property
    def origin_pixel(self) -> npt.NDArray[np.uint16]:
        """(N, 2) pixel (u, v) it was seeded from."""

class Tracker:
    """Frame-to-map RGB-D tracker: ORB (8 levels, 1.2), guided matching under a constant-velocity
    prediction, MP-weighted Levenberg-Marquardt pose, keyframes, relocalisation. The world frame
    is the first camera. ``config`` is a :class:`TrackingConfig` (None = the defaults).

    The tracker works on a map model (keyframe store, sparse points, Gaussian map). Under
    ``map_config.feature_mp`` 'map' or 'map_and_prior' every keyframe runs the MP loop: render,
    MP update from the keyframe packet with ``mp_config``, Gaussians seeded from depth, feature
    links; correspondences then take their MP from M. ``'prior'`` (the default) keeps the
    prior-only tracker.
    """

    def __init__(
        self,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        config: TrackingConfig | None = None,
        map_config: MapConfig | None = None,
        mp_config: MpConfig | None = None,
        mapping_config: MappingConfig | None = None,
    ) -> None:
        """With ``mapping_config`` every keyframe runs the MP loop and then the mapping
        back-end (L_G iterations, pose refinement, densification, the Gaussian budget)."""
    @property
    def config(self) -> TrackingConfig:
        """The configuration in use (a copy)."""
    @property
    def mapping(self) -> bool:
        """Whether the mapping back-end runs."""
    @property
    def mapping_backend(self) -> str | None:
        """The rasteriser backend mapping runs on: "cpu" or "wgpu" (``mapping.backend: auto``
        resolved on this machine); None without mapping."""
    @property
    def tau(self) -> float:
        """τ of the MP engine's last update: the static map holds the Gaussians with M ≤ τ."""
    def render(
        self,
        camera_from_world: npt.NDArray[np.float64],
        static_only: bool = True,
        downscale: int = 1,
    ) -> dict[str, npt.NDArray[np.float32]]:
        """The map rendered at a pose with the tracker's intrinsics / ``downscale``: color
        (H, W, 3) in [0, 1], depth (H, W) expected depth (0 where alpha is 0), alpha (H, W).
        The static map only (M ≤ τ; all Gaussians under the hard-mask comparator) unless
        ``static_only`` is False."""
    def gaussians(self, static_only: bool = True) -> dict[str, npt.NDArray[np.float32]]:
        """The map's Gaussians in the layout ``dags_slam.raster.render`` and
        ``dags_slam.io.write_ply`` take."""
    def write_ply(self, path: str | os.PathLike[str], static_only: bool = True) -> int:
        """Write the (static) map as an INRIA 3DGS PLY + motion_prob; returns the count."""
    def refine_map(self, iterations: int | None = None) -> dict[str, Any]:
        """Closing refinement: ``iterations`` steps (default the mapping config's
        ``final_iterations``) cycling through every keyframe still holding images, Gaussians
        only; returns a mapping report. RuntimeError without a mapping back-end."""
    @property
    def map_config(self) -> MapConfig: ...
    def track(
        self,
        timestamp: float,
        rgb: npt.NDArray[np.uint8],
        depth: npt.NDArray[np.float32],
        motion_prior: npt.NDArray[np.float32] | None = None,
        instance_ids: npt.NDArray[np.uint16] | None = None,
        instances: dict[int, tuple[int, float]] | None = None,
        prior_refreshed: bool = True,
        camera_from_world: npt.NDArray[np.float64] | None = None,
    ) -> dict[str, object]:
        """Track one frame (rgb (H, W, 3), depth (H, W) metres, prior (H, W) in [0, 1];
        instance_ids (H, W) with instances {id: (COCO class, confidence)} for the MP engine).
        ``camera_from_world`` (4, 4) is a known pose: the front-end runs as usual, but this
        pose is reported and stored.

        Wrong dtypes raise TypeError naming the argument and the expected dtype (rgb uint8,
        depth and motion_prior float32); a negative depth or a prior outside [0, 1] raises
        ValueError naming it, its flat index and value.

        Returns timestamp, camera_from_world / world_from_camera (4, 4), state
        ('initialised' | 'tracking' | 'recovered' | 'relocalised' | 'lost'), is_keyframe,
        n_features, n_projected, n_matches, n_inliers, inlier_support (sum of 1 - MP over the
        inliers; below min_inliers the frame is lost), n_rejected_dynamic, tau,
        mean_verified_error_px, inconsistency (R_t), features_ms, matching_ms, pose_ms, total_ms,
        keypoints (N, 2) float32 level-0 (u, v) of the frame's ORB keypoints, correspondence_uv
        (M, 2) float32 image positions of the correspondences the pose came from (keypoints
        after sub-pixel alignment) and
        correspondence_inlier (M,) bool (both empty when lost). At keyframes also keyframe_id,
        covisible_keyframe (t*, None for the first), feature_errors (F,) float32 e(p) per
        keypoint (NaN without), and under the MP loop ``mp``: keyframe, tau,
        median_uncertainty, visible, observed, visible_dynamic, flip_ratio, gaussians_before,
        seeded, linked_points, unlinked_points, render_ms, mp_ms, seed_ms, link_ms,
        recovery_checked, recovery_passed, recovered, recovery_densified (static recovery); with
        mapping ``mapping``: keyframe, iterations, window, loss_pho, loss_depth, loss_mp,
        loss_edge, loss_total, edge_samples, gaussians, max_pose_update_m, ms,
        ms_per_iteration and (when it ran) densify {pruned, cloned, split, relocated}, or
        ``mapping_error``. Raises ValueError on wrong shapes, NaN depth or a prior outside [0, 1].
        """
    def set_motion_probabilities(
        self, ids: npt.NDArray[np.uint64], motion_prob: npt.NDArray[np.float64]
    ) -> int:
        """Set map points' prior-source MP by id; returns how many ids exist."""
    def map_points(
        self,
    ) -> tuple[npt.NDArray[np.uint64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(ids (N,), positions_world (N, 3), motion_prob (N,)) of the current map points; the
        MP is what tracking uses under the configured feature-MP source."""
    @property
    def keyframe_count(self) -> int: ...
    def keyframes(self) -> list[Keyframe]:
        """Snapshots of every keyframe (images only where the retention rule kept them)."""
    @property
    def keyframe_image_bytes(self) -> int:
        """Bytes held by keyframe images (bounded by the retention rule)."""
    @property
    def keyframes_with_images(self) -> int: ...
    def memory_report(self) -> MemoryReport:
        """Heap bytes held by keyframes, map points, images, Gaussians and mapping targets."""
    def gaussian_map(self) -> GaussianMapView:
        """A snapshot of the Gaussian map, M included."""
    def save_session(self, path: str | os.PathLike[str], extra: bytes | None = None) -> None:
        """Writes the whole state (tracker, map, MP, mapping; for a system run's tracker the
        scheduler and prior in force) with ``extra`` bytes beside it (``System.load``)."""
    def set_keyframe_pose(
        self, keyframe_id: int, camera_from_world: npt.NDArray[np.float64]
    ) -> int:
        """Write back a refined keyframe pose; the points it created move with it."""
    def reorder_gaussians(self) -> npt.NDArray[np.uint32]:
        """Morton-sort the Gaussians; returns old -> new indices (links are remapped)."""

def fundamental_from_pose(
    fx: float, fy: float, cx: float, cy: float, camera2_from_camera1: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """F = K^-T [t]x R K^-1 (3, 3) for (R, t) = camera2_from_camera1 (4, 4), validated like
    ``se3_log``'s transform (errors name ``camera2_from_camera1``)."""

def fundamental_ransac(
    uv1: npt.NDArray[np.float64],
    uv2: npt.NDArray[np.float64],
    threshold_px: float = 1.0,
    iterations: int = 200,
    seed: int = 0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]] | None:
    """RANSAC normalised 8-point F (unit norm) and inlier mask, or None with < 8 matches.

    ``iterations`` >= 1 and ``seed`` >= 0 (ValueError naming them otherwise).
    """

def epipolar_verify(
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    camera2_from_camera1: npt.NDArray[np.float64],
    gaussian_ids: npt.NDArray[np.uint64],
    uv1: npt.NDArray[np.float64],
    uv2: npt.NDArray[np.float64],
    depth1: npt.NDArray[np.float64] | None = None,
    threshold_px: float = 1.0,
    min_baseline_m: float = 0.01,
    fundamental: npt.NDArray[np.float64] | None = None,
) -> tuple[
    npt.NDArray[np.uint64],
    npt.NDArray[np.float64],
    npt.NDArray[np.uint64],
    npt.NDArray[np.bool_],
    str,
]:
    """Per-Gaussian epipolar verification (paper §C): median point-to-epipolar-line distance
    of each Gaussian's matches, static when below threshold_px; with a baseline under
    min_baseline_m the depth-transfer error (needs depth1 at uv1; NaN/0 = missing) is used.
    Returns (ids, median_px, n_matches, is_static, 'epipolar' | 'depth_transfer')."""

# --- mp (motion-probability engine and scheduler) ---

import os  # noqa: E402
from typing import Any, Callable  # noqa: E402

class MpConfig:
    """MP engine and scheduler configuration with SPEC's defaults (``configs/mp.yaml``)."""

    def __init__(self) -> None: ...
    @staticmethod
    def from_yaml(path: str | os.PathLike[str]) -> MpConfig:
        """Reads a YAML file; ValueError names bad fields, missing ones keep defaults."""
    @staticmethod
    def from_yaml_str(text: str, origin: str = "<string>") -> MpConfig:
        """Parses YAML text (same rules as ``from_yaml``)."""
    def to_yaml(self) -> str:
        """The whole configuration as YAML text."""
    def get(self, key: str) -> Any:
        """Value at a dotted path (``"temporal.alpha_min"``); a section gives a dict."""
    def set(self, key: str, value: Any) -> None:
        """Sets and validates the value at a dotted path (KeyError unknown, ValueError invalid)."""
    def class_prior(self, class_id: int) -> float:
        """mu(cls) of MP_ins for a COCO class id: the override or the motion group's value from
        ``semantic``; class -1 and ids outside the table take ``semantic.unknown_class``."""
    def __eq__(self, other: object) -> bool: ...

class MpEngine:
    """Per-Gaussian MP state and the per-keyframe update (association, fusion, temporal, labels)."""

    def __init__(self, config: MpConfig, num_gaussians: int) -> None: ...
    def update(
        self,
        gaussian_uv: npt.NDArray[np.float32],
        visible: npt.NDArray[np.bool_],
        feature_uv: npt.NDArray[np.float32],
        feature_level: npt.NDArray[np.uint8],
        feature_error: npt.NDArray[np.float32],
        image_width: int,
        image_height: int,
        instance_ids: npt.NDArray[np.uint16] | None = None,
        instances: dict[int, tuple[int, float]] | None = None,
        prior_refreshed: bool = True,
    ) -> dict[str, Any]:
        """One keyframe's update; feature_error NaN = no match in t*; instances maps id ->
        (0-based COCO class id or -1, confidence). Returns keyframe, tau, median_uncertainty,
        visible, observed, visible_dynamic, flip_ratio, feature_mp."""
    def __len__(self) -> int: ...
    def extend(self, n: int, motion_prob: float) -> None:
        """Appends n >= 0 Gaussians with M = motion_prob in [0, 1] (ValueError naming the
        argument otherwise; nothing is appended)."""
    def retain(self, keep: npt.NDArray[np.bool_]) -> None:
        """Keeps the Gaussians where keep is True."""
    motion_prob: npt.NDArray[np.float32]
    @property
    def uncertainty(self) -> npt.NDArray[np.float32]: ...
    @property
    def alpha(self) -> npt.NDArray[np.float32]: ...
    @property
    def last_observation(self) -> npt.NDArray[np.float32]: ...
    @property
    def dynamic(self) -> npt.NDArray[np.bool_]: ...
    @property
    def config(self) -> MpConfig: ...

class MpScheduler:
    """Semantic-on-demand scheduler (Always / Fixed-N / On-Demand from ``scheduler.policy``)."""

    def __init__(self, config: MpConfig) -> None: ...
    def decide(
        self, keyframe: int, u_bar: float | None, r_t: float, staleness: float | None = None
    ) -> dict[str, Any]:
        """Decision dict: keyframe, score, u_bar, r_t, staleness, keyframes_since_refresh,
        segment, reason.

        ``u_bar`` (or None), ``r_t`` and ``staleness`` (or None: the last MP update's uncovered
        in-front share, used when ``scheduler.staleness_trigger`` > 0) must lie in [0, 1] and
        ``keyframe`` >= 0: ValueError naming the argument otherwise, and nothing is recorded.
        """
    @property
    def calls(self) -> int: ...
    def decisions(self) -> list[dict[str, Any]]: ...
# --- raster -------------------------------------------------------------------------------

def raster_render(
    gaussians: dict[str, npt.NDArray[np.float32]],
    camera: dict[str, object],
    backend: str = "auto",
) -> dict[str, npt.NDArray[np.float32]]:
    """Render float32 Gaussians; keys color (H,W,3), depth, alpha, static_weight (H,W),
    gaussian_weight (N,). Use dags_slam.raster.render, which converts dtypes. Input bounds
    (ValueError naming the field and Gaussian index beyond them): log_scales <= 20,
    |means|, |sh| <= 1e15, |fx|, |fy|, |cx|, |cy| <= 1e8, camera translation <= 1e15 m."""

def raster_render_backward(
    gaussians: dict[str, npt.NDArray[np.float32]],
    camera: dict[str, object],
    grads: dict[str, npt.NDArray[np.float32]],
    backend: str = "auto",
) -> dict[str, npt.NDArray[np.float32]]:
    """Parameter gradients (keyed like gaussians, plus means2d (N,2) and pose (6,)) given
    output gradients color/depth/alpha (missing = zero, |value| <= 1e10 else ValueError)."""

def raster_backend_name(backend: str = "auto") -> str:
    """The backend a choice resolves to: "cpu" or "wgpu"."""

# --- undistortion -----------------------------------------------------------------------------

class Undistorter:
    """Brown-Conrady undistortion of one camera (OpenCV/TUM order k1, k2, p1, p2, k3): the remap
    table (for each undistorted pixel, its distorted source) is computed once from the stored
    camera's K, size and coefficients; the undistorted camera keeps the same K. Pixels whose
    source is outside the stored image are 0 in every output.

    Raises ValueError naming the field for a bad camera, a coefficient count other than 5, a
    non-finite coefficient, or coefficients that fold the image (Jacobian determinant <= 0).
    """

    def __init__(
        self,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        distortion: list[float],
    ) -> None: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def distortion(self) -> list[float]:
        """The coefficients (k1, k2, p1, p2, k3)."""
    def colour(self, image: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        """Undistorted (H, W, C) or (H, W) uint8 image, bilinear."""
    def depth(self, depth: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """Undistorted (H, W) float32 depth (metres, 0 = missing), nearest source pixel; an
        invalid source stays invalid. Raises ValueError on NaN/Inf or negative depth."""
    def labels(self, labels: npt.NDArray[np.uint16]) -> npt.NDArray[np.uint16]:
        """Undistorted (H, W) uint16 label image (instance ids, masks), nearest source pixel."""
    def source_map(self) -> npt.NDArray[np.float32]:
        """The remap table: (H, W, 2) distorted source (x, y) of every undistorted pixel."""

# --- PLY io -----------------------------------------------------------------------------------

def read_png(path: str | os.PathLike[str]) -> npt.NDArray[np.uint8] | npt.NDArray[np.uint16]:
    """Decodes a PNG: uint8 or uint16, (H, W) for grey, else (H, W, C) with the channels as
    stored (RGB, not OpenCV's BGR). ``FileNotFoundError`` / ``OSError`` for a file that cannot
    be read, ``ValueError`` naming the path for one that does not decode."""

def read_ply(path: str | os.PathLike[str]) -> dict[str, npt.NDArray[np.float32]]:
    """Gaussian map PLY (INRIA 3DGS layout, ascii or binary, float or double; motion_prob
    optional, 0 when absent) as float32 means (N,3), log_scales (N,3), quats (N,4),
    opacity_logits (N,), sh (N,K,3), motion_prob (N,). FileNotFoundError / OSError when the
    file cannot be read, ValueError on malformed content; both name the file."""

def write_ply(
    path: str | os.PathLike[str],
    gaussians: dict[str, npt.NDArray[np.float32]],
    encoding: str = "binary_little_endian",
) -> None:
    """Write float32 Gaussians (the read_ply / raster_render dict; motion_prob optional) as an
    INRIA 3DGS PLY plus motion_prob. encoding: binary_little_endian, binary_big_endian or
    ascii. ValueError on bad arrays (NaN/Inf, motion_prob outside [0, 1]), OSError on write."""

def read_points_ply(path: str | os.PathLike[str]) -> npt.NDArray[np.float32]:
    """(N, 3) float32 x y z of every vertex of a PLY file (other properties skipped)."""

def write_points_ply(
    path: str | os.PathLike[str],
    points: npt.NDArray[np.float32],
    encoding: str = "binary_little_endian",
) -> None:
    """Write (N, 3) float32 points as a PLY with float x y z."""

class SystemConfig:
    """System scheduling (``configs/system.yaml``): ``mode`` ('concurrent' | 'deterministic'),
    ``max_mapping_queue``, ``input_queue``, ``backlog_iterations``, ``wait_for_segmentation``,
    ``deterministic_iterations_per_frame`` (deterministic mode's paced mapping budget)."""

    def __init__(self) -> None: ...
    @staticmethod
    def from_yaml(path: str | os.PathLike[str]) -> SystemConfig: ...
    @staticmethod
    def from_yaml_str(text: str, origin: str = "<string>") -> SystemConfig: ...
    def to_yaml(self) -> str: ...
    def get(self, key: str) -> object:
        """The value at a dotted path, e.g. ``"mode"``."""
    def set(self, key: str, value: object) -> None:
        """Set and validate a dotted path (ValueError naming the field, KeyError if unknown)."""

class System:
    """The three-stage engine (dags-core ``system``): tracking, the semantic stage and the
    mapping back-end, in threads joined by channels (``mode: concurrent``) or serialised
    (``deterministic``). ``segmenter(frame_index, timestamp, rgb (H, W, 3) uint8)`` returns
    ``(instance_ids (H, W) uint16, {id: (COCO class, confidence)})`` or None, and is called
    from the semantic thread on the scheduler's requests (the GIL taken only for that call).
    Use :class:`dags_slam.System` (Python) unless you drive frames yourself."""

    def __init__(
        self,
        fx: float,
        fy: float,
        cx: float,
        cy: float,
        width: int,
        height: int,
        config: TrackingConfig | None = None,
        map_config: MapConfig | None = None,
        mp_config: MpConfig | None = None,
        mapping_config: MappingConfig | None = None,
        system_config: SystemConfig | None = None,
        segmenter: Callable[[int, float, npt.NDArray[np.uint8]], object] | None = None,
    ) -> None: ...
    @property
    def deterministic(self) -> bool: ...
    def push(
        self,
        index: int,
        timestamp: float,
        rgb: npt.NDArray[np.uint8],
        depth: npt.NDArray[np.float32],
        camera_from_world: npt.NDArray[np.float64] | None = None,
    ) -> None:
        """Feed one frame (deterministic: processed on return; concurrent: queued). ValueError
        on wrong shapes; RuntimeError when a stage stopped."""
    def poll(self) -> list[dict[str, object]]:
        """Events since the last call: ``event`` = 'tracked' (Tracker.track's keys plus
        ``index``, ``keyframe_id``, ``reference_keyframe``, ``camera_from_reference``,
        ``decision``, ``segmentation_requested``, ``prior_frame``, ``track_ms``), 'mapped'
        (``index``, ``keyframe_id``, ``segmentation_ms``, ``segmentation_error``, ``mp`` or
        ``mp_error``, ``mapping`` or ``mapping_error``, ``u_bar``, ``mp_ms``, ``carved``,
        ``mapping_queue``, ``stopped_early``, ``latency_ms``) or 'failed' (``index``,
        ``error``)."""
    def map_counts(self) -> dict[str, float]:
        """``gaussians``, ``keyframes`` and ``tau`` now (while running)."""
    def gaussian_map(self) -> GaussianMapView:
        """A copy of the Gaussian map now (while running; read under the map's lock)."""
    @staticmethod
    def load(
        path: str,
        system_config: SystemConfig | None = None,
        segmenter: Callable[[int, float, npt.NDArray[np.uint8]], object] | None = None,
    ) -> tuple[System, bytes]:
        """A system continuing a saved session: (system, the session's extra bytes). Errors
        name the file."""
    def finish(
        self,
    ) -> tuple[Tracker, list[dict[str, object]], dict[str, float], list[dict[str, object]]]:
        """Wait for all queued work; (tracker holding the map, remaining events, stats,
        scheduler decisions). RuntimeError when a stage failed."""
