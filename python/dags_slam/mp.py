"""Motion-probability engine and semantic-on-demand scheduler (paper §A, §B; SPEC, Motion
probability), from the Rust core.

- :class:`MpConfig`: every default of ``configs/mp.yaml``; ``MpConfig.from_yaml(path)``,
  ``cfg.get("temporal.alpha_min")``, ``cfg.set("scheduler.policy", "fixed_n")``,
  :func:`config_to_dict` / :func:`config_from_dict`.
- :class:`MpEngine`: per-Gaussian MP state (``motion_prob``, ``uncertainty``, ``alpha``,
  ``last_observation``, ``dynamic``) and ``update(...)`` once per keyframe on numpy arrays.
- :class:`MpScheduler`: ``decide(keyframe, u_bar, r_t, staleness=None)`` with a decision log and
  call count.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dags_slam import yamlio
from dags_slam._core import MpConfig, MpEngine, MpScheduler

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "mp.yaml"

__all__ = [
    "DEFAULT_CONFIG",
    "MpConfig",
    "MpEngine",
    "MpScheduler",
    "config_from_dict",
    "config_to_dict",
]


def config_to_dict(config: MpConfig) -> dict[str, Any]:
    """The whole configuration as a nested dict (YAML field names)."""
    return yamlio.loads(config.to_yaml(), "<MpConfig>")


def config_from_dict(values: dict[str, Any]) -> MpConfig:
    """A validated configuration from a (possibly partial) nested dict; missing fields keep the
    defaults. Raises ValueError naming an unknown or out-of-range field."""
    return MpConfig.from_yaml_str(yamlio.dumps(values))
