//! YAML parsed into the values `dags_slam.yamlio.loads` gives Python (PyYAML with the YAML 1.2
//! core schema), so that `intrinsics.yaml` is accepted, refused and reported alike.
//!
//! serde_norway parses the text; plain scalars it leaves as strings are resolved here by the
//! Python side's rules: `017` and `+017` are the integer 17 (serde_norway keeps a leading zero as
//! a string), `1e400` is the float inf. Quoted scalars stay strings. A plain scalar is told from a
//! quoted one by the byte after it in the source: a quoted scalar is followed by its closing
//! quote, a plain scalar never by a quote character (it would belong to the scalar). What still
//! differs: serde_norway reads `0b101`, `+0x1F`, `-0x1F`, `±0o17` as integers where Python keeps
//! strings, integers beyond i128 become floats, and PyYAML's `<<` merge keys are not expanded.
//! A repeated key keeps its first position and its last value, as a Python dict does.

use serde::de::{DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use std::fmt;

use super::pyfmt::{float_repr, str_repr};

/// A Python value as PyYAML builds it from YAML.
#[derive(Debug, Clone, PartialEq)]
pub enum PyValue {
    None,
    Bool(bool),
    Int(i128),
    Float(f64),
    Str(String),
    List(Vec<PyValue>),
    /// Keys in first-insertion order.
    Map(Vec<(PyValue, PyValue)>),
}

impl PyValue {
    /// Python's `repr()` of the value.
    pub fn repr(&self) -> String {
        match self {
            PyValue::None => "None".into(),
            PyValue::Bool(true) => "True".into(),
            PyValue::Bool(false) => "False".into(),
            PyValue::Int(v) => v.to_string(),
            PyValue::Float(v) => float_repr(*v),
            PyValue::Str(s) => str_repr(s),
            PyValue::List(items) => {
                let inner: Vec<String> = items.iter().map(PyValue::repr).collect();
                format!("[{}]", inner.join(", "))
            }
            PyValue::Map(pairs) => {
                let inner: Vec<String> = pairs
                    .iter()
                    .map(|(k, v)| format!("{}: {}", k.repr(), v.repr()))
                    .collect();
                format!("{{{}}}", inner.join(", "))
            }
        }
    }

    /// Python's `str()` of the value (`repr` except for strings, which are bare).
    pub fn py_str(&self) -> String {
        match self {
            PyValue::Str(s) => s.clone(),
            other => other.repr(),
        }
    }

    /// The value of `key` in a mapping.
    pub fn get(&self, key: &str) -> Option<&PyValue> {
        match self {
            PyValue::Map(pairs) => pairs
                .iter()
                .find(|(k, _)| matches!(k, PyValue::Str(s) if s == key))
                .map(|(_, v)| v),
            _ => None,
        }
    }
}

/// A parse error: the 1-based line (when known) and the parser's description.
#[derive(Debug, Clone, PartialEq)]
pub struct YamlError {
    pub line: Option<usize>,
    pub problem: String,
}

/// Parses `text` (one document; empty text is `None`).
pub fn loads(text: &str) -> Result<PyValue, YamlError> {
    let de = serde_norway::Deserializer::from_str(text);
    Seed { src: text }.deserialize(de).map_err(|err| {
        let message = err.to_string();
        let problem = match message.find(" at line ") {
            Some(i) => message[..i].to_string(),
            None => message,
        };
        YamlError {
            line: err.location().map(|l| l.line()),
            problem,
        }
    })
}

/// The value of a plain scalar serde_norway left as a string, by the YAML 1.2 core schema as
/// `dags_slam.yamlio` implements it.
fn resolve_plain(v: &str) -> PyValue {
    let digits = |s: &str, radix: u32| !s.is_empty() && s.chars().all(|c| c.is_digit(radix));
    let unsigned = v.strip_prefix(['-', '+']).unwrap_or(v);
    let int = if let Some(hex) = v.strip_prefix("0x").filter(|h| digits(h, 16)) {
        Some(i128::from_str_radix(hex, 16).ok())
    } else if let Some(oct) = v.strip_prefix("0o").filter(|o| digits(o, 8)) {
        Some(i128::from_str_radix(oct, 8).ok())
    } else if digits(unsigned, 10) {
        Some(v.parse::<i128>().ok())
    } else {
        None
    };
    match int {
        Some(Some(value)) => return PyValue::Int(value),
        Some(None) => {
            return v
                .parse::<f64>()
                .map_or_else(|_| PyValue::Str(v.to_string()), PyValue::Float)
        }
        None => {}
    }
    if is_core_float(v) {
        let lower = v
            .to_lowercase()
            .replace(".inf", "inf")
            .replace(".nan", "nan");
        if let Ok(value) = lower.parse::<f64>() {
            return PyValue::Float(value);
        }
    }
    PyValue::Str(v.to_string())
}

/// `dags_slam.yamlio._FLOAT`: `[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?`,
/// `[-+]?\.(inf|Inf|INF)`, `\.(nan|NaN|NAN)`.
fn is_core_float(v: &str) -> bool {
    if matches!(v, ".nan" | ".NaN" | ".NAN") {
        return true;
    }
    let s = v.strip_prefix(['-', '+']).unwrap_or(v);
    if matches!(s, ".inf" | ".Inf" | ".INF") {
        return true;
    }
    let (mantissa, exponent) = match s.find(['e', 'E']) {
        Some(i) => (&s[..i], Some(&s[i + 1..])),
        None => (s, None),
    };
    if let Some(e) = exponent {
        let e = e.strip_prefix(['-', '+']).unwrap_or(e);
        if e.is_empty() || !e.bytes().all(|b| b.is_ascii_digit()) {
            return false;
        }
    }
    let (int, frac) = match mantissa.split_once('.') {
        Some((i, f)) => (i, Some(f)),
        None => (mantissa, None),
    };
    let all_digits = |t: &str| t.bytes().all(|b| b.is_ascii_digit());
    match frac {
        None => !int.is_empty() && all_digits(int),
        Some(f) if int.is_empty() => !f.is_empty() && all_digits(f),
        Some(f) => all_digits(int) && all_digits(f),
    }
}

struct Seed<'s> {
    src: &'s str,
}

impl<'de> DeserializeSeed<'de> for Seed<'_> {
    type Value = PyValue;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<PyValue, D::Error> {
        deserializer.deserialize_any(ValueVisitor { src: self.src })
    }
}

struct ValueVisitor<'s> {
    src: &'s str,
}

impl<'de> Visitor<'de> for ValueVisitor<'_> {
    type Value = PyValue;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a YAML value")
    }

    fn visit_unit<E>(self) -> Result<PyValue, E> {
        Ok(PyValue::None)
    }

    fn visit_none<E>(self) -> Result<PyValue, E> {
        Ok(PyValue::None)
    }

    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<PyValue, D::Error> {
        Seed { src: self.src }.deserialize(d)
    }

    fn visit_bool<E>(self, v: bool) -> Result<PyValue, E> {
        Ok(PyValue::Bool(v))
    }

    fn visit_i64<E>(self, v: i64) -> Result<PyValue, E> {
        Ok(PyValue::Int(i128::from(v)))
    }

    fn visit_u64<E>(self, v: u64) -> Result<PyValue, E> {
        Ok(PyValue::Int(i128::from(v)))
    }

    fn visit_i128<E>(self, v: i128) -> Result<PyValue, E> {
        Ok(PyValue::Int(v))
    }

    fn visit_u128<E>(self, v: u128) -> Result<PyValue, E> {
        Ok(i128::try_from(v).map_or(PyValue::Float(v as f64), PyValue::Int))
    }

    fn visit_f64<E>(self, v: f64) -> Result<PyValue, E> {
        Ok(PyValue::Float(v))
    }

    fn visit_str<E>(self, v: &str) -> Result<PyValue, E> {
        // Not borrowed from the source: a quoted scalar with escapes, a block scalar or a
        // multi-line plain scalar (which contains a space and so is a string by either rule).
        Ok(PyValue::Str(v.to_string()))
    }

    fn visit_borrowed_str<E>(self, v: &'de str) -> Result<PyValue, E> {
        let start = (v.as_ptr() as usize).wrapping_sub(self.src.as_ptr() as usize);
        let within = start <= self.src.len() && start + v.len() <= self.src.len();
        let next = self.src.as_bytes().get(start + v.len());
        let plain = within && !matches!(next, Some(b'\'' | b'"'));
        Ok(if plain {
            resolve_plain(v)
        } else {
            PyValue::Str(v.to_string())
        })
    }

    fn visit_string<E>(self, v: String) -> Result<PyValue, E> {
        Ok(PyValue::Str(v))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<PyValue, A::Error> {
        let mut items = Vec::new();
        while let Some(item) = seq.next_element_seed(Seed { src: self.src })? {
            items.push(item);
        }
        Ok(PyValue::List(items))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<PyValue, A::Error> {
        let mut pairs: Vec<(PyValue, PyValue)> = Vec::new();
        while let Some(key) = map.next_key_seed(Seed { src: self.src })? {
            let value = map.next_value_seed(Seed { src: self.src })?;
            match pairs.iter_mut().find(|(k, _)| *k == key) {
                Some(pair) => pair.1 = value,
                None => pairs.push((key, value)),
            }
        }
        Ok(PyValue::Map(pairs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(text: &str) -> PyValue {
        loads(text).unwrap()
    }

    #[test]
    fn core_schema_like_python() {
        let v = map(concat!(
            "a: 017\nb: '017'\nc: \"1.5\"\nd: 1.0e12\ne: 1e-6\nf: .inf\ng: -.Inf\n",
            "h: 0x1F\ni: 0o17\nj: yes\nk: 1_000\nl: ~\nm:\nn: True\no: 1e400\np: +017\n",
            "q: .5\nr: \"\\x31\"\n",
        ));
        let get = |k: &str| v.get(k).cloned().unwrap();
        assert_eq!(get("a"), PyValue::Int(17));
        assert_eq!(get("b"), PyValue::Str("017".into()));
        assert_eq!(get("c"), PyValue::Str("1.5".into()));
        assert_eq!(get("d"), PyValue::Float(1.0e12));
        assert_eq!(get("e"), PyValue::Float(1e-6));
        assert_eq!(get("f"), PyValue::Float(f64::INFINITY));
        assert_eq!(get("g"), PyValue::Float(f64::NEG_INFINITY));
        assert_eq!(get("h"), PyValue::Int(31));
        assert_eq!(get("i"), PyValue::Int(15));
        assert_eq!(get("j"), PyValue::Str("yes".into()));
        assert_eq!(get("k"), PyValue::Str("1_000".into()));
        assert_eq!(get("l"), PyValue::None);
        assert_eq!(get("m"), PyValue::None);
        assert_eq!(get("n"), PyValue::Bool(true));
        assert_eq!(get("o"), PyValue::Float(f64::INFINITY));
        assert_eq!(get("p"), PyValue::Int(17));
        assert_eq!(get("q"), PyValue::Float(0.5));
        assert_eq!(get("r"), PyValue::Str("1".into()));
    }

    #[test]
    fn repr_like_python() {
        let v = map("x: [1, 2.5, 'a', null, true, {k: v}]\n");
        assert_eq!(v.repr(), "{'x': [1, 2.5, 'a', None, True, {'k': 'v'}]}");
        assert_eq!(map("").repr(), "None");
        assert_eq!(map("a: 1\na: 2\nb: 3\n").repr(), "{'a': 2, 'b': 3}");
    }

    #[test]
    fn parse_errors_have_a_line() {
        let err = loads("a: 1\nb: [1, 2\nc: 3\n").unwrap_err();
        assert!(err.line.is_some(), "{err:?}");
        assert!(!err.problem.contains(" at line "), "{err:?}");
    }
}
