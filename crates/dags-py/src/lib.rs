//! Python bindings of the DAGS-SLAM engine (`dags_slam._core`).
//!
//! Thin wrappers: numpy arrays in and out, engine errors raised as `ValueError`, the GIL released
//! while Rust computes. One file per subsystem registers its functions here.

use pyo3::prelude::*;

mod classes;
mod config_tree;
mod errors;
mod geometry;
mod heap;
mod io;
mod mapping;
mod mp;
mod raster;
mod system;
mod tracking;
mod undistort;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    classes::register(m)?;
    geometry::register(m)?;
    io::register(m)?;
    mp::register(m)?;
    raster::register(m)?;
    system::register(m)?;
    tracking::register(m)?;
    undistort::register(m)?;
    Ok(())
}
