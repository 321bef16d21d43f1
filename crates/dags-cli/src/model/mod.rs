//! Instance priors from ONNX models, run by tract without Python: YOLO-seg exports (masks
//! from prototypes) and YOLOX-layout detectors (box masks, refined by depth when given).
//!
//! The rules are the Python backends' (`dags_slam.semantics.yolo_seg`, `.detector`,
//! `.depth_refine`, `.onnx_runtime`, `.factory`), module by module: [`signature`] reads the
//! declared inputs/outputs and class table, [`letterbox`](mod@letterbox) and [`resize`] prepare the image as
//! OpenCV does, [`yolo_seg`] and [`yolox`] decode, [`nms`] suppresses, [`depth_refine`] turns a
//! box and depth into a mask, [`checks`] rejects implausible outputs, [`config`] holds the
//! defaults (read from the Python package's `semantics.yaml`). Every model problem is an
//! [`EdgeError::Model`] naming the file.
//!
//! tract runs the model with its input fixed to the declared size, optimised; one rewrite
//! keeps tract from fusing `DequantizeLinear → Softmax → QuantizeLinear` into its quantized
//! softmax, which ignores the output zero point (`keep_float_softmax`). Against onnxruntime:
//! YOLOX-Nano (float) boxes agree at IoU ≥ 0.9999 on the shared photos; the int8 YOLOv8n-seg
//! agrees to within one quantisation step of its box output (tract's and onnxruntime's float
//! convolutions sum in different orders, so a few int8 activations round the other way and the
//! differences accumulate through the 900-node QDQ graph).

pub mod checks;
pub mod config;
pub mod depth_refine;
pub mod letterbox;
pub mod nms;
pub mod resize;
pub mod signature;
pub mod yolo_seg;
pub mod yolox;

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use dags_core::mp::classes::COCO_CLASS_NAMES;
use tract_onnx::prelude::*;

use crate::error::{EdgeError, EdgeResult};
use crate::instances::{Instance, Instances};
use config::{DepthRefineConfig, SemanticsDefaults};
use letterbox::{letterbox, to_tensor, TensorLayout, PAD_VALUE};
use signature::{image_input, ImageInput, IoSignature};
use yolo_seg::YoloSegDecoder;
use yolox::YoloxDecoder;

/// The `--seg-backend` values.
pub const BACKENDS: [&str; 3] = ["auto", "yolo-seg", "detector"];

/// Which decoder a model takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// Ultralytics-style segmentation export: prediction + mask prototypes.
    YoloSeg,
    /// YOLOX-layout detect-only model: one `(1, N, 5 + classes)` output.
    Detector,
}

impl ModelKind {
    /// The Python side's name (`"yolo-seg"`, `"detector"`).
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::YoloSeg => "yolo-seg",
            ModelKind::Detector => "detector",
        }
    }

    /// From the output layout (`inspect_model_kind`): ranks `[3, 4]` → YOLO-seg, `[3]` →
    /// detector.
    pub fn from_signature(sig: &IoSignature, path: &Path) -> EdgeResult<Self> {
        match sig.output_ranks().as_slice() {
            [3, 4] => Ok(ModelKind::YoloSeg),
            [3] => Ok(ModelKind::Detector),
            _ => Err(EdgeError::model(
                path,
                format!(
                    "neither a YOLO-seg export (prediction + prototypes) nor a YOLOX-layout detector \
                     (one (1, N, 5 + classes) output): {}",
                    sig.describe()
                ),
            )),
        }
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One output tensor of a run, as f32 in row-major order.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// Read and decode an ONNX file; ModelError for a missing, empty or undecodable file.
pub fn read_model_proto(path: &Path) -> EdgeResult<tract_onnx::pb::ModelProto> {
    if !path.is_file() {
        return Err(EdgeError::model(path, "file not found"));
    }
    let size = std::fs::metadata(path)
        .map(|m| m.len())
        .map_err(|e| EdgeError::model(path, e))?;
    if size == 0 {
        return Err(EdgeError::model(
            path,
            "is not a loadable ONNX model: the file is empty",
        ));
    }
    let proto = tract_onnx::onnx()
        .proto_model_for_path(path)
        .map_err(|e| EdgeError::model(path, format!("is not a loadable ONNX model: {e:#}")))?;
    if proto.graph.is_none() {
        return Err(EdgeError::model(
            path,
            "is not a loadable ONNX model: it holds no graph",
        ));
    }
    Ok(proto)
}

/// The model kind a file's output layout says (`inspect_model_kind`).
pub fn inspect_model_kind(path: &Path) -> EdgeResult<ModelKind> {
    let proto = read_model_proto(path)?;
    let sig = IoSignature::of(&proto).ok_or_else(|| EdgeError::model(path, "holds no graph"))?;
    ModelKind::from_signature(&sig, path)
}

/// Pixels `(u, v)` with `x1 ≤ u < x2`, `y1 ≤ v < y2` of a `w` × `h` frame (`box_crop_mask`).
pub fn box_crop_mask(w: usize, h: usize, bbox: [f64; 4]) -> Vec<bool> {
    let (u0, u1) = yolo_seg::box_span(bbox[0], bbox[2], w);
    let (v0, v1) = yolo_seg::box_span(bbox[1], bbox[3], h);
    let mut mask = vec![false; w * h];
    for v in v0..v1 {
        mask[v * w + u0..v * w + u1]
            .iter_mut()
            .for_each(|m| *m = true);
    }
    mask
}

enum Decoder {
    YoloSeg(Box<YoloSegDecoder>),
    Detector(Box<YoloxDecoder>),
}

/// A model file opened with tract, with its decoder (the Python `make_model_segmenter`).
pub struct ModelSegmenter {
    path: PathBuf,
    kind: ModelKind,
    input: ImageInput,
    decoder: Decoder,
    refine: Option<DepthRefineConfig>,
    model_class_names: Vec<String>,
    /// Outputs the file declares (the plan may carry extra ones, see [`keep_float_softmax`]).
    outputs_declared: usize,
    state: TypedSimpleState,
}

impl std::fmt::Debug for ModelSegmenter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelSegmenter")
            .field("path", &self.path)
            .field("kind", &self.kind)
            .field("input", &self.input)
            .finish_non_exhaustive()
    }
}

/// Check a confidence threshold: a finite number in [0, 1].
pub fn check_conf(conf: f64) -> EdgeResult<f64> {
    if conf.is_finite() && (0.0..=1.0).contains(&conf) {
        Ok(conf)
    } else {
        Err(EdgeError::invalid(
            "conf",
            format!("must be a finite number in [0, 1], got {conf}"),
        ))
    }
}

impl ModelSegmenter {
    /// Open `path` with the defaults of semantics.yaml; `backend` is `auto` (decided from the
    /// output layout), `yolo-seg` or `detector`; `conf` the confidence threshold in [0, 1].
    pub fn open(path: &Path, backend: &str, conf: f64) -> EdgeResult<Self> {
        Self::open_with(path, backend, conf, &SemanticsDefaults::builtin()?)
    }

    /// [`ModelSegmenter::open`] with explicit defaults (IoU, max detections, depth refinement).
    pub fn open_with(
        path: &Path,
        backend: &str,
        conf: f64,
        defaults: &SemanticsDefaults,
    ) -> EdgeResult<Self> {
        if !BACKENDS.contains(&backend) {
            return Err(EdgeError::invalid(
                "seg backend",
                format!(
                    "unknown segmentation backend {backend:?} (known: {})",
                    BACKENDS.join(", ")
                ),
            ));
        }
        let conf = check_conf(conf)?;
        let proto = read_model_proto(path)?;
        let sig =
            IoSignature::of(&proto).ok_or_else(|| EdgeError::model(path, "holds no graph"))?;
        let kind = match backend {
            "yolo-seg" => ModelKind::YoloSeg,
            "detector" => ModelKind::Detector,
            _ => ModelKind::from_signature(&sig, path)?,
        };
        let input = match kind {
            ModelKind::YoloSeg => {
                let input = image_input(&sig, path, 640, yolo_seg::FAMILY)?;
                yolo_seg::outputs_by_rank(&sig, path)?;
                input
            }
            ModelKind::Detector => {
                let input = image_input(&sig, path, 416, yolox::FAMILY)?;
                yolox::single_output(&sig, path)?;
                input
            }
        };
        let mut state = build_plan(&proto, path, &input)?;
        let probe_image = vec![PAD_VALUE; input.width * input.height * 3];
        let layout = tensor_layout(kind, &input);
        let probe = run(
            &mut state,
            path,
            &input,
            sig.outputs.len(),
            to_tensor(&probe_image, input.width, input.height, layout),
        )?;
        let (decoder, model_class_names) = match kind {
            ModelKind::YoloSeg => {
                let (pi, qi) = yolo_seg::outputs_by_rank(&sig, path)?;
                let layout =
                    yolo_seg::inspect_seg_layout(&sig, path, &probe[pi].shape, &probe[qi].shape)?;
                let names = signature::metadata_class_names(signature::metadata(&proto, "names"));
                let coco_ids = signature::coco_ids_for_classes(
                    path,
                    yolo_seg::FAMILY,
                    layout.num_classes,
                    names.as_deref(),
                )?;
                let decoder = YoloSegDecoder::new(
                    path,
                    layout,
                    input.clone(),
                    coco_ids,
                    conf,
                    defaults.yolo_seg.clone(),
                    &probe,
                )?;
                let names = names
                    .unwrap_or_else(|| COCO_CLASS_NAMES.iter().map(|s| s.to_string()).collect());
                (Decoder::YoloSeg(Box::new(decoder)), names)
            }
            ModelKind::Detector => {
                let decoder = YoloxDecoder::new(
                    path,
                    &sig,
                    input.clone(),
                    conf,
                    defaults.detector.clone(),
                    &probe,
                )?;
                let names = COCO_CLASS_NAMES.iter().map(|s| s.to_string()).collect();
                (Decoder::Detector(Box::new(decoder)), names)
            }
        };
        Ok(Self {
            path: path.to_path_buf(),
            kind,
            input,
            decoder,
            refine: Some(defaults.depth_refine.clone()),
            model_class_names,
            outputs_declared: sig.outputs.len(),
            state,
        })
    }

    pub fn kind(&self) -> ModelKind {
        self.kind
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Model input width and height.
    pub fn input_size(&self) -> (usize, usize) {
        (self.input.width, self.input.height)
    }

    /// Names of the class ids instances carry: the COCO table (`class_names`).
    pub fn class_names(&self) -> &'static [&'static str] {
        &COCO_CLASS_NAMES
    }

    /// The model's own class names, in its order (`model_class_names`).
    pub fn model_class_names(&self) -> &[String] {
        &self.model_class_names
    }

    /// Depth-refinement settings of the detector (None: box masks even with depth).
    pub fn set_depth_refine(&mut self, refine: Option<DepthRefineConfig>) {
        self.refine = refine;
    }

    /// Instances of one frame: `rgb` row-major `height × width × 3` RGB, `depth` in metres
    /// (0 = missing; NaN, inf and negatives count as missing), used only by the detector's
    /// depth refinement. Most confident first.
    pub fn segment(
        &mut self,
        rgb: &[u8],
        depth: Option<&[f32]>,
        width: usize,
        height: usize,
    ) -> EdgeResult<Instances> {
        let (w, h) = (width, height);
        if w == 0 || h == 0 || rgb.len() != w * h * 3 {
            return Err(EdgeError::invalid(
                "rgb",
                format!("{} bytes is not a non-empty {w}x{h}x3 frame", rgb.len()),
            ));
        }
        let depth: Option<Cow<[f32]>> = match depth {
            None => None,
            Some(d) if d.len() != w * h => {
                return Err(EdgeError::invalid(
                    "depth",
                    format!("{} values do not match the {w}x{h} rgb frame", d.len()),
                ))
            }
            Some(d) if d.iter().all(|v| v.is_finite() && *v >= 0.0) => Some(Cow::Borrowed(d)),
            Some(d) => Some(Cow::Owned(
                d.iter()
                    .map(|&v| if v.is_finite() && v >= 0.0 { v } else { 0.0 })
                    .collect(),
            )),
        };
        let layout = tensor_layout(self.kind, &self.input);
        let (iw, ih) = (self.input.width, self.input.height);
        // YOLO-seg letterboxes centred with area resizing; YOLOX top-left, bilinear.
        let yolo = matches!(self.decoder, Decoder::YoloSeg(_));
        let (image, lb) = letterbox(rgb, w, h, iw, ih, yolo, yolo)?;
        let outputs = run(
            &mut self.state,
            &self.path,
            &self.input,
            self.outputs_declared,
            to_tensor(&image, iw, ih, layout),
        )?;
        let items = match &self.decoder {
            Decoder::YoloSeg(dec) => dec.decode(&outputs, &lb, w, h)?,
            Decoder::Detector(dec) => {
                let det = dec.detect(&outputs, &lb, w, h)?;
                let mut claimed = vec![false; w * h];
                let mut items = Vec::with_capacity(det.boxes.len());
                for ((&bbox, &class_id), &confidence) in
                    det.boxes.iter().zip(&det.class_ids).zip(&det.confidence)
                {
                    let mask = match (&depth, &self.refine) {
                        (Some(d), Some(cfg)) => {
                            let (mask, _) =
                                depth_refine::refine_box_mask(d, w, h, bbox, cfg, Some(&claimed))?;
                            for (c, &m) in claimed.iter_mut().zip(&mask) {
                                *c |= m;
                            }
                            mask
                        }
                        _ => box_crop_mask(w, h, bbox),
                    };
                    items.push(Instance {
                        mask,
                        class_id,
                        confidence,
                        bbox,
                        instance_id: -1,
                    });
                }
                items
            }
        };
        Ok(Instances {
            width: w,
            height: h,
            items,
        })
    }
}

fn tensor_layout(kind: ModelKind, input: &ImageInput) -> TensorLayout {
    match kind {
        // RGB 0-1
        ModelKind::YoloSeg => TensorLayout {
            channels_first: input.channels_first,
            scale01: true,
            swap_rb: false,
        },
        // BGR 0-255
        ModelKind::Detector => TensorLayout {
            channels_first: input.channels_first,
            scale01: false,
            swap_rb: true,
        },
    }
}

fn input_shape(input: &ImageInput) -> [usize; 4] {
    if input.channels_first {
        [1, 3, input.height, input.width]
    } else {
        [1, input.height, input.width, 3]
    }
}

/// A copy of the model in which every `DequantizeLinear → Softmax` keeps its float softmax.
///
/// tract 0.23.10's declutter rewrites a `DequantizeLinear → Softmax → QuantizeLinear` chain
/// into a quantized softmax whose kernel ignores the output zero point
/// (`tract-core/src/ops/nn/softmax`, `softmax_quant_inner`), which saturates the int8 DFL
/// softmax of the YOLOv8n-seg export (zero point −128) and wrecks every box. The rewrite only
/// fires when the `DequantizeLinear` has a single consumer, so each such one gets a second,
/// cheap consumer (`Neg`, exposed as an extra graph output that [`run`] drops). The float
/// softmax computes what onnxruntime computes (dequantize, softmax, quantize).
fn keep_float_softmax(proto: &tract_onnx::pb::ModelProto) -> tract_onnx::pb::ModelProto {
    use tract_onnx::pb::{NodeProto, ValueInfoProto};
    let mut proto = proto.clone();
    let Some(graph) = proto.graph.as_mut() else {
        return proto;
    };
    let dequantized: std::collections::HashSet<String> = graph
        .node
        .iter()
        .filter(|n| n.op_type == "DequantizeLinear")
        .flat_map(|n| n.output.iter().cloned())
        .collect();
    let mut guarded = std::collections::HashSet::new();
    let mut extra = Vec::new();
    for node in &graph.node {
        let Some(input) = node.input.first() else {
            continue;
        };
        if node.op_type == "Softmax" && dequantized.contains(input) && guarded.insert(input.clone())
        {
            let name = format!("{input}__dags_keep_float_softmax");
            extra.push(NodeProto {
                op_type: "Neg".into(),
                name: name.clone(),
                input: vec![input.clone()],
                output: vec![name],
                ..Default::default()
            });
        }
    }
    for node in extra {
        graph.output.push(ValueInfoProto {
            name: node.output[0].clone(),
            ..Default::default()
        });
        graph.node.push(node);
    }
    proto
}

/// tract plan for the model with its input fixed to `input`, optimised, ready to run.
fn build_plan(
    proto: &tract_onnx::pb::ModelProto,
    path: &Path,
    input: &ImageInput,
) -> EdgeResult<TypedSimpleState> {
    let fail = |e: TractError| EdgeError::model(path, format!("tract cannot load it: {e:#}"));
    let dir = path.parent().and_then(|p| p.to_str());
    let parsed = tract_onnx::onnx()
        .parse(&keep_float_softmax(proto), dir)
        .map_err(fail)?;
    if !parsed.unresolved_inputs.is_empty() {
        return Err(EdgeError::model(
            path,
            format!(
                "tract cannot load it: unresolved inputs {:?}",
                parsed.unresolved_inputs
            ),
        ));
    }
    let plan = parsed
        .model
        .with_input_fact(0, f32::fact(input_shape(input)).into())
        .and_then(|m| m.into_optimized())
        .and_then(|m| m.into_runnable())
        .map_err(fail)?;
    plan.spawn().map_err(fail)
}

/// Run the plan on one image tensor (the first `outputs_declared` outputs); ModelError naming
/// the file when tract fails.
fn run(
    state: &mut TypedSimpleState,
    path: &Path,
    input: &ImageInput,
    outputs_declared: usize,
    tensor: Vec<f32>,
) -> EdgeResult<Vec<Output>> {
    let fail = |e: TractError| EdgeError::model(path, format!("inference failed: {e:#}"));
    let tensor = Tensor::from_shape(&input_shape(input), &tensor).map_err(fail)?;
    let outputs = state.run(tvec!(tensor.into_tvalue())).map_err(fail)?;
    if outputs.len() < outputs_declared {
        return Err(EdgeError::model(
            path,
            format!(
                "declares {outputs_declared} outputs, tract's plan gave {}",
                outputs.len()
            ),
        ));
    }
    outputs
        .iter()
        .take(outputs_declared)
        .map(|o| {
            if o.datum_type() != f32::datum_type() {
                return Err(EdgeError::model(
                    path,
                    format!("expects float32 outputs, got {:?}", o.datum_type()),
                ));
            }
            let view = o.to_plain_array_view::<f32>().map_err(fail)?;
            Ok(Output {
                shape: o.shape().to_vec(),
                data: view.iter().copied().collect(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_come_from_the_python_yaml() {
        let d = SemanticsDefaults::builtin().unwrap();
        assert_eq!(d.yolo_seg.iou, 0.45);
        assert_eq!(d.yolo_seg.max_det, 100);
        assert_eq!(d.yolo_seg.mask_threshold, 0.5);
        assert_eq!(d.detector.iou, 0.45);
        assert_eq!(d.depth_refine.method, "fit");
        assert_eq!(d.depth_refine.close_px, 5);
    }

    #[test]
    fn arguments_and_files_are_checked() {
        let p = Path::new("/nonexistent/model.onnx");
        let e = ModelSegmenter::open(p, "magic", 0.5)
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown segmentation backend"), "{e}");
        let e = ModelSegmenter::open(p, "auto", 1.5)
            .unwrap_err()
            .to_string();
        assert!(e.contains("[0, 1]"), "{e}");
        let e = ModelSegmenter::open(p, "auto", 0.5)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/nonexistent/model.onnx") && e.contains("not found"),
            "{e}"
        );
    }

    #[test]
    fn box_crop_mask_is_half_open() {
        let m = box_crop_mask(4, 3, [0.5, 1.0, 2.0, 3.0]);
        let on: Vec<usize> = (0..12).filter(|&i| m[i]).collect();
        assert_eq!(on, vec![5, 9]);
    }
}
