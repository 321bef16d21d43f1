//! What a model file declares, read from its ONNX protobuf as onnxruntime reports it to the
//! Python side (`io_signature`, `image_input`, `metadata_class_names`,
//! `coco_ids_for_classes`): inputs (initialisers excluded) and outputs with element type and
//! declared shape, the image input's layout and size, and the class table.

use std::path::Path;

use dags_core::mp::classes::COCO_CLASS_NAMES;
use tract_onnx::pb;

use crate::error::{EdgeError, EdgeResult};

/// A declared dimension: fixed (> 0) or dynamic (named, or unknown).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Dim {
    Fixed(usize),
    Dynamic(String),
}

impl std::fmt::Display for Dim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Dim::Fixed(v) => write!(f, "{v}"),
            Dim::Dynamic(s) if s.is_empty() => write!(f, "None"),
            Dim::Dynamic(s) => write!(f, "'{s}'"),
        }
    }
}

/// One declared input or output (`TensorInfo`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorInfo {
    pub name: String,
    /// Declared shape (empty when the file declares none).
    pub shape: Vec<Dim>,
    /// onnxruntime's type string, e.g. `tensor(float)`.
    pub dtype: String,
}

impl TensorInfo {
    pub fn rank(&self) -> usize {
        self.shape.len()
    }

    fn describe(&self) -> String {
        let dims: Vec<String> = self.shape.iter().map(|d| d.to_string()).collect();
        format!("{} [{}]", self.name, dims.join(", "))
    }
}

/// The declared inputs and outputs of a model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IoSignature {
    pub inputs: Vec<TensorInfo>,
    pub outputs: Vec<TensorInfo>,
}

fn elem_type_name(t: i32) -> String {
    let name = match t {
        1 => "float",
        2 => "uint8",
        3 => "int8",
        4 => "uint16",
        5 => "int16",
        6 => "int32",
        7 => "int64",
        8 => "string",
        9 => "bool",
        10 => "float16",
        11 => "double",
        12 => "uint32",
        13 => "uint64",
        14 => "complex64",
        15 => "complex128",
        16 => "bfloat16",
        _ => return format!("tensor(type {t})"),
    };
    format!("tensor({name})")
}

fn tensor_info(v: &pb::ValueInfoProto) -> TensorInfo {
    let mut shape = Vec::new();
    let mut dtype = "tensor(undefined)".to_string();
    if let Some(pb::type_proto::Value::TensorType(t)) =
        v.r#type.as_ref().and_then(|t| t.value.as_ref())
    {
        dtype = elem_type_name(t.elem_type);
        if let Some(s) = &t.shape {
            use pb::tensor_shape_proto::dimension::Value as D;
            shape = s
                .dim
                .iter()
                .map(|d| match &d.value {
                    Some(D::DimValue(v)) if *v > 0 => Dim::Fixed(*v as usize),
                    Some(D::DimValue(v)) => Dim::Dynamic(v.to_string()),
                    Some(D::DimParam(p)) => Dim::Dynamic(p.clone()),
                    None => Dim::Dynamic(String::new()),
                })
                .collect();
        }
    }
    TensorInfo {
        name: v.name.clone(),
        shape,
        dtype,
    }
}

impl IoSignature {
    /// The graph's inputs (minus initialisers, as onnxruntime lists them) and outputs.
    pub fn of(proto: &pb::ModelProto) -> Option<Self> {
        let graph = proto.graph.as_ref()?;
        let initialisers: std::collections::HashSet<&str> =
            graph.initializer.iter().map(|t| t.name.as_str()).collect();
        let inputs = graph
            .input
            .iter()
            .filter(|i| !initialisers.contains(i.name.as_str()))
            .map(tensor_info)
            .collect();
        let outputs = graph.output.iter().map(tensor_info).collect();
        Some(Self { inputs, outputs })
    }

    /// `describe_signature`: `inputs [images [1, 3, 320, 320]], outputs [...]`.
    pub fn describe(&self) -> String {
        let join = |v: &[TensorInfo]| {
            v.iter()
                .map(|t| t.describe())
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "inputs [{}], outputs [{}]",
            join(&self.inputs),
            join(&self.outputs)
        )
    }

    /// Output ranks, sorted (what `inspect_model_kind` looks at).
    pub fn output_ranks(&self) -> Vec<usize> {
        let mut r: Vec<usize> = self.outputs.iter().map(|o| o.rank()).collect();
        r.sort_unstable();
        r
    }
}

/// How a model takes its image: NCHW or NHWC, height, width (`ImageInput`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImageInput {
    pub name: String,
    pub channels_first: bool,
    pub height: usize,
    pub width: usize,
}

/// Check the model takes one float32 `(1, 3, H, W)` or `(1, H, W, 3)` image (batch 1 or
/// dynamic; a dynamic spatial size takes `default_size`), as `image_input`.
pub fn image_input(
    sig: &IoSignature,
    path: &Path,
    default_size: usize,
    family: &str,
) -> EdgeResult<ImageInput> {
    let err = |reason: String| EdgeError::model(path, reason);
    if sig.inputs.len() != 1 {
        let names: Vec<&str> = sig.inputs.iter().map(|t| t.name.as_str()).collect();
        let names = if names.is_empty() {
            "none".to_string()
        } else {
            names.join(", ")
        };
        return Err(err(format!(
            "{family} model expects one image input, got {} ({names})",
            sig.inputs.len()
        )));
    }
    let info = &sig.inputs[0];
    let shape_str = format!(
        "[{}]",
        info.shape
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if info.dtype != "tensor(float)" {
        return Err(err(format!(
            "{family} model expects a float32 image input, got {} of type {}",
            info.name, info.dtype
        )));
    }
    if info.rank() != 4 {
        return Err(err(format!(
            "{family} model expects a 4-D image input (1, 3, H, W), got {} with shape {shape_str}",
            info.name
        )));
    }
    if let Dim::Fixed(b) = info.shape[0] {
        if b != 1 {
            return Err(err(format!(
                "{family} model expects a batch axis of 1 on {}, got {shape_str}",
                info.name
            )));
        }
    }
    let (channels_first, hw) = if info.shape[1] == Dim::Fixed(3) {
        (true, &info.shape[2..4])
    } else if info.shape[3] == Dim::Fixed(3) {
        (false, &info.shape[1..3])
    } else {
        return Err(err(format!(
            "{family} model expects 3 colour channels (NCHW (1, 3, H, W) or NHWC (1, H, W, 3)), \
             got {} with shape {shape_str}",
            info.name
        )));
    };
    let size = |d: &Dim| match d {
        Dim::Fixed(v) => *v,
        Dim::Dynamic(_) => default_size,
    };
    Ok(ImageInput {
        name: info.name.clone(),
        channels_first,
        height: size(&hw[0]),
        width: size(&hw[1]),
    })
}

/// The model's metadata entry `key`, if present.
pub fn metadata<'a>(proto: &'a pb::ModelProto, key: &str) -> Option<&'a str> {
    proto
        .metadata_props
        .iter()
        .find(|e| e.key == key)
        .map(|e| e.value.as_str())
}

/// Class names from an ultralytics `names` metadata entry (a Python dict or list literal),
/// as `metadata_class_names`; None when absent or not such a literal.
pub fn metadata_class_names(raw: Option<&str>) -> Option<Vec<String>> {
    let raw = raw?.trim();
    if raw.is_empty() {
        return None;
    }
    let mut p = Literal {
        s: raw.as_bytes(),
        i: 0,
    };
    let value = p.value()?;
    p.skip_ws();
    if p.i != p.s.len() {
        return None;
    }
    match value {
        Lit::Dict(entries) => {
            // sorted(names): all keys of one comparable kind.
            let mut entries = entries;
            if entries.iter().all(|(k, _)| matches!(k, Lit::Int(_))) {
                entries.sort_by_key(|(k, _)| if let Lit::Int(v) = k { *v } else { 0 });
            } else if entries.iter().all(|(k, _)| matches!(k, Lit::Str(_))) {
                entries.sort_by(|(a, _), (b, _)| a.as_str().cmp(b.as_str()));
            } else {
                return None;
            }
            Some(
                entries
                    .into_iter()
                    .map(|(_, v)| v.to_python_str())
                    .collect(),
            )
        }
        Lit::List(items) => Some(items.into_iter().map(|v| v.to_python_str()).collect()),
        _ => None,
    }
}

/// Map a model's class indices to COCO ids (`coco_ids_for_classes`): without names the model
/// must have the 80 COCO classes in COCO order; with names, exactly as many as its output holds,
/// each a COCO class name.
pub fn coco_ids_for_classes(
    path: &Path,
    family: &str,
    num_classes: usize,
    names: Option<&[String]>,
) -> EdgeResult<Vec<i32>> {
    let coco = COCO_CLASS_NAMES.len();
    let Some(names) = names else {
        if num_classes != coco {
            return Err(EdgeError::model(
                path,
                format!(
                    "{family} model expects the {coco} COCO classes (or class names in its \
                     metadata), got {num_classes} classes and no names"
                ),
            ));
        }
        return Ok((0..coco as i32).collect());
    };
    if names.len() != num_classes {
        return Err(EdgeError::model(
            path,
            format!(
                "metadata names {} classes but the prediction tensor holds {num_classes}",
                names.len()
            ),
        ));
    }
    let unknown: Vec<&String> = names
        .iter()
        .filter(|n| !COCO_CLASS_NAMES.contains(&n.as_str()))
        .collect();
    if !unknown.is_empty() {
        let shown: Vec<String> = unknown.iter().take(5).map(|n| format!("'{n}'")).collect();
        return Err(EdgeError::model(
            path,
            format!(
                "{family} model expects COCO class names in its metadata, got {} that are not ({}{})",
                unknown.len(),
                shown.join(", "),
                if unknown.len() > 5 { ", ..." } else { "" }
            ),
        ));
    }
    Ok(names
        .iter()
        .filter_map(|n| {
            COCO_CLASS_NAMES
                .iter()
                .position(|c| c == n)
                .map(|k| k as i32)
        })
        .collect())
}

/// The Python literals a `names` entry holds: dicts, lists/tuples, strings, integers.
#[derive(Debug, Clone, PartialEq)]
enum Lit {
    Int(i64),
    Str(String),
    List(Vec<Lit>),
    Dict(Vec<(Lit, Lit)>),
}

impl Lit {
    fn as_str(&self) -> &str {
        if let Lit::Str(s) = self {
            s
        } else {
            ""
        }
    }

    /// `str(value)` for the values a names table holds.
    fn to_python_str(&self) -> String {
        match self {
            Lit::Int(v) => v.to_string(),
            Lit::Str(s) => s.clone(),
            Lit::List(_) | Lit::Dict(_) => format!("{self:?}"),
        }
    }
}

struct Literal<'a> {
    s: &'a [u8],
    i: usize,
}

impl Literal<'_> {
    fn skip_ws(&mut self) {
        while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
            self.i += 1;
        }
    }

    fn eat(&mut self, c: u8) -> bool {
        self.skip_ws();
        if self.s.get(self.i) == Some(&c) {
            self.i += 1;
            true
        } else {
            false
        }
    }

    fn value(&mut self) -> Option<Lit> {
        self.skip_ws();
        match *self.s.get(self.i)? {
            b'{' => {
                self.i += 1;
                let mut entries = Vec::new();
                loop {
                    if self.eat(b'}') {
                        return Some(Lit::Dict(entries));
                    }
                    let k = self.value()?;
                    if !self.eat(b':') {
                        return None;
                    }
                    let v = self.value()?;
                    entries.push((k, v));
                    if !self.eat(b',') {
                        return if self.eat(b'}') {
                            Some(Lit::Dict(entries))
                        } else {
                            None
                        };
                    }
                }
            }
            open @ (b'[' | b'(') => {
                let close = if open == b'[' { b']' } else { b')' };
                self.i += 1;
                let mut items = Vec::new();
                loop {
                    if self.eat(close) {
                        return Some(Lit::List(items));
                    }
                    items.push(self.value()?);
                    if !self.eat(b',') {
                        return if self.eat(close) {
                            Some(Lit::List(items))
                        } else {
                            None
                        };
                    }
                }
            }
            q @ (b'\'' | b'"') => {
                self.i += 1;
                let mut out = Vec::new();
                while let Some(&c) = self.s.get(self.i) {
                    self.i += 1;
                    if c == q {
                        return String::from_utf8(out).ok().map(Lit::Str);
                    }
                    if c == b'\\' {
                        let e = *self.s.get(self.i)?;
                        self.i += 1;
                        out.push(match e {
                            b'n' => b'\n',
                            b't' => b'\t',
                            b'\\' | b'\'' | b'"' => e,
                            _ => return None,
                        });
                    } else {
                        out.push(c);
                    }
                }
                None
            }
            b'-' | b'0'..=b'9' => {
                let start = self.i;
                self.i += 1;
                while self.s.get(self.i).is_some_and(|c| c.is_ascii_digit()) {
                    self.i += 1;
                }
                std::str::from_utf8(&self.s[start..self.i])
                    .ok()?
                    .parse()
                    .ok()
                    .map(Lit::Int)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ultralytics_names_dict_is_read_in_key_order() {
        let names = metadata_class_names(Some("{1: 'bicycle', 0: 'person', 2: \"car\"}")).unwrap();
        assert_eq!(names, vec!["person", "bicycle", "car"]);
        assert_eq!(
            metadata_class_names(Some("['a', 'b',]")).unwrap(),
            vec!["a", "b"]
        );
        assert_eq!(
            metadata_class_names(Some("('a', 3)")).unwrap(),
            vec!["a", "3"]
        );
        assert_eq!(metadata_class_names(Some("{0: 'a', 'x': 'b'}")), None);
        assert_eq!(metadata_class_names(Some("not a literal")), None);
        assert_eq!(metadata_class_names(Some("")), None);
        assert_eq!(metadata_class_names(None), None);
    }

    #[test]
    fn class_ids_map_by_name_or_need_the_coco_table() {
        let p = Path::new("m.onnx");
        assert_eq!(
            coco_ids_for_classes(p, "YOLOX", 80, None).unwrap().len(),
            80
        );
        assert!(coco_ids_for_classes(p, "YOLOX", 3, None).is_err());
        let names: Vec<String> = ["bus", "person"].iter().map(|s| s.to_string()).collect();
        assert_eq!(
            coco_ids_for_classes(p, "YOLO-seg", 2, Some(&names)).unwrap(),
            vec![5, 0]
        );
        assert!(coco_ids_for_classes(p, "YOLO-seg", 3, Some(&names)).is_err());
        let bad: Vec<String> = vec!["person".into(), "unicorn".into()];
        let e = coco_ids_for_classes(p, "YOLO-seg", 2, Some(&bad))
            .unwrap_err()
            .to_string();
        assert!(e.contains("'unicorn'"), "{e}");
    }

    fn info(name: &str, shape: &[Dim]) -> TensorInfo {
        TensorInfo {
            name: name.into(),
            shape: shape.to_vec(),
            dtype: "tensor(float)".into(),
        }
    }

    #[test]
    fn image_input_layouts_and_errors() {
        let p = Path::new("m.onnx");
        let f = Dim::Fixed;
        let sig = |shape: &[Dim]| IoSignature {
            inputs: vec![info("images", shape)],
            outputs: vec![],
        };
        let nchw = image_input(&sig(&[f(1), f(3), f(320), f(256)]), p, 640, "YOLO-seg").unwrap();
        assert_eq!(
            (nchw.channels_first, nchw.height, nchw.width),
            (true, 320, 256)
        );
        let nhwc = image_input(
            &sig(&[Dim::Dynamic("b".into()), f(416), f(416), f(3)]),
            p,
            640,
            "YOLOX",
        )
        .unwrap();
        assert!(!nhwc.channels_first);
        let dynamic = image_input(
            &sig(&[
                f(1),
                f(3),
                Dim::Dynamic("h".into()),
                Dim::Dynamic("w".into()),
            ]),
            p,
            416,
            "YOLOX",
        )
        .unwrap();
        assert_eq!((dynamic.height, dynamic.width), (416, 416));
        let e = image_input(&sig(&[f(1), f(4), f(32), f(32)]), p, 640, "YOLOX")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("m.onnx") && e.contains("3 colour channels"),
            "{e}"
        );
        assert!(image_input(&sig(&[f(2), f(3), f(32), f(32)]), p, 640, "YOLOX").is_err());
        assert!(image_input(&sig(&[f(3), f(32), f(32)]), p, 640, "YOLOX").is_err());
        let none = IoSignature {
            inputs: vec![],
            outputs: vec![],
        };
        assert!(image_input(&none, p, 640, "YOLOX")
            .unwrap_err()
            .to_string()
            .contains("(none)"));
    }
}
