//! YAML in and out for the subsystem configs (`TrackingConfig`, `MpConfig`, `MapConfig`):
//! parse errors name the config and its source, read errors the file. Each config adds its own
//! range validation on top.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{CoreError, CoreResult};

/// Parses YAML text into `T`; errors read "invalid `label` `origin`: …".
pub fn parse_yaml<T: DeserializeOwned>(text: &str, label: &str, origin: &str) -> CoreResult<T> {
    serde_norway::from_str(text).map_err(|e| CoreError::InvalidParameter {
        what: format!("{label} {origin}"),
        reason: e.to_string(),
    })
}

/// The text of a YAML file and its display name (the `origin` of [`parse_yaml`]).
pub fn read_yaml_file(path: &Path, label: &str) -> CoreResult<(String, String)> {
    let text = std::fs::read_to_string(path).map_err(|e| CoreError::InvalidParameter {
        what: format!("{label} file {}", path.display()),
        reason: e.to_string(),
    })?;
    Ok((text, path.display().to_string()))
}

/// `value` as YAML text.
pub fn to_yaml<T: Serialize>(value: &T, label: &str) -> CoreResult<String> {
    serde_norway::to_string(value).map_err(|e| CoreError::InvalidParameter {
        what: label.into(),
        reason: e.to_string(),
    })
}
