//! The system's own settings (`configs/system.yaml`): how the tracking, semantic and mapping
//! stages are scheduled ([`ExecutionMode`]) and how far the mapping thread may fall behind.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, CoreResult};

/// How the stages run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ExecutionMode {
    /// Tracking, semantic and mapping threads joined by channels: tracking goes on while a
    /// keyframe is segmented and mapped.
    #[default]
    Concurrent,
    /// The same stages one after the other in the caller's thread, each frame finished
    /// (segmentation, MP update, mapping) before the next is tracked: repeated runs give the
    /// same trajectory and map bit for bit.
    Deterministic,
}

/// Scheduling of the stages (defaults in `configs/system.yaml`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SystemConfig {
    pub mode: ExecutionMode,
    /// Keyframes waiting for the mapping thread at most (concurrent mode); tracking waits
    /// when a new keyframe would exceed it.
    pub max_mapping_queue: usize,
    /// Frames waiting for the tracking thread at most (concurrent mode); the caller's `push`
    /// waits past it.
    pub input_queue: usize,
    /// With another keyframe waiting, the mapping thread ends the current keyframe's
    /// iterations once this many are done (concurrent mode; 0 = never cut).
    pub backlog_iterations: usize,
    /// Concurrent mode: whether tracking waits for a keyframe's requested segmentation (and
    /// its MP update) before the next frame. Without it the semantic call overlaps tracking,
    /// and the frames tracked meanwhile read the new points' creation prior instead of M.
    pub wait_for_segmentation: bool,
}

impl Default for SystemConfig {
    fn default() -> Self {
        Self {
            mode: ExecutionMode::Concurrent,
            max_mapping_queue: 2,
            input_queue: 2,
            backlog_iterations: 2,
            wait_for_segmentation: true,
        }
    }
}

impl SystemConfig {
    /// Checks every value's range; errors name the field.
    pub fn validate(&self) -> CoreResult<()> {
        for (field, v) in [
            ("max_mapping_queue", self.max_mapping_queue),
            ("input_queue", self.input_queue),
        ] {
            if !(1..=64).contains(&v) {
                return Err(CoreError::InvalidParameter {
                    what: format!("system config field `{field}`"),
                    reason: format!("must be in 1..=64, got {v}"),
                });
            }
        }
        Ok(())
    }

    /// Parses and validates YAML text; `origin` names the source in errors.
    pub fn from_yaml_str(text: &str, origin: &str) -> CoreResult<Self> {
        let cfg: SystemConfig = crate::config_io::parse_yaml(text, "system config", origin)?;
        cfg.validate().map_err(|e| CoreError::InvalidParameter {
            what: format!("system config {origin}"),
            reason: e.to_string(),
        })?;
        Ok(cfg)
    }

    /// Reads and validates a YAML file.
    pub fn from_yaml_file(path: impl AsRef<Path>) -> CoreResult<Self> {
        let (text, origin) = crate::config_io::read_yaml_file(path.as_ref(), "system config")?;
        Self::from_yaml_str(&text, &origin)
    }

    /// The configuration as YAML text (all fields).
    pub fn to_yaml_string(&self) -> CoreResult<String> {
        crate::config_io::to_yaml(self, "system config")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_yaml_equals_the_defaults() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/system.yaml");
        assert_eq!(
            SystemConfig::from_yaml_file(path).unwrap(),
            SystemConfig::default()
        );
    }

    #[test]
    fn errors_name_the_source_and_field() {
        let e = SystemConfig::from_yaml_str("max_mapping_queue: 0\n", "s.yaml").unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("s.yaml") && s.contains("max_mapping_queue"),
            "{s}"
        );
        let e = SystemConfig::from_yaml_str("mode: parallel\n", "t").unwrap_err();
        assert!(e.to_string().contains("parallel"), "{e}");
        let e = SystemConfig::from_yaml_str("threads: 3\n", "u").unwrap_err();
        assert!(e.to_string().contains("threads"), "{e}");
    }
}
