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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// Deterministic mode: the mapping iterations per tracked frame that the concurrent runner
    /// reaches on the machine being modelled (0 = off: every keyframe maps all of
    /// `mapping.iterations`). With it, a keyframe maps round(rate × frames tracked since the
    /// previous keyframe) iterations, at least `backlog_iterations` and at most
    /// `mapping.iterations`: the budget the concurrent back-log rule leaves a keyframe when
    /// mapping sets the pace. With `backlog_iterations` 0 (the concurrent runner never cuts)
    /// there is no pacing either.
    pub deterministic_iterations_per_frame: f64,
}

impl Default for SystemConfig {
    fn default() -> Self {
        Self {
            mode: ExecutionMode::Concurrent,
            max_mapping_queue: 2,
            input_queue: 2,
            backlog_iterations: 2,
            wait_for_segmentation: true,
            deterministic_iterations_per_frame: 0.0,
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
        let rate = self.deterministic_iterations_per_frame;
        if !(rate.is_finite() && (0.0..=1000.0).contains(&rate)) {
            return Err(CoreError::InvalidParameter {
                what: "system config field `deterministic_iterations_per_frame`".into(),
                reason: format!("must be finite and in 0..=1000, got {rate}"),
            });
        }
        Ok(())
    }

    /// The iterations a keyframe maps in deterministic mode, `frames_since_previous` tracked
    /// frames after the previous keyframe (None for the first), of `iterations` configured.
    pub fn deterministic_iterations(
        &self,
        iterations: usize,
        frames_since_previous: Option<usize>,
    ) -> usize {
        let rate = self.deterministic_iterations_per_frame;
        match frames_since_previous {
            // backlog_iterations 0: the concurrent runner never cuts a keyframe.
            Some(gap) if rate > 0.0 && self.backlog_iterations > 0 => {
                let paced = (rate * gap as f64).round() as usize;
                paced.max(self.backlog_iterations).min(iterations)
            }
            _ => iterations,
        }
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
        let e = SystemConfig::from_yaml_str("deterministic_iterations_per_frame: -1\n", "v")
            .unwrap_err();
        assert!(
            e.to_string().contains("deterministic_iterations_per_frame"),
            "{e}"
        );
        let e = SystemConfig::from_yaml_str("deterministic_iterations_per_frame: .nan\n", "w")
            .unwrap_err();
        assert!(
            e.to_string().contains("deterministic_iterations_per_frame"),
            "{e}"
        );
    }

    #[test]
    fn paced_iterations_follow_the_keyframe_gap_within_the_backlog_floor_and_the_budget() {
        let off = SystemConfig::default();
        assert_eq!(off.deterministic_iterations(4, Some(1)), 4);
        let paced = SystemConfig {
            deterministic_iterations_per_frame: 0.55,
            ..SystemConfig::default()
        };
        // The first keyframe has no gap: the whole budget.
        assert_eq!(paced.deterministic_iterations(4, None), 4);
        // 0.55 × gap rounded: 1 → 0.55 → 1, floored at backlog_iterations (2).
        assert_eq!(paced.deterministic_iterations(4, Some(1)), 2);
        assert_eq!(paced.deterministic_iterations(4, Some(5)), 3); // 2.75
        assert_eq!(paced.deterministic_iterations(4, Some(7)), 4); // 3.85
        assert_eq!(paced.deterministic_iterations(4, Some(40)), 4); // capped at the budget
                                                                    // A budget below the back-log floor stays the budget.
        assert_eq!(paced.deterministic_iterations(1, Some(9)), 1);
        // No back-log cut in the modelled runner: no pacing either.
        let never_cut = SystemConfig {
            backlog_iterations: 0,
            ..paced
        };
        assert_eq!(never_cut.deterministic_iterations(4, Some(1)), 4);
    }
}
