//! The COCO class table of the engine (`dags_core::mp::classes`): class names in detector
//! order, class ids by name and each class's motion group. μ per class comes from an
//! `MpConfig` (`MpConfig.class_prior`); Python keeps no copy of either table.

use dags_core::mp::classes::{coco_group, coco_id, coco_name, MotionGroup, COCO_CLASS_NAMES};
use pyo3::prelude::*;

/// The 80 COCO class names in YOLO's 0-based index order (person = 0).
#[pyfunction]
fn coco_class_names() -> Vec<&'static str> {
    COCO_CLASS_NAMES.to_vec()
}

/// The name of a 0-based COCO class id; None outside 0..80 (including −1).
#[pyfunction]
fn coco_class_name(class_id: i64) -> Option<&'static str> {
    i32::try_from(class_id).ok().and_then(coco_name)
}

/// The 0-based COCO id of an exact (lower-case) class name; None for other names.
#[pyfunction]
fn coco_class_id(name: &str) -> Option<i32> {
    coco_id(name)
}

/// The motion group of a 0-based COCO class id ("person", "animal", "vehicle", "hand_held",
/// "chair", "furniture": the μ fields of `MpConfig`'s `semantic`); None outside 0..80.
#[pyfunction]
fn coco_motion_group(class_id: i64) -> Option<&'static str> {
    i32::try_from(class_id)
        .ok()
        .and_then(coco_group)
        .map(MotionGroup::name)
}

/// Every motion group name, in table order.
#[pyfunction]
fn coco_motion_groups() -> Vec<&'static str> {
    MotionGroup::ALL.iter().map(|g| g.name()).collect()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(coco_class_names, m)?)?;
    m.add_function(wrap_pyfunction!(coco_class_name, m)?)?;
    m.add_function(wrap_pyfunction!(coco_class_id, m)?)?;
    m.add_function(wrap_pyfunction!(coco_motion_group, m)?)?;
    m.add_function(wrap_pyfunction!(coco_motion_groups, m)?)?;
    Ok(())
}
