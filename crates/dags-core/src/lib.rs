//! DAGS-SLAM engine core.
//!
//! Geometry (SO(3)/SE(3), pinhole camera, similarity alignment) lives in [`geometry`]; later
//! subsystems (Gaussian map, rasteriser, tracking, motion probability, scheduler, mapping) sit
//! beside it as modules of their own.

pub mod config_io;
pub mod error;
pub mod geometry;
pub mod io;
pub mod map;
pub mod mapping;
pub mod mp;
pub mod pipeline;
pub mod raster;
pub mod system;
pub mod tracking;

pub use error::{CoreError, CoreResult};
