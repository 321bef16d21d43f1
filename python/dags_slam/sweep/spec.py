"""The sweep file (``dags-slam sweep SWEEP.yaml``): parsing and checking, errors naming the key.

A sweep file is a YAML mapping (read by :mod:`dags_slam.yamlio`, YAML 1.2) with these keys
(docs/sweep.md describes each)::

    name: ablation            # optional, the title of tables.md (default: the file's stem)
    base_config: base.yaml    # optional, a `dags-slam run --config` file under every variant
    eval: true                # optional, the rendered-map metrics per cell (false: --no-eval)
    sequences:                # required, one or more
      - synth: walking_xyz    # a generator preset ...
        frames: 30
        size: 160x120
        seeds: [0, 1]         # or `seed: 0`; one sequence per seed
      - path: data/fr3_walk   # ... or a TUM-layout folder (relative to this file)
        frames: 200           # optional: its first N frames
    variants:                 # required: name -> config overrides (sections of a --config)
      full: {}
      no_backend: {mapping: null}
      open3d: {method: open3d}  # the reserved key `method`: dags-slam (default) | open3d
    priors:                   # optional (default: one prior `none`)
      - source: gt-masks      # none | gt-masks | masks | seg-model
        corruption: mild      # none | mild | severe (default none)
        seed: 0               # --prior-seed (default 0)
    frame_skip: [1, 2]        # optional (default [1]): keep every k-th frame

A variant's reserved key ``method`` picks what a cell runs: ``dags-slam`` (the default, a
``dags-slam run``) or ``open3d`` (``dags-slam odometry --method open3d``, Open3D's RGB-D
odometry with the cell's prior masking depth; docs/baselines.md), which takes no other key.

The cells are sequences x variants x priors x frame skips, in that nesting order.
Every error is a :class:`SweepSpecError` (a :class:`~dags_slam.errors.DagsError`, exit 2)
whose message starts ``sweep FILE: KEY:`` (e.g. ``sequences[1].frames``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple, Union

from dags_slam.errors import DagsError

PathLike = Union[str, Path]

TOP_KEYS = ("name", "base_config", "eval", "sequences", "variants", "priors", "frame_skip")
SEQUENCE_KEYS = ("name", "synth", "path", "frames", "size", "seed", "seeds")
PRIOR_KEYS = ("name", "source", "path", "corruption", "seed")
PRIOR_SOURCES = ("none", "gt-masks", "masks", "seg-model")
#: A variant's ``method``: ``dags-slam run`` cells, or the Open3D odometry baseline.
METHODS = ("dags-slam", "open3d")
METHOD_KEY = "method"
CORRUPTIONS = ("none", "mild", "severe")
MAX_SEED = 2**63 - 1
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+=-]*$")


class SweepSpecError(DagsError, ValueError):
    """The sweep file is unreadable or wrong; the message names the file and the key."""


@dataclass(frozen=True)
class SequenceSpec:
    """One input sequence: a generator preset at one seed (``kind == "synth"``) or a folder."""

    name: str
    kind: str  #: "synth" or "path"
    preset: Optional[str] = None
    path: Optional[Path] = None
    frames: Optional[int] = None  #: synth: frames generated; path: first N frames (None: all)
    size: Optional[Tuple[int, int]] = None  #: synth: (width, height)
    seed: Optional[int] = None  #: synth: generator seed


@dataclass(frozen=True)
class VariantSpec:
    """A configuration variant: overrides (sections of a ``--config`` file) on the base, or,
    with ``method == "open3d"``, the Open3D odometry baseline (no configuration)."""

    name: str
    overrides: Dict[str, Any] = field(default_factory=dict, hash=False)
    method: str = "dags-slam"  #: one of METHODS

    @property
    def is_baseline(self) -> bool:
        """Whether the cells run a baseline (``dags-slam odometry``) instead of the system."""
        return self.method != "dags-slam"


@dataclass(frozen=True)
class PriorSpec:
    """An instance-prior mode: its source, and the corruption applied to it."""

    name: str
    source: str  #: one of PRIOR_SOURCES
    path: Optional[Path] = None  #: masks folder or ONNX model (masks / seg-model)
    corruption: str = "none"
    seed: int = 0  #: --prior-seed

    def run_flags(self) -> List[str]:
        """The ``dags-slam run`` flags of this prior."""
        flags: List[str] = []
        if self.source == "gt-masks":
            flags.append("--gt-masks")
        elif self.source == "masks":
            flags += ["--masks", str(self.path)]
        elif self.source == "seg-model":
            flags += ["--seg-model", str(self.path)]
        if self.source != "none":
            flags += ["--prior-corruption", self.corruption, "--prior-seed", str(self.seed)]
        return flags


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file (module docstring)."""

    path: Path
    name: str
    base_config: Optional[Path]
    evaluate: bool
    sequences: List[SequenceSpec]
    variants: List[VariantSpec]
    priors: List[PriorSpec]
    frame_skips: List[int]

    @property
    def cell_count(self) -> int:
        """Cells of the sweep: the product of the four axes."""
        return (len(self.sequences) * len(self.variants) * len(self.priors)
                * len(self.frame_skips))


class _Where:
    """Builds error messages ``sweep FILE: KEY: why``."""

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, key: str, why: str) -> SweepSpecError:
        return SweepSpecError(f"sweep {self.source}: {key}: {why}" if key
                              else f"sweep {self.source}: {why}")


def _int(where: _Where, key: str, value: Any, low: int, high: int = MAX_SEED) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise where.error(key, f"must be an integer, got {value!r}")
    if not low <= value <= high:
        raise where.error(key, f"must be between {low} and {high}, got {value!r}")
    return value


def _str(where: _Where, key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise where.error(key, f"must be a non-empty string, got {value!r}")
    return value


def _name(where: _Where, key: str, value: Any) -> str:
    text = _str(where, key, value)
    if not _NAME.match(text):
        raise where.error(key, f"{text!r} is not a name (letters, digits and _ . + = -, "
                          "starting with a letter or digit)")
    return text


def _mapping(where: _Where, key: str, value: Any, allowed: Tuple[str, ...]) -> Dict[str, Any]:
    if not isinstance(value, dict):
        raise where.error(key, f"must be a mapping, got {type(value).__name__}")
    unknown = sorted(str(k) for k in value if k not in allowed)
    if unknown:
        raise where.error(key, f"unknown key(s) {unknown}; keys are {list(allowed)}")
    return value


def _list(where: _Where, key: str, value: Any) -> list:
    if not isinstance(value, list) or not value:
        raise where.error(key, "must be a non-empty list")
    return value


def _size(where: _Where, key: str, value: Any) -> Tuple[int, int]:
    if isinstance(value, str):
        parts = value.lower().split("x")
        try:
            pair = [int(p, 10) for p in parts]
        except ValueError:
            pair = []
        if len(pair) != 2:
            raise where.error(key, f"expected WIDTHxHEIGHT such as 160x120, got {value!r}")
    elif isinstance(value, list) and len(value) == 2:
        pair = list(value)
    else:
        raise where.error(key, f"expected WIDTHxHEIGHT or [width, height], got {value!r}")
    width = _int(where, key, pair[0], 16, 8192)
    height = _int(where, key, pair[1], 16, 8192)
    return width, height


def _path(where: _Where, key: str, value: Any, base: Path, folder: bool) -> Path:
    path = Path(_str(where, key, value)).expanduser()
    path = (base / path) if not path.is_absolute() else path
    path = path.resolve()
    if folder and not path.is_dir():
        raise where.error(key, f"{path}: " + ("is not a folder" if path.exists()
                                               else "folder not found"))
    if not folder and not path.is_file():
        raise where.error(key, f"{path}: " + ("is not a file" if path.exists()
                                               else "file not found"))
    return path


def _sequences(where: _Where, value: Any, base: Path) -> List[SequenceSpec]:
    from dags_slam.synth.config import PRESETS

    out: List[SequenceSpec] = []
    for i, item in enumerate(_list(where, "sequences", value)):
        key = f"sequences[{i}]"
        item = _mapping(where, key, item, SEQUENCE_KEYS)
        has_synth, has_path = "synth" in item, "path" in item
        if has_synth == has_path:
            raise where.error(key, "needs exactly one of `synth: PRESET` and `path: FOLDER`")
        frames = item.get("frames")
        if frames is not None:
            frames = _int(where, f"{key}.frames", frames, 1, 10**7)
        if has_path:
            for k in ("size", "seed", "seeds"):
                if k in item:
                    raise where.error(f"{key}.{k}", "applies to `synth` sequences only")
            path = _path(where, f"{key}.path", item["path"], base, folder=True)
            name = _name(where, f"{key}.name", item.get("name", path.name))
            out.append(SequenceSpec(name=name, kind="path", path=path, frames=frames))
            continue
        preset = _str(where, f"{key}.synth", item["synth"])
        if preset not in PRESETS:
            raise where.error(f"{key}.synth", f"unknown preset {preset!r}; presets are "
                              f"{list(PRESETS)}")
        size = _size(where, f"{key}.size", item["size"]) if "size" in item else (640, 480)
        if "seed" in item and "seeds" in item:
            raise where.error(key, "give `seed` or `seeds`, not both")
        if "seeds" in item:
            seeds = [_int(where, f"{key}.seeds[{j}]", s, 0)
                     for j, s in enumerate(_list(where, f"{key}.seeds", item["seeds"]))]
            if len(set(seeds)) != len(seeds):
                raise where.error(f"{key}.seeds", f"repeats a seed: {seeds}")
        else:
            seeds = [_int(where, f"{key}.seed", item.get("seed", 0), 0)]
        frames = frames if frames is not None else 300
        stem = (_name(where, f"{key}.name", item["name"]) if "name" in item
                else f"{preset}-{frames}f-{size[0]}x{size[1]}")
        for seed in seeds:
            name = f"{stem}-s{seed}" if (len(seeds) > 1 or "name" not in item) else stem
            out.append(SequenceSpec(name=name, kind="synth", preset=preset, frames=frames,
                                    size=size, seed=seed))
    names = [s.name for s in out]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise where.error("sequences", f"sequence name(s) {repeated} repeat; give each a "
                          "distinct `name`")
    return out


def _variants(where: _Where, value: Any) -> List[VariantSpec]:
    from dags_slam.system import SECTIONS

    if not isinstance(value, dict) or not value:
        raise where.error("variants", "must be a non-empty mapping of name -> config "
                          "overrides (`full: {}`, `no_backend: {mapping: null}`)")
    out = []
    for name, overrides in value.items():
        key = f"variants.{name}"
        name = _name(where, key, name)
        if overrides is None:
            overrides = {}
        if not isinstance(overrides, dict):
            raise where.error(key, "must be a mapping of config sections "
                              f"{list(SECTIONS)} (or {{}} for the base config)")
        overrides = dict(overrides)
        method = overrides.pop(METHOD_KEY, "dags-slam")
        if method not in METHODS:
            raise where.error(f"{key}.{METHOD_KEY}", f"must be one of {list(METHODS)}, got "
                              f"{method!r}")
        if method != "dags-slam" and overrides:
            raise where.error(key, f"method {method} takes no other key (it runs no dags-slam "
                              f"configuration), got {sorted(str(k) for k in overrides)}")
        unknown = sorted(str(k) for k in overrides if k not in SECTIONS)
        if unknown:
            raise where.error(key, f"unknown section(s) {unknown}; sections are "
                              f"{list(SECTIONS)} (and the reserved key `{METHOD_KEY}`)")
        out.append(VariantSpec(name=name, overrides=overrides, method=method))
    return out


def _priors(where: _Where, value: Any, base: Path) -> List[PriorSpec]:
    if value is None:
        return [PriorSpec(name="none", source="none")]
    out = []
    for i, item in enumerate(_list(where, "priors", value)):
        key = f"priors[{i}]"
        item = _mapping(where, key, item, PRIOR_KEYS)
        if "source" not in item:
            raise where.error(key, f"needs `source`, one of {list(PRIOR_SOURCES)}")
        source = item["source"]
        if source not in PRIOR_SOURCES:
            raise where.error(f"{key}.source", f"must be one of {list(PRIOR_SOURCES)}, got "
                              f"{source!r}")
        path = None
        if source in ("masks", "seg-model"):
            if "path" not in item:
                raise where.error(key, f"source {source} needs `path` (the "
                                  + ("masks folder)" if source == "masks" else "ONNX model)"))
            path = _path(where, f"{key}.path", item["path"], base, folder=source == "masks")
        elif "path" in item:
            raise where.error(f"{key}.path", f"source {source} takes no path")
        corruption = item.get("corruption", "none")
        if corruption not in CORRUPTIONS:
            raise where.error(f"{key}.corruption", f"must be one of {list(CORRUPTIONS)}, got "
                              f"{corruption!r}")
        if source == "none" and corruption != "none":
            raise where.error(f"{key}.corruption", "source none has no prior to corrupt")
        seed = _int(where, f"{key}.seed", item.get("seed", 0), 0)
        default = source if corruption == "none" else f"{source}-{corruption}"
        name = _name(where, f"{key}.name", item.get("name", default))
        out.append(PriorSpec(name=name, source=source, path=path, corruption=corruption,
                             seed=seed))
    names = [p.name for p in out]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise where.error("priors", f"prior name(s) {repeated} repeat; give each a distinct "
                          "`name`")
    return out


def _frame_skips(where: _Where, value: Any) -> List[int]:
    if value is None:
        return [1]
    items = value if isinstance(value, list) else [value]
    skips = [_int(where, f"frame_skip[{i}]" if isinstance(value, list) else "frame_skip",
                  k, 1, 10**6) for i, k in enumerate(_list(where, "frame_skip", items))]
    if len(set(skips)) != len(skips):
        raise where.error("frame_skip", f"repeats a factor: {skips}")
    return skips


def parse_spec(data: Any, source: PathLike, base_dir: Optional[PathLike] = None) -> SweepSpec:
    """Checks the parsed YAML ``data`` of sweep file ``source`` and returns the spec; relative
    paths in it are relative to ``base_dir`` (default: the file's folder)."""
    source = Path(source)
    base = Path(base_dir) if base_dir is not None else source.resolve().parent
    where = _Where(str(source))
    if not isinstance(data, dict):
        raise where.error("", "expected a mapping with keys " + ", ".join(TOP_KEYS))
    data = _mapping(where, "", data, TOP_KEYS)
    for required in ("sequences", "variants"):
        if required not in data:
            raise where.error(required, "missing (required)")
    name = _str(where, "name", data["name"]) if "name" in data else source.stem
    base_config = None
    if data.get("base_config") is not None:
        base_config = _path(where, "base_config", data["base_config"], base, folder=False)
    evaluate = data.get("eval", True)
    if not isinstance(evaluate, bool):
        raise where.error("eval", f"must be true or false, got {evaluate!r}")
    return SweepSpec(
        path=source.resolve(), name=name, base_config=base_config, evaluate=evaluate,
        sequences=_sequences(where, data["sequences"], base),
        variants=_variants(where, data["variants"]),
        priors=_priors(where, data.get("priors"), base),
        frame_skips=_frame_skips(where, data.get("frame_skip")),
    )


def load_spec(path: PathLike) -> SweepSpec:
    """Reads and checks sweep file ``path`` (module docstring)."""
    from dags_slam import yamlio

    path = Path(path)
    if not path.is_file():
        raise SweepSpecError(f"sweep {path}: " + ("is not a file" if path.exists()
                                                   else "file not found"))
    data = yamlio.load_file(path, "sweep file", error=SweepSpecError)
    return parse_spec(data, path)


#: ``dags-slam sweep --example``: two short synth sequences x two variants, the generator's
#: ground-truth masks as the prior; runs as is (a few minutes on two cores).
EXAMPLE_YAML = """\
# dags-slam sweep file (docs/sweep.md). Run: dags-slam sweep example.yaml --out example-sweep
name: example
eval: true                 # rendered-map metrics (static PSNR) per cell
sequences:
  - synth: walking_xyz     # generator preset (dags-slam synth --list-presets)
    frames: 30
    size: 160x120
    seeds: [0, 1]          # one sequence per seed
variants:                  # name -> overrides on the run profile (sections of --config)
  full: {}
  no_backend:
    mapping: null          # the paper's "w/o backend"
priors:
  - source: gt-masks       # none | gt-masks | masks | seg-model
    corruption: none       # none | mild | severe
frame_skip: [1]
"""
