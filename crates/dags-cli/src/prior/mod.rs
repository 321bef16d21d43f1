//! Instance priors without Python: stored masks ([`masks`]), models through tract
//! ([`crate::model`]), the corrupted-prior protocol ([`corruption`]) and the engine's
//! [`dags_core::system::Segmenter`] over a sequence ([`source`]).
pub mod corruption;
pub mod masks;
pub mod morph;
pub mod rng;
pub mod source;

pub use corruption::{Corruption, CorruptionConfig};
pub use masks::MaskFolder;
pub use source::{PriorSource, SequenceSegmenter};
