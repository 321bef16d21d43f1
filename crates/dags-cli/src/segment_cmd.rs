//! `dags-slam-edge segment IMAGE... --seg-model M.onnx --out DIR`: run a model alone through
//! tract ([`dags_cli::model::ModelSegmenter`]) and write, per image, `DIR/<stem>.json`
//! (`width`, `height`, `model_kind`, `instances` with `class_id`, `confidence` and `box`
//! `[x1, y1, x2, y2]`, most confident first, and `latency_ms` per call) and `DIR/<stem>.png`
//! (uint16 instance map: instance k is k + 1, the more confident on top). This is how the
//! Python tests compare tract with onnxruntime, and how latency is measured (`--repeat N`
//! calls per image, model loading excluded).

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use dags_cli::instances::Instances;
use dags_cli::model::ModelSegmenter;
use serde_json::json;

/// Flags of `dags-slam-edge segment`.
#[derive(clap::Args, Debug)]
pub struct SegmentArgs {
    /// Images to segment (PNG or JPEG; the colour channels are used).
    #[arg(value_name = "IMAGE", required = true)]
    pub images: Vec<PathBuf>,
    /// The ONNX model (YOLO-seg export or YOLOX-layout detector).
    #[arg(long, value_name = "PATH")]
    pub seg_model: PathBuf,
    /// Backend for the model (default: decided from its outputs).
    #[arg(long, default_value = "auto", value_parser = ["auto", "yolo-seg", "detector"])]
    pub seg_backend: String,
    /// Confidence threshold, in [0, 1].
    #[arg(long, value_name = "C", default_value_t = 0.5, value_parser = confidence)]
    pub seg_conf: f64,
    /// uint16 depth PNG for the detector's depth refinement, one per image in order
    /// (repeat the flag).
    #[arg(long, value_name = "PATH")]
    pub depth: Vec<PathBuf>,
    /// Depth PNG units per metre.
    #[arg(long, value_name = "S", default_value_t = 5000.0, value_parser = depth_scale)]
    pub depth_scale: f64,
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Segmentation calls per image (latency); the instances are those of the last call.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub repeat: u64,
}

/// `--seg-conf`: a finite number in [0, 1] (both subcommands).
pub fn confidence(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be a finite number in [0, 1], got {text}"))
    }
}

fn depth_scale(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a finite number > 0, got {text}"))
    }
}

fn read_rgb(path: &Path) -> anyhow::Result<(Vec<u8>, usize, usize)> {
    let image =
        image::open(path).with_context(|| format!("{}: cannot read the image", path.display()))?;
    let rgb = image.to_rgb8();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    Ok((rgb.into_raw(), w, h))
}

/// A uint16 depth PNG in metres (`load_depth`: value / scale, as f32).
fn read_depth(path: &Path, scale: f64, w: usize, h: usize) -> anyhow::Result<Vec<f32>> {
    let image = image::open(path)
        .with_context(|| format!("{}: cannot read the depth image", path.display()))?;
    let image::DynamicImage::ImageLuma16(depth) = image else {
        bail!(
            "{}: depth image must be single-channel uint16, got {:?}",
            path.display(),
            image.color()
        );
    };
    if (depth.width() as usize, depth.height() as usize) != (w, h) {
        bail!(
            "{}: depth is {}x{}, its image {w}x{h}",
            path.display(),
            depth.width(),
            depth.height()
        );
    }
    Ok(depth
        .into_raw()
        .into_iter()
        .map(|v| (v as f64 / scale) as f32)
        .collect())
}

fn stem(path: &Path) -> anyhow::Result<String> {
    path.file_stem()
        .and_then(|s| s.to_str())
        .map(str::to_string)
        .with_context(|| format!("{}: no file name to name the outputs after", path.display()))
}

fn write_outputs(
    out: &Path,
    stem: &str,
    kind: &str,
    result: &Instances,
    latency_ms: &[f64],
) -> anyhow::Result<()> {
    let instances: Vec<_> = result
        .items
        .iter()
        .map(|i| json!({"class_id": i.class_id, "confidence": i.confidence, "box": i.bbox}))
        .collect();
    let doc = json!({
        "width": result.width,
        "height": result.height,
        "model_kind": kind,
        "instances": instances,
        "latency_ms": latency_ms,
    });
    let json_path = out.join(format!("{stem}.json"));
    let text = serde_json::to_string_pretty(&doc).context("serialising the instances")?;
    std::fs::write(&json_path, text + "\n")
        .with_context(|| format!("{}: cannot write", json_path.display()))?;
    let ids = result.id_map();
    let png_path = out.join(format!("{stem}.png"));
    let buffer = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
        result.width as u32,
        result.height as u32,
        ids,
    )
    .context("instance map size")?;
    buffer
        .save_with_format(&png_path, image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot write", png_path.display()))?;
    Ok(())
}

/// Segment every image and write its outputs (module header).
pub fn run(args: &SegmentArgs) -> anyhow::Result<()> {
    if !args.depth.is_empty() && args.depth.len() != args.images.len() {
        bail!(
            "--depth: give one depth image per image ({} images, {} depth images)",
            args.images.len(),
            args.depth.len()
        );
    }
    let mut stems = HashSet::new();
    for image in &args.images {
        let s = stem(image)?;
        if !stems.insert(s.clone()) {
            bail!(
                "{}: two images named {s:?} would write the same {s}.json",
                image.display()
            );
        }
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("--out {}: cannot create it", args.out.display()))?;
    let mut model = ModelSegmenter::open(&args.seg_model, &args.seg_backend, args.seg_conf)?;
    let kind = model.kind().name();
    for (k, image) in args.images.iter().enumerate() {
        let (rgb, w, h) = read_rgb(image)?;
        let depth = match args.depth.get(k) {
            Some(p) => Some(read_depth(p, args.depth_scale, w, h)?),
            None => None,
        };
        let mut latency = Vec::with_capacity(args.repeat as usize);
        let mut result = None;
        for _ in 0..args.repeat {
            let start = Instant::now();
            let r = model
                .segment(&rgb, depth.as_deref(), w, h)
                .with_context(|| format!("{}: segmentation failed", image.display()))?;
            latency.push(start.elapsed().as_secs_f64() * 1000.0);
            result = Some(r);
        }
        let Some(result) = result else {
            bail!("--repeat must be at least 1");
        };
        write_outputs(&args.out, &stem(image)?, kind, &result, &latency)?;
    }
    Ok(())
}
