//! Corrupted instance priors (paper §Robustness; `dags_slam.semantics.corruption`): the
//! presets and the per-call rule after the delay: dropout, one uniform draw per instance in
//! result order from numpy's `default_rng(seed)` stream ([`super::rng`]), kept when the draw
//! is at least p; then dilation (r > 0) or erosion (r < 0) of each kept mask, its box
//! recomputed, a mask eroded away dropping its instance. The delay (frame t gets frame
//! t − d's instances) is applied by [`super::source::SequenceSegmenter`], which reads the
//! earlier frame.

use crate::error::{EdgeError, EdgeResult};
use crate::instances::{mask_box, Instance, Instances};

use super::morph::morph_mask;
use super::rng::NumpyRng;

/// Corruption strengths (the presets of `--prior-corruption`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorruptionConfig {
    /// Signed: negative erodes.
    pub dilation_px: i32,
    pub dropout: f64,
    pub delay: usize,
    pub seed: u64,
}

/// Preset names, as `--prior-corruption` accepts them.
pub const PRESETS: [&str; 3] = ["none", "mild", "severe"];

impl CorruptionConfig {
    /// `none`: dilation 0, dropout 0, delay 0; `mild`: +5 px, 0.10, 1 frame; `severe`: +15 px,
    /// 0.30, 3 frames.
    pub fn preset(name: &str, seed: u64) -> EdgeResult<Self> {
        let (dilation_px, dropout, delay) = match name.trim().to_lowercase().as_str() {
            "none" => (0, 0.0, 0),
            "mild" => (5, 0.10, 1),
            "severe" => (15, 0.30, 3),
            other => {
                return Err(EdgeError::invalid(
                    "--prior-corruption",
                    format!("unknown preset {other:?} (known: {})", PRESETS.join(", ")),
                ))
            }
        };
        Ok(Self {
            dilation_px,
            dropout,
            delay,
            seed,
        })
    }

    pub fn is_identity(&self) -> bool {
        self.dilation_px == 0 && self.dropout == 0.0 && self.delay == 0
    }
}

/// Dropout and dilation/erosion with one random stream per run (module header).
#[derive(Debug, Clone)]
pub struct Corruption {
    pub config: CorruptionConfig,
    rng: NumpyRng,
}

impl Corruption {
    pub fn new(config: CorruptionConfig) -> Self {
        Self {
            rng: NumpyRng::new(config.seed),
            config,
        }
    }

    /// The delayed source's instances corrupted for this call.
    pub fn apply(&mut self, source: Instances) -> Instances {
        let (w, h) = (source.width, source.height);
        let mut out = Vec::with_capacity(source.items.len());
        let keep: Vec<bool> = (0..source.items.len())
            .map(|_| self.rng.random() >= self.config.dropout)
            .collect();
        for (inst, kept) in source.items.into_iter().zip(keep) {
            if !kept {
                continue;
            }
            if self.config.dilation_px == 0 {
                out.push(inst);
                continue;
            }
            let mask = morph_mask(&inst.mask, w, h, self.config.dilation_px);
            if !mask.iter().any(|&m| m) {
                continue;
            }
            let bbox = mask_box(&mask, w, h);
            out.push(Instance { mask, bbox, ..inst });
        }
        Instances {
            width: w,
            height: h,
            items: out,
        }
    }
}
