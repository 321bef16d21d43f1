//! Dotted-path access to a serde configuration (`MpConfig`, `TrackingConfig`) from Python: the
//! config goes to a YAML value tree, one node is read or replaced, and the tree goes back
//! through serde and the config's own validation, so a binding never bypasses either.

use pyo3::exceptions::{PyKeyError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_norway::Value;

/// A YAML value as the Python object it reads as (dict, list, str, int, float, bool, None).
pub fn value_to_py(py: Python<'_>, v: &Value) -> PyResult<Py<PyAny>> {
    Ok(match v {
        Value::Null => py.None(),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any().unbind(),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_pyobject(py)?.into_any().unbind()
            } else {
                n.as_f64()
                    .unwrap_or(f64::NAN)
                    .into_pyobject(py)?
                    .into_any()
                    .unbind()
            }
        }
        Value::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        Value::Sequence(seq) => {
            let list = PyList::empty(py);
            for x in seq {
                list.append(value_to_py(py, x)?)?;
            }
            list.into_any().unbind()
        }
        Value::Mapping(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(value_to_py(py, k)?, value_to_py(py, x)?)?;
            }
            d.into_any().unbind()
        }
        Value::Tagged(t) => value_to_py(py, &t.value)?,
    })
}

/// A Python object as a YAML value; bool, int, float, str, dict and None only.
pub fn py_to_value(obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if let Ok(b) = obj.cast::<pyo3::types::PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if let Ok(i) = obj.extract::<i64>() {
        return Ok(Value::Number(i.into()));
    }
    if let Ok(f) = obj.extract::<f64>() {
        return Ok(Value::Number(f.into()));
    }
    if let Ok(s) = obj.extract::<String>() {
        return Ok(Value::String(s));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut m = serde_norway::Mapping::new();
        for (k, v) in d.iter() {
            m.insert(py_to_value(&k)?, py_to_value(&v)?);
        }
        return Ok(Value::Mapping(m));
    }
    Err(PyValueError::new_err(format!(
        "unsupported config value {obj}: use bool, int, float, str, dict or None"
    )))
}

/// The config as a YAML value tree; going through the text keeps f32 fields at their
/// shortest decimal form (0.05, not 0.05000000074505806).
pub fn tree<T: Serialize>(config: &T) -> PyResult<Value> {
    let text = serde_norway::to_string(config).map_err(|e| PyValueError::new_err(e.to_string()))?;
    serde_norway::from_str(&text).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The value at a dotted path (`"pose.use_motion_prob"`, or a section as a dict); KeyError
/// naming the path when there is none.
pub fn get_path<T: Serialize>(
    py: Python<'_>,
    config: &T,
    kind: &str,
    key: &str,
) -> PyResult<Py<PyAny>> {
    let tree = tree(config)?;
    let mut node = &tree;
    for part in key.split('.') {
        node = node
            .get(part)
            .ok_or_else(|| PyKeyError::new_err(format!("no {kind} field `{key}`")))?;
    }
    value_to_py(py, node)
}

/// `config` with the value at a dotted path replaced, deserialised and then checked by
/// `validate`. `map_prefix` names a map-valued section whose entries may be added
/// (`"semantic.class_overrides."`). ValueError naming the field on a wrong type, KeyError on
/// an unknown path.
pub fn set_path<T, V>(
    config: &T,
    kind: &str,
    key: &str,
    value: &Bound<'_, PyAny>,
    map_prefix: Option<&str>,
    validate: V,
) -> PyResult<T>
where
    T: Serialize + DeserializeOwned,
    V: FnOnce(&T) -> PyResult<()>,
{
    let mut tree = tree(config)?;
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = &mut tree;
    for (i, part) in parts.iter().enumerate() {
        let is_map_entry = i + 1 == parts.len()
            && node.as_mapping().is_some()
            && map_prefix.is_some_and(|p| key.starts_with(p));
        if is_map_entry {
            node.as_mapping_mut()
                .map(|m| m.insert(Value::String((*part).to_string()), Value::Null));
        }
        node = node
            .get_mut(*part)
            .ok_or_else(|| PyKeyError::new_err(format!("no {kind} field `{key}`")))?;
    }
    *node = py_to_value(value)?;
    let updated: T = serde_norway::from_value(tree)
        .map_err(|e| PyValueError::new_err(format!("invalid {kind} field `{key}`: {e}")))?;
    validate(&updated)?;
    Ok(updated)
}

/// The methods every serde config class shares: defaults, YAML in and out, dotted-path
/// get/set (validated), equality and repr. `$label` names the config in errors.
#[macro_export]
macro_rules! config_methods {
    ($py_type:ident, $core:ty, $label:literal, $name:literal) => {
        #[pymethods]
        impl $py_type {
            /// The defaults (identical to the shipped YAML).
            #[new]
            fn new() -> Self {
                Self {
                    inner: <$core>::default(),
                }
            }

            /// Reads and validates a YAML file (errors name the file and the field).
            #[staticmethod]
            fn from_yaml(path: std::path::PathBuf) -> PyResult<Self> {
                Ok(Self {
                    inner: <$core>::from_yaml_file(&path).map_err($crate::errors::to_py)?,
                })
            }

            /// Parses and validates YAML text; `origin` names the source in errors.
            #[staticmethod]
            #[pyo3(signature = (text, origin = "<string>"))]
            fn from_yaml_str(text: &str, origin: &str) -> PyResult<Self> {
                Ok(Self {
                    inner: <$core>::from_yaml_str(text, origin).map_err($crate::errors::to_py)?,
                })
            }

            /// The whole configuration as YAML text.
            fn to_yaml(&self) -> PyResult<String> {
                self.inner.to_yaml_string().map_err($crate::errors::to_py)
            }

            /// The value at a dotted path.
            fn get(&self, py: Python<'_>, key: &str) -> PyResult<Py<PyAny>> {
                $crate::config_tree::get_path(py, &self.inner, $label, key)
            }

            /// Sets the value at a dotted path; the result is validated.
            fn set(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
                self.inner = $crate::config_tree::set_path(
                    &self.inner,
                    $label,
                    key,
                    value,
                    None,
                    |c: &$core| c.validate().map_err($crate::errors::to_py),
                )?;
                Ok(())
            }

            fn __eq__(&self, other: &Self) -> bool {
                self.inner == other.inner
            }

            fn __repr__(&self) -> String {
                format!(concat!($name, "({:?})"), self.inner)
            }
        }
    };
}
