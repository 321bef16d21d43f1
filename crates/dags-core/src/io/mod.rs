//! Files the engine reads and writes itself (SPEC, File formats).
//!
//! [`ply`]: the Gaussian map in the INRIA 3DGS PLY layout (plus `motion_prob`) and plain
//! `x y z` point clouds (`static_cloud.ply`), through the `ply-rs-bw` crate.
//! [`png`]: sequence images (8-bit colour and grey, 16-bit depth and masks), through the
//! `png` crate.

pub mod ply;
pub mod png;

pub use self::png::{read_png, PngImage, PngSamples};

pub use ply::{
    read_gaussians_ply, read_points_ply, write_gaussians_ply, write_gaussians_ply_as,
    write_points_ply, write_points_ply_as, PlyEncoding,
};
