//! The system's configuration as `dags-slam run` builds it (`dags_slam.system.SlamConfig`):
//! each subsystem's shipped defaults (`configs/<section>.yaml`, compiled into the binary),
//! the run profile `configs/slam.yaml` over them, then the user's `--config FILE`, each a YAML
//! mapping of sections `tracking` / `mp` / `map` / `mapping` / `system` whose fields are merged
//! into the section (nested mappings merged key by key) and read back through the section's
//! serde type and validation. `mapping: null` switches mapping off. Unknown sections and
//! fields are errors naming the file.

use std::path::Path;

use dags_core::map::MapConfig;
use dags_core::mapping::MappingConfig;
use dags_core::mp::MpConfig;
use dags_core::system::SystemConfig;
use dags_core::tracking::TrackingConfig;
use serde_norway::{Mapping, Value};

use crate::error::{EdgeError, EdgeResult};

pub const SECTIONS: [&str; 5] = ["tracking", "mp", "map", "mapping", "system"];

const TRACKING_YAML: &str = include_str!("../../../python/dags_slam/configs/tracking.yaml");
const MP_YAML: &str = include_str!("../../../python/dags_slam/configs/mp.yaml");
const MAP_YAML: &str = include_str!("../../../python/dags_slam/configs/map.yaml");
const MAPPING_YAML: &str = include_str!("../../../python/dags_slam/configs/mapping.yaml");
const SYSTEM_YAML: &str = include_str!("../../../python/dags_slam/configs/system.yaml");
const SLAM_YAML: &str = include_str!("../../../python/dags_slam/configs/slam.yaml");

/// Every subsystem's config (`mapping: None`: no mapping back-end).
#[derive(Debug, Clone)]
pub struct SlamConfig {
    pub tracking: TrackingConfig,
    pub mp: MpConfig,
    pub map: MapConfig,
    pub mapping: Option<MappingConfig>,
    pub system: SystemConfig,
}

impl SlamConfig {
    /// The shipped subsystem defaults.
    pub fn subsystem_defaults() -> EdgeResult<Self> {
        Ok(Self {
            tracking: TrackingConfig::from_yaml_str(TRACKING_YAML, "configs/tracking.yaml")?,
            mp: MpConfig::from_yaml_str(MP_YAML, "configs/mp.yaml")?,
            map: MapConfig::from_yaml_str(MAP_YAML, "configs/map.yaml")?,
            mapping: Some(MappingConfig::from_yaml_str(
                MAPPING_YAML,
                "configs/mapping.yaml",
            )?),
            system: SystemConfig::from_yaml_str(SYSTEM_YAML, "configs/system.yaml")?,
        })
    }

    /// The run profile: the defaults with `configs/slam.yaml` applied.
    pub fn run_profile() -> EdgeResult<Self> {
        let mut config = Self::subsystem_defaults()?;
        config.apply_yaml_str(SLAM_YAML, "configs/slam.yaml")?;
        Ok(config)
    }

    /// The run profile overridden by `path` (when given).
    pub fn from_file(path: Option<&Path>) -> EdgeResult<Self> {
        let mut config = Self::run_profile()?;
        if let Some(path) = path {
            let text = std::fs::read_to_string(path)
                .map_err(|e| EdgeError::file(path, format!("cannot read the config: {e}")))?;
            config.apply_yaml_str(&text, &path.display().to_string())?;
        }
        Ok(config)
    }

    /// Applies the sections of YAML `text` (from `origin`, named in errors).
    pub fn apply_yaml_str(&mut self, text: &str, origin: &str) -> EdgeResult<()> {
        let data: Value = serde_norway::from_str(text).map_err(|e| {
            EdgeError::invalid(format!("config {origin}"), format!("not valid YAML: {e}"))
        })?;
        let sections = match data {
            Value::Null => return Ok(()),
            Value::Mapping(m) => m,
            _ => {
                return Err(EdgeError::invalid(
                    format!("config {origin}"),
                    format!("expected a mapping of sections {SECTIONS:?}"),
                ))
            }
        };
        let mut unknown: Vec<String> = sections
            .keys()
            .map(key_name)
            .filter(|k| !SECTIONS.contains(&k.as_str()))
            .collect();
        unknown.sort();
        if !unknown.is_empty() {
            return Err(EdgeError::invalid(
                format!("config {origin}"),
                format!("unknown section(s) {unknown:?}; sections are {SECTIONS:?}"),
            ));
        }
        for (key, values) in sections {
            let section = key_name(&key);
            let label = format!("{origin} (section `{section}`)");
            if section == "mapping" && values.is_null() {
                self.mapping = None;
                continue;
            }
            let overrides = match values {
                Value::Null => continue,
                Value::Mapping(m) => m,
                _ => {
                    return Err(EdgeError::invalid(
                        format!("config {origin}"),
                        format!("section `{section}` must be a mapping"),
                    ))
                }
            };
            match section.as_str() {
                "tracking" => {
                    self.tracking = merged(&self.tracking.to_yaml_string()?, overrides, |t| {
                        TrackingConfig::from_yaml_str(t, &label)
                    })?
                }
                "mp" => {
                    self.mp = merged(&self.mp.to_yaml_string()?, overrides, |t| {
                        MpConfig::from_yaml_str(t, &label)
                    })?
                }
                "map" => {
                    self.map = merged(&self.map.to_yaml_string()?, overrides, |t| {
                        MapConfig::from_yaml_str(t, &label)
                    })?
                }
                "mapping" => {
                    let current = self.mapping.clone().unwrap_or_default();
                    self.mapping = Some(merged(&current.to_yaml_string()?, overrides, |t| {
                        MappingConfig::from_yaml_str(t, &label)
                    })?)
                }
                _ => {
                    self.system = merged(&self.system.to_yaml_string()?, overrides, |t| {
                        SystemConfig::from_yaml_str(t, &label)
                    })?
                }
            }
        }
        Ok(())
    }
}

fn key_name(key: &Value) -> String {
    match key {
        Value::String(s) => s.clone(),
        other => serde_norway::to_string(other)
            .map(|s| s.trim().to_string())
            .unwrap_or_default(),
    }
}

/// `current` (YAML text) with `overrides` merged in, parsed by `parse`.
fn merged<T>(
    current: &str,
    overrides: Mapping,
    parse: impl FnOnce(&str) -> dags_core::CoreResult<T>,
) -> EdgeResult<T> {
    let base: Value =
        serde_norway::from_str(current).map_err(|e| EdgeError::invalid("config", e.to_string()))?;
    let merged = merge(base, Value::Mapping(overrides));
    let text = serde_norway::to_string(&merged)
        .map_err(|e| EdgeError::invalid("config", e.to_string()))?;
    Ok(parse(&text)?)
}

fn merge(base: Value, over: Value) -> Value {
    match (base, over) {
        (Value::Mapping(mut b), Value::Mapping(o)) => {
            for (k, v) in o {
                let joined = match b.remove(&k) {
                    Some(old @ Value::Mapping(_)) if v.is_mapping() => merge(old, v),
                    _ => v,
                };
                b.insert(k, joined);
            }
            Value::Mapping(b)
        }
        (_, over) => over,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_run_profile_applies_slam_yaml_over_the_defaults() {
        let defaults = SlamConfig::subsystem_defaults().unwrap();
        let profile = SlamConfig::run_profile().unwrap();
        let mapping = profile.mapping.as_ref().unwrap();
        assert_eq!(mapping.iterations, 4);
        assert_eq!(mapping.downscale, 2);
        assert_ne!(
            defaults.mapping.as_ref().unwrap().iterations,
            mapping.iterations
        );
        assert_eq!(profile.map.seeding.stride, 8);
        // The profile's keyframe trigger; the rest of tracking keeps the defaults.
        assert_eq!(defaults.tracking.keyframe.min_tracked_ratio, 0.3);
        let mut profile_tracking = defaults.tracking.clone();
        profile_tracking.keyframe.min_tracked_ratio = 0.15;
        assert_eq!(profile.tracking, profile_tracking);
        // The profile paces deterministic mapping; the rest of the system section is default.
        assert_eq!(defaults.system.deterministic_iterations_per_frame, 0.0);
        assert_eq!(profile.system.deterministic_iterations_per_frame, 0.55);
        let mut paced_defaults = defaults.system.clone();
        paced_defaults.deterministic_iterations_per_frame = 0.55;
        assert_eq!(profile.system, paced_defaults);
    }

    #[test]
    fn nested_fields_merge_and_errors_name_the_origin() {
        let mut c = SlamConfig::run_profile().unwrap();
        let stride_before = c.map.seeding.stride;
        c.apply_yaml_str(
            "map:\n  seeding:\n    in_front_motion_prob: 0.5\n",
            "user.yaml",
        )
        .unwrap();
        assert_eq!(c.map.seeding.stride, stride_before);
        assert_eq!(c.map.seeding.in_front_motion_prob, 0.5);
        c.apply_yaml_str("mapping: null\nsystem:\n  mode: deterministic\n", "u.yaml")
            .unwrap();
        assert!(c.mapping.is_none());
        assert_eq!(
            c.system.mode,
            dags_core::system::ExecutionMode::Deterministic
        );
        let e = c
            .apply_yaml_str("trackin: {}\n", "bad.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.yaml") && e.contains("trackin"), "{e}");
        let e = c
            .apply_yaml_str("system:\n  max_mapping_qeue: 3\n", "typo.yaml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("typo.yaml") && e.contains("max_mapping_qeue"),
            "{e}"
        );
    }
}
