"""The DAGS-SLAM system for scripts and notebooks: :class:`System`.

The engine (``dags_slam._core.System``, dags-core ``system``) runs tracking, the semantic stage
and the mapping back-end in three threads joined by channels, or serialised in deterministic
mode (``configs/system.yaml``). This module gives it a Python front door:

* :class:`SlamConfig` bundles the subsystem configs (tracking, mp, map, mapping, system); one
  YAML file with those sections (each optional) overrides the shipped defaults, and every
  unknown section or field is an error naming the file;
* :class:`System` runs a sequence (:meth:`System.run`) or frames fed one by one
  (:meth:`System.track`, then :meth:`System.finish`), with an instance prior from any
  :mod:`dags_slam.semantics` segmenter served on request (the scheduler decides when);
* :class:`SlamRun` holds the result: one :class:`~dags_slam.frames.FrameRecord` per input
  frame with its pose (keyframes at their refined poses, other frames re-expressed relative to
  their reference keyframe), the keyframe reports, the scheduler's decisions, counters and
  timings, and the map (``run.tracker``: render, Gaussians with M, keyframes, PLY);
* sessions: :meth:`SlamRun.save` writes the whole state of a finished run to one file and
  :meth:`System.load` continues from it (a deterministic run continued this way gives the
  uninterrupted run's trajectory bit for bit).

The compiled core is imported lazily so this module loads without it.
"""

from __future__ import annotations

import json
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Union

import numpy as np

from dags_slam.errors import DagsError
from dags_slam.frames import FrameRecord, status_counts, write_run
from dags_slam.tracking import STATUS_OF_STATE

PathLike = Union[str, Path]

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
#: The system's run profile over the subsystem defaults.
RUN_PROFILE = CONFIG_DIR / "slam.yaml"
SECTIONS = ("tracking", "mp", "map", "mapping", "system")

#: Keys of a "tracked" event that SlamRun does not keep.
_BULKY = frozenset({"keypoints", "correspondence_uv", "correspondence_inlier", "feature_errors"})


class StageError(DagsError):
    """A stage of the engine stopped (a segmenter that raised in the semantic thread, a
    thread that ended); the message names it."""


@dataclass
class SlamConfig:
    """Every subsystem's config (the engine's serde types). ``mapping=None`` runs tracking
    and the MP loop without the mapping back-end (the paper's "w/o backend")."""

    tracking: Any
    mp: Any
    map: Any
    mapping: Any
    system: Any

    @classmethod
    def subsystem_defaults(cls) -> SlamConfig:
        """Each subsystem's shipped defaults (``configs/<section>.yaml``)."""
        from dags_slam import _core

        return cls(
            _core.TrackingConfig.from_yaml(CONFIG_DIR / "tracking.yaml"),
            _core.MpConfig.from_yaml(CONFIG_DIR / "mp.yaml"),
            _core.MapConfig.from_yaml(CONFIG_DIR / "map.yaml"),
            _core.MappingConfig.from_yaml(CONFIG_DIR / "mapping.yaml"),
            _core.SystemConfig.from_yaml(CONFIG_DIR / "system.yaml"),
        )

    @classmethod
    def default(cls) -> SlamConfig:
        """The system's run profile: the subsystem defaults with ``configs/slam.yaml``
        applied (real-time mapping budget, M fed back to tracking)."""
        return cls.subsystem_defaults().apply_yaml(RUN_PROFILE)

    @classmethod
    def from_yaml(cls, path: Optional[PathLike] = None) -> SlamConfig:
        """The run profile (:meth:`default`) overridden by ``path``: a YAML mapping whose
        keys are sections of :data:`SECTIONS`, each holding that subsystem's fields
        (``mapping: null`` switches mapping off). Errors name the file, the section and the
        field."""
        config = cls.default()
        return config if path is None else config.apply_yaml(path)

    def apply_yaml(self, path: PathLike) -> SlamConfig:
        """Applies the sections of the YAML file ``path`` to this config (in place; returns
        it)."""
        config = self
        import yaml

        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text())
        except OSError as exc:
            raise DagsError(f"config {path}: {exc.strerror or exc}") from exc
        except yaml.YAMLError as exc:
            raise DagsError(f"config {path}: not valid YAML: {exc}") from exc
        return config.apply_mapping(data, f"config {path}", str(path))

    def apply_mapping(self, data: Any, source: str, origin: Optional[str] = None) -> SlamConfig:
        """Applies ``data``, a mapping of sections as a config file holds it (``None``: no
        change), to this config (in place; returns it). ``source`` starts every error message
        (``"config FILE"``, ``"sweep FILE: variants.NAME"``); the engine's field errors name
        ``origin`` (default ``source``) and the section."""
        import yaml

        config = self
        if data is None:
            return config
        if not isinstance(data, dict):
            raise DagsError(f"{source}: expected a mapping of sections {SECTIONS}")
        unknown = sorted(set(map(str, data)) - set(SECTIONS))
        if unknown:
            raise DagsError(f"{source}: unknown section(s) {unknown}; sections are "
                            f"{list(SECTIONS)}")
        for section, values in data.items():
            if section == "mapping" and values is None:
                config.mapping = None
                continue
            if values is None:
                continue
            if not isinstance(values, dict):
                raise DagsError(f"{source}: section `{section}` must be a mapping")
            current = getattr(config, section)
            if current is None:
                from dags_slam import _core

                current = _core.MappingConfig()
            merged = _merge(yaml.safe_load(current.to_yaml()), values)
            try:
                setattr(config, section, type(current).from_yaml_str(
                    yaml.safe_dump(merged), f"{origin or source} (section `{section}`)"))
            except ValueError as exc:
                raise DagsError(str(exc)) from exc
        return config

    def tracking_settings(self):
        """The :class:`~dags_slam.tracking.TrackingSettings` view (μ per class and so on)."""
        from dags_slam.tracking import TrackingSettings

        return TrackingSettings(self.tracking, self.mp, self.map, self.mapping)

    def set(self, key: str, value: Any) -> None:
        """Sets ``section.field.path`` (e.g. ``"system.mode"``, ``"mapping.iterations"``)."""
        section, _, rest = key.partition(".")
        if section not in SECTIONS or not rest:
            raise KeyError(f"{key}: expected `<section>.<field>` with a section of {SECTIONS}")
        target = getattr(self, section)
        if target is None:
            raise KeyError(f"{key}: the `{section}` section is switched off")
        target.set(rest, value)


def _merge(base: dict, override: dict) -> dict:
    out = dict(base)
    for k, v in override.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _combined_stats(saved: Dict[str, Any], now: Dict[str, Any]) -> Dict[str, Any]:
    """The counters of a saved run and its continuation together."""
    out = dict(now)
    for key, value in saved.items():
        if key == "max_mapping_queue":
            out[key] = max(value, now.get(key, 0))
        elif isinstance(value, (int, float)):
            out[key] = value + now.get(key, 0)
    return out


def _prior_callable(segmenter, frames) -> Callable:
    """The core's ``segment(frame_index, timestamp, rgb)`` from a :mod:`dags_slam.semantics`
    segmenter; ``frames(index)`` gives the sequence frame (mask folders read by its name)."""

    def segment(index: int, timestamp: float, rgb: np.ndarray):
        result = segmenter.segment_frame(frames(index), index=index)
        ids, classes, scores = result.to_arrays()
        table = {k + 1: (int(c), float(s)) for k, (c, s) in enumerate(zip(classes, scores))}
        return np.ascontiguousarray(ids, np.uint16), table

    return segment


@dataclass
class SlamRun:
    """What a :class:`System` run did (module header)."""

    frames: List[FrameRecord] = field(default_factory=list)
    #: The "tracked" event of every tracked or lost frame, by frame index.
    tracked: Dict[int, dict] = field(default_factory=dict)
    #: The "mapped" event of every keyframe, in keyframe order.
    keyframes: List[dict] = field(default_factory=list)
    decisions: List[dict] = field(default_factory=list)
    stats: Dict[str, Any] = field(default_factory=dict)
    #: The engine's map after the run (``render``, ``gaussian_map``, ``keyframes``, ...).
    tracker: Any = None
    refinement: Optional[dict] = None
    wall_s: float = 0.0
    #: ``(frame, message)`` for each keyframe whose segmentation, MP update or mapping failed.
    errors: List[tuple] = field(default_factory=list)

    @property
    def tracked_frames(self) -> List[FrameRecord]:
        return [f for f in self.frames if f.tracked]

    @property
    def timestamps(self) -> np.ndarray:
        return np.array([f.timestamp for f in self.tracked_frames], np.float64)

    @property
    def world_from_camera(self) -> np.ndarray:
        """(N, 4, 4) final poses of the tracked frames (world = first camera)."""
        tracked = self.tracked_frames
        return (np.stack([f.world_from_camera for f in tracked]) if tracked
                else np.zeros((0, 4, 4)))

    @property
    def keyframe_frames(self) -> List[int]:
        return [int(k["index"]) for k in self.keyframes]

    def counts(self) -> Dict[str, int]:
        return status_counts(self.frames)

    @property
    def fps(self) -> float:
        return len(self.frames) / self.wall_s if self.wall_s > 0 else 0.0

    def write(self, trajectory: PathLike) -> Path:
        """The TUM trajectory of the tracked frames and ``frames.tsv`` beside it."""
        return write_run(trajectory, self.frames)

    def latency_ms(self) -> Dict[str, float]:
        """Mean per-stage times (ms): tracking per frame; segmentation, MP update and
        mapping per keyframe; keyframe latency from queueing to mapped."""
        track = [t["track_ms"] for t in self.tracked.values()]
        seg = [k["segmentation_ms"] for k in self.keyframes if k.get("segmentation_ms")]
        mp = [k["mp_ms"] for k in self.keyframes]
        mapping = [k["mapping"]["ms"] for k in self.keyframes if "mapping" in k]
        latency = [k["latency_ms"] for k in self.keyframes]

        def mean(v: List[float]) -> float:
            return float(np.mean(v)) if v else 0.0

        return {"tracking_ms": mean(track), "segmentation_ms": mean(seg), "mp_ms": mean(mp),
                "mapping_ms": mean(mapping), "keyframe_latency_ms": mean(latency)}

    def save(self, path: PathLike) -> Path:
        """Writes the session (tracker, map, MP and mapping state, scheduler, prior in force,
        and this run's frame records) to ``path``; :meth:`System.load` continues from it.
        Continuing equals the uninterrupted run when no closing refinement ran
        (``mapping.final_iterations: 0``, the run profile's default). Errors name the file."""
        if self.tracker is None:
            raise DagsError("SlamRun.save: the run has no engine state (it did not finish)")
        path = Path(path)
        extra = json.dumps({"format": _SESSION_FORMAT, "run": _run_state(self)},
                           default=_encode_json)
        try:
            self.tracker.save_session(path, extra.encode())
        except (OSError, ValueError, RuntimeError) as exc:
            raise DagsError(str(exc)) from exc
        return path

    def mapping_iterations(self) -> float:
        """Mean optimisation iterations per mapped keyframe."""
        its = [k["mapping"]["iterations"] for k in self.keyframes if "mapping" in k]
        return float(np.mean(its)) if its else 0.0


_SESSION_FORMAT = 1


def _encode_json(value):
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot save {type(value).__name__} in a session")


def _decode_json(obj: dict):
    if "__ndarray__" in obj:
        return np.asarray(obj["__ndarray__"], dtype=obj["dtype"])
    return obj


def _run_state(run: SlamRun) -> dict:
    return {
        "frames": [[f.index, f.timestamp, f.rgb, f.status, f.note] for f in run.frames],
        "tracked": [[k, v] for k, v in run.tracked.items()],
        "keyframes": run.keyframes,
        "errors": [list(e) for e in run.errors],
        "stats": run.stats,
        "wall_s": run.wall_s,
    }


class System:
    """DAGS-SLAM on one RGB-D camera (module header).

    ``config``: a :class:`SlamConfig`, a YAML path (:meth:`SlamConfig.from_yaml`) or None
    (the defaults). ``segmenter``: a :mod:`dags_slam.semantics` segmenter (None: no instance
    prior and no scheduler). ``intrinsics``: the camera (a
    :class:`~dags_slam.datasets.Intrinsics`); :meth:`run` takes it from the sequence.

    >>> system = System(SlamConfig.from_yaml("my.yaml"), segmenter=seg)  # doctest: +SKIP
    >>> run = system.run(open_sequence("walking_xyz"))                   # doctest: +SKIP
    >>> run.world_from_camera.shape, len(run.tracker.gaussian_map())     # doctest: +SKIP
    """

    def __init__(self, config: Union[SlamConfig, PathLike, None] = None, segmenter=None,
                 intrinsics=None, frames: Optional[Callable[[int], Any]] = None) -> None:
        if config is None or isinstance(config, (str, Path)):
            config = SlamConfig.from_yaml(config)
        self.config = config
        self.segmenter = segmenter
        self._frames = frames
        self._core = None
        self._intrinsics = None
        self._run = SlamRun()
        self._records: OrderedDict[int, FrameRecord] = OrderedDict()
        self._recent: OrderedDict[int, Any] = OrderedDict()
        self._start = 0.0
        #: Counters and wall time of the saved run a loaded system continues.
        self._saved: Optional[dict] = None
        #: The last :meth:`run`'s result, also when it stopped early or was interrupted.
        self.last_run: Optional[SlamRun] = None
        if intrinsics is not None:
            self._open(intrinsics)

    # -- set-up -------------------------------------------------------------------------
    def _open(self, intrinsics) -> None:
        from dags_slam import _core

        if getattr(intrinsics, "distortion", None):
            raise DagsError("distorted intrinsics: undistort the images first "
                            "(the TUM loader does it for sequences with distortion)")
        callable_ = None
        if self.segmenter is not None:
            callable_ = _prior_callable(self.segmenter, self._frame)
        c = self.config
        try:
            self._core = _core.System(
                intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy,
                int(intrinsics.width), int(intrinsics.height), c.tracking, c.map, c.mp,
                c.mapping, c.system, callable_)
        except ValueError as exc:
            raise DagsError(str(exc)) from exc
        self._intrinsics = intrinsics
        self._start = time.perf_counter()

    @classmethod
    def load(cls, path: PathLike, config: Union[SlamConfig, PathLike, None] = None,
             segmenter=None, frames: Optional[Callable[[int], Any]] = None) -> System:
        """A system continuing the session saved at ``path`` (:meth:`SlamRun.save`): feed it
        the next frames (:meth:`track`, or :meth:`run` which starts after the saved frames).
        The tracking / mp / map / mapping settings are the saved ones; ``config`` supplies
        the ``system`` section (mode, queues). Errors name the file (missing, not a session,
        another format, truncated)."""
        from dags_slam import _core

        system = cls(config, segmenter, frames=frames)
        callable_ = None
        if segmenter is not None:
            callable_ = _prior_callable(segmenter, system._frame)
        try:
            core, extra = _core.System.load(str(path), system.config.system, callable_)
        except (OSError, ValueError, RuntimeError) as exc:
            raise DagsError(str(exc)) from exc
        try:
            state = json.loads(bytes(extra).decode(), object_hook=_decode_json)
            if state.get("format") != _SESSION_FORMAT:
                raise ValueError(f"front-end format {state.get('format')!r}")
            run = state["run"]
            for index, timestamp, rgb, status, note in run["frames"]:
                system._records[int(index)] = FrameRecord(int(index), float(timestamp), rgb,
                                                          status, note)
            system._run.tracked = {int(k): v for k, v in run["tracked"]}
            system._run.keyframes = list(run["keyframes"])
            system._run.errors = [tuple(e) for e in run["errors"]]
            system._saved = {"stats": dict(run["stats"]), "wall_s": float(run["wall_s"])}
        except (ValueError, KeyError, TypeError) as exc:
            raise DagsError(f"{path}: the session's frame records are unreadable ({exc})") \
                from exc
        system._core = core
        system._start = time.perf_counter()
        return system

    def _frame(self, index: int):
        if index in self._recent:
            return self._recent[index]
        if self._frames is not None:
            return self._frames(index)
        raise DagsError(f"frame {index} is no longer held for segmentation")

    @property
    def deterministic(self) -> bool:
        return str(self.config.system.get("mode")) == "deterministic"

    # -- frames one by one --------------------------------------------------------------
    def track(self, frame, index: Optional[int] = None,
              camera_from_world: Optional[np.ndarray] = None) -> List[dict]:
        """Feeds one frame (a :class:`~dags_slam.datasets.Frame`: rgb, depth, timestamp);
        returns the events that arrived (dicts: ``event`` = tracked / mapped / failed).
        In deterministic mode the frame is fully processed on return."""
        if self._core is None:
            raise DagsError("System.track: give `intrinsics` to System() first (or use run)")
        index = len(self._records) if index is None else int(index)
        rgb = np.ascontiguousarray(frame.rgb, np.uint8)
        depth = np.ascontiguousarray(frame.depth, np.float32)
        self._recent[index] = frame
        while len(self._recent) > 32:
            self._recent.popitem(last=False)
        name = getattr(getattr(frame, "rgb_path", None), "name", str(index))
        self._records[index] = FrameRecord(index, float(frame.timestamp), name, "skipped",
                                           "not processed: run ended first")
        try:
            self._core.push(index, float(frame.timestamp), rgb, depth, camera_from_world)
        except RuntimeError as exc:
            raise StageError(str(exc)) from exc
        return self._absorb(self._core.poll())

    def _absorb(self, events: List[dict]) -> List[dict]:
        for e in events:
            index = int(e["index"])
            record = self._records.get(index)
            if e["event"] == "tracked":
                # Per-frame keypoint arrays (~20 KB a frame) are not kept: a long run would
                # grow by them (the event returned to the caller still has them).
                self._run.tracked[index] = {k: v for k, v in e.items() if k not in _BULKY}
                if record is not None:
                    record.status = STATUS_OF_STATE.get(e["state"], "lost")
                    record.note = ""
            elif e["event"] == "failed":
                if record is not None:
                    record.status = "skipped"
                    record.note = e["error"]
            else:
                self._run.keyframes.append(e)
                for key in ("segmentation_error", "mp_error", "mapping_error"):
                    if e.get(key):
                        self._run.errors.append((index, f"{key.split('_')[0]}: {e[key]}"))
        return events

    def gaussian_map(self):
        """A copy of the Gaussian map now (``means``, ``motion_prob``, ...: a
        ``GaussianMapView``), while frames are still being fed."""
        if self._core is None:
            raise DagsError("System.gaussian_map: the system is not running (give `intrinsics` "
                            "and feed a frame first; after finish, use the run's tracker)")
        try:
            return self._core.gaussian_map()
        except RuntimeError as exc:
            raise StageError(str(exc)) from exc

    def finish(self, final_iterations: Optional[int] = None) -> SlamRun:
        """Waits for every queued frame and keyframe, runs the closing refinement
        (``mapping.final_iterations`` unless given) and returns the :class:`SlamRun`."""
        if self._core is None:
            raise DagsError("System.finish: nothing was run")
        core, self._core = self._core, None
        try:
            tracker, events, stats, decisions = core.finish()
        except RuntimeError as exc:
            raise StageError(str(exc)) from exc
        self._absorb(events)
        run = self._run
        if self._saved is not None:
            stats = _combined_stats(self._saved["stats"], stats)
        run.tracker, run.stats, run.decisions = tracker, stats, decisions
        final = final_iterations
        if final is None and self.config.mapping is not None:
            final = int(self.config.mapping.get("final_iterations"))
        if final and run.keyframes and tracker.mapping:
            try:
                run.refinement = tracker.refine_map(int(final))
            except (RuntimeError, ValueError) as exc:
                run.errors.append((-1, f"closing refinement: {exc}"))
        run.frames = list(self._records.values())
        self._final_poses(run)
        run.wall_s = time.perf_counter() - self._start
        if self._saved is not None:
            run.wall_s += self._saved["wall_s"]
        return run

    def _final_poses(self, run: SlamRun) -> None:
        """Keyframes at their refined poses; other frames as camera_from_reference times
        their reference keyframe's refined pose."""
        keyframes = {k.id: k for k in run.tracker.keyframes()}
        for record in run.frames:
            event = run.tracked.get(record.index)
            if event is None or not record.tracked:
                record.world_from_camera = None
                continue
            ref = event.get("reference_keyframe")
            if ref is not None and int(ref) in keyframes:
                camera_from_world = (np.asarray(event["camera_from_reference"])
                                     @ keyframes[int(ref)].camera_from_world)
                record.world_from_camera = np.linalg.inv(camera_from_world)
            else:
                record.world_from_camera = np.asarray(event["world_from_camera"])

    # -- whole sequences ----------------------------------------------------------------
    def run(self, sequence, limit: Optional[int] = None, on_bad_frame: str = "stop",
            progress: Optional[Callable[[int, List[dict]], None]] = None,
            warn: Optional[Callable[[str], None]] = None,
            poses: Optional[Callable[[Any, int], Optional[np.ndarray]]] = None) -> SlamRun:
        """Runs the frames of an opened sequence up to ``limit`` (default all) and finishes;
        it starts after the frames already fed (a loaded session continues where it stopped).

        A frame that cannot be read or tracked stops the run (``on_bad_frame="stop"``: the
        error says where; :attr:`last_run` keeps what was computed) or is recorded as
        skipped with a warning (``"skip"``). A keyframe whose segmentation fails stops the
        run too under ``"stop"``; under ``"skip"`` it keeps the prior in force. Ctrl-C ends
        the threads cleanly and re-raises. ``progress(index, events)`` is called per frame.
        """
        if on_bad_frame not in ("stop", "skip"):
            raise ValueError(f"on_bad_frame must be 'stop' or 'skip', got {on_bad_frame!r}")
        if len(sequence) == 0:
            raise DagsError(f"{sequence.path}: no frames")
        if warn is None:
            def warn(message: str) -> None:
                warnings.warn(message, stacklevel=3)
        if self._frames is None:
            self._frames = sequence.__getitem__
        if self._core is None:
            self._open(sequence.intrinsics)
        count = len(sequence) if limit is None else min(int(limit), len(sequence))
        first = max(self._records) + 1 if self._records else 0
        seen_errors = 0
        try:
            for index in range(first, count):
                frame = sequence[index]
                try:
                    known = poses(frame, index) if poses is not None else None
                    events = self.track(frame, index, camera_from_world=known)
                except StageError:
                    raise
                except (DagsError, ValueError, OSError) as exc:
                    self._bad_frame(index, frame, exc, on_bad_frame, warn)
                    continue
                for e in events:
                    if e["event"] == "failed":
                        self._failed(e, on_bad_frame, warn)
                seen_errors = self._check_errors(seen_errors, on_bad_frame, warn)
                frame.release()
                if progress is not None:
                    progress(index, events)
        except KeyboardInterrupt:
            self.last_run = self._abort(sequence, count, "run interrupted")
            raise
        except DagsError:
            self.last_run = self._abort(sequence, count, "run stopped")
            raise
        run = self.finish()
        self._check_errors(seen_errors, on_bad_frame, warn, run)
        self.last_run = run
        if not run.tracked_frames:
            raise DagsError(f"{sequence.path}: no frame was tracked")
        return run

    def _bad_frame(self, index, frame, exc, on_bad_frame, warn) -> None:
        name = getattr(getattr(frame, "rgb_path", None), "name", str(index))
        if on_bad_frame == "stop":
            self._records[index] = FrameRecord(index, float(frame.timestamp), name, "skipped",
                                               f"bad frame, run stopped: {exc}")
            raise DagsError(f"frame {index}: {exc} (run stopped; --on-bad-frame skip would "
                            "skip it)")
        self._records[index] = FrameRecord(index, float(frame.timestamp), name, "skipped",
                                           str(exc))
        warn(f"frame {index} skipped: {exc}")

    def _failed(self, event: dict, on_bad_frame: str, warn) -> None:
        if on_bad_frame == "stop":
            raise DagsError(f"frame {event['index']}: {event['error']} (run stopped; "
                            "--on-bad-frame skip would skip it)")
        warn(f"frame {event['index']} skipped: {event['error']}")

    def _check_errors(self, seen: int, on_bad_frame: str, warn, run=None) -> int:
        errors = (run or self._run).errors
        for index, message in errors[seen:]:
            where = f"keyframe at frame {index}" if index >= 0 else "mapping"
            if on_bad_frame == "stop" and message.startswith("segmentation") and run is None:
                raise DagsError(f"{where}: {message} (run stopped; --on-bad-frame skip keeps "
                                "the prior in force)")
            warn(f"{where}: {message}")
        return len(errors)

    def _abort(self, sequence, count: int, note: str) -> SlamRun:
        """Ends the threads after an error or Ctrl-C and keeps what was computed; frames
        never reached are recorded as skipped."""
        for index in range(count):
            if index not in self._records:
                frame = sequence[index]
                self._records[index] = FrameRecord(index, float(frame.timestamp),
                                                   frame.rgb_path.name, "skipped", "")
        for record in self._records.values():
            if record.status == "skipped" and (not record.note
                                               or record.note.startswith("not processed")):
                record.note = f"not processed: {note}"
        run = self._run
        if self._core is not None:
            try:
                run = self.finish(final_iterations=0)
            except DagsError:
                run.frames = list(self._records.values())
        return run
