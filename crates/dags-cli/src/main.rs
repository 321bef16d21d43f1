//! `dags-slam-edge`: the DAGS-SLAM system without Python, for edge boards.
//!
//! `dags-slam-edge run SEQ [--config FILE] [--masks DIR | --gt-masks | --seg-model M.onnx]
//! [--prior-corruption none|mild|severe] [--on-bad-frame stop|skip] [--threads N]
//! [--backend cpu|wgpu|auto] --out DIR` runs the engine of `dags-slam run` on a TUM / BONN /
//! `intrinsics.yaml` folder with the same configs and prior flags and writes the same
//! outputs (`dags_cli::outputs`). `dags-slam-edge segment IMAGE... --seg-model M --out DIR`
//! runs a model alone (the cross-check against onnxruntime, and latency).
//!
//! Exit codes: 0 done; 1 done with keyframe errors recorded in metrics.json; 2 a user error
//! (bad flag, missing or malformed file, a frame that stopped the run).

mod segment_cmd;

/// Ctrl-C: the first one asks the run to end cleanly (outputs written, exit 130).
mod interrupt {
    use std::sync::atomic::{AtomicBool, Ordering};

    static FLAG: AtomicBool = AtomicBool::new(false);

    extern "C" fn on_sigint(_: libc::c_int) {
        FLAG.store(true, Ordering::SeqCst);
    }

    /// The flag, with the handler installed (once).
    pub fn flag() -> &'static AtomicBool {
        static INSTALL: std::sync::Once = std::sync::Once::new();
        INSTALL.call_once(|| {
            // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
            unsafe {
                libc::signal(
                    libc::SIGINT,
                    on_sigint as extern "C" fn(libc::c_int) as libc::sighandler_t,
                );
            }
        });
        &FLAG
    }
}

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use dags_cli::config::SlamConfig;
use dags_cli::dataset::Sequence;
use dags_cli::model::ModelSegmenter;
use dags_cli::outputs::{self, PriorDescription};
use dags_cli::prior::{Corruption, CorruptionConfig, MaskFolder, PriorSource, SequenceSegmenter};
use dags_cli::run::{run_sequence, OnBadFrame, Progress, RunControl, RunReport};
use dags_core::system::{ExecutionMode, Segmenter};

#[derive(Parser)]
#[command(
    name = "dags-slam-edge",
    version,
    about = "DAGS-SLAM without Python (edge boards)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the full system on a sequence folder and write its outputs.
    Run(RunArgs),
    /// Run a segmentation model on images (tract) and write its instances.
    Segment(segment_cmd::SegmentArgs),
}

#[derive(Clone, Copy, ValueEnum)]
enum BadFrame {
    Stop,
    Skip,
}

#[derive(Clone, Copy, ValueEnum)]
enum Backend {
    Cpu,
    Wgpu,
    Auto,
}

#[derive(Clone, Copy, ValueEnum)]
enum SegBackend {
    Auto,
    YoloSeg,
    Detector,
}

#[derive(Clone, Copy, ValueEnum)]
enum CorruptionPreset {
    None,
    Mild,
    Severe,
}

#[derive(clap::Args)]
struct RunArgs {
    /// Sequence folder (TUM RGB-D, BONN, or any TUM-layout folder with intrinsics.yaml).
    #[arg(value_name = "SEQ")]
    sequence: PathBuf,
    /// Output folder.
    #[arg(long, default_value = "dags-slam-run")]
    out: PathBuf,
    /// YAML with sections tracking / mp / map / mapping / system over the run profile.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Process only the first N frames.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    frames: Option<u64>,
    /// Serialise the stages (bit-identical repeated runs).
    #[arg(long)]
    deterministic: bool,
    /// Run this ONNX model (YOLO-seg export, or YOLOX-layout detector) through tract.
    #[arg(long, value_name = "PATH", group = "prior")]
    seg_model: Option<PathBuf>,
    /// Instance masks in SPEC's format: `DIR/<rgb stem>.png` + classes.json [+ scores.json].
    #[arg(long, value_name = "DIR", group = "prior")]
    masks: Option<PathBuf>,
    /// The sequence's own masks/ (synthetic sequences), COCO-classed instances only.
    #[arg(long, group = "prior")]
    gt_masks: bool,
    /// Backend for --seg-model (default: decided from the model's outputs).
    #[arg(long, value_enum, default_value = "auto")]
    seg_backend: SegBackend,
    /// Confidence threshold for --seg-model.
    #[arg(long, value_name = "C", default_value_t = 0.5, value_parser = segment_cmd::confidence)]
    seg_conf: f64,
    /// Corrupt the prior (the paper's robustness protocol).
    #[arg(long, value_enum, default_value = "none")]
    prior_corruption: CorruptionPreset,
    /// Seed of the corruption's random dropout.
    #[arg(long, value_name = "N", default_value_t = 0)]
    prior_seed: u64,
    /// A frame that cannot be read or tracked: stop (write what was done, exit 2) or skip.
    #[arg(long, value_enum, default_value = "stop")]
    on_bad_frame: BadFrame,
    /// Worker threads of the engine's parallel loops (default: the machine's cores).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=1024))]
    threads: Option<u64>,
    /// Rasteriser: cpu, wgpu (a Vulkan adapter), auto (wgpu when one exists); default: the
    /// config's `mapping.backend`.
    #[arg(long, value_enum)]
    backend: Option<Backend>,
    /// No progress line.
    #[arg(long, short)]
    quiet: bool,
}

/// Every error ends the command with one line naming the input on stderr and exit 2 (clap's
/// usage errors exit 2 too).
fn main() -> ExitCode {
    let cli = Cli::parse();
    let (name, result) = match &cli.command {
        Command::Run(args) => ("run", run(args)),
        Command::Segment(args) => (
            "segment",
            segment_cmd::run(args).map(|()| ExitCode::SUCCESS),
        ),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("dags-slam-edge {name}: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn prior_source(args: &RunArgs, sequence: &Sequence) -> anyhow::Result<Option<PriorSource>> {
    if let Some(model) = &args.seg_model {
        let backend = match args.seg_backend {
            SegBackend::Auto => "auto",
            SegBackend::YoloSeg => "yolo-seg",
            SegBackend::Detector => "detector",
        };
        let m = ModelSegmenter::open(model, backend, args.seg_conf)?;
        return Ok(Some(PriorSource::Model(Box::new(m))));
    }
    if let Some(dir) = &args.masks {
        return Ok(Some(PriorSource::Masks(MaskFolder::open(dir)?)));
    }
    if args.gt_masks {
        return Ok(Some(PriorSource::Masks(MaskFolder::ground_truth(
            &sequence.path,
        )?)));
    }
    Ok(None)
}

fn corruption_name(p: CorruptionPreset) -> &'static str {
    match p {
        CorruptionPreset::None => "none",
        CorruptionPreset::Mild => "mild",
        CorruptionPreset::Severe => "severe",
    }
}

struct ProgressLine {
    tty: bool,
    quiet: bool,
    last_print: f64,
}

impl ProgressLine {
    fn show(&mut self, p: &Progress) {
        if self.quiet {
            return;
        }
        let last = p.done == p.total;
        // Not a terminal (a log): a line every 10 s and at the end.
        if !self.tty && !last && p.elapsed_s - self.last_print < 10.0 {
            return;
        }
        self.last_print = p.elapsed_s;
        let fps = if p.elapsed_s > 0.0 {
            p.done as f64 / p.elapsed_s
        } else {
            0.0
        };
        let line = format!(
            "frame {}/{} {:.1} FPS, keyframes {}, Gaussians {}, seg calls {}, mapping queue {}",
            p.done, p.total, fps, p.keyframes, p.gaussians, p.segmentation_calls, p.mapping_queue
        );
        let mut err = std::io::stderr();
        if self.tty {
            let _ = write!(err, "\r\x1b[2K{line}");
            if last {
                let _ = writeln!(err);
            }
        } else {
            let _ = writeln!(err, "{line}");
        }
    }
}

fn check_out(out: &Path) -> anyhow::Result<()> {
    if out.exists() && !out.is_dir() {
        anyhow::bail!("--out {}: is a file, not a folder", out.display());
    }
    std::fs::create_dir_all(out)
        .with_context(|| format!("--out {}: cannot create it", out.display()))?;
    let probe = out.join(".dags-slam-edge-write-test");
    std::fs::write(&probe, b"")
        .with_context(|| format!("--out {}: cannot write there", out.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let interrupted = interrupt::flag();
    if let Some(n) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build_global()
            .context("--threads: cannot set up the worker threads")?;
    }
    dags_raster_wgpu::register();
    let mut config = SlamConfig::from_file(args.config.as_deref())?;
    if args.deterministic {
        config.system.mode = ExecutionMode::Deterministic;
    }
    if args.backend.is_some() && config.mapping.is_none() {
        eprintln!(
            "dags-slam-edge run: warning: --backend has no effect: the config switches mapping \
             off (mapping: null)"
        );
    }
    if let (Some(backend), Some(mapping)) = (args.backend, config.mapping.as_mut()) {
        mapping.backend = match backend {
            Backend::Cpu => "cpu",
            Backend::Wgpu => "wgpu",
            Backend::Auto => "auto",
        }
        .into();
    }
    check_out(&args.out)?;
    let sequence = Arc::new(Sequence::open(&args.sequence)?);
    let corruption =
        CorruptionConfig::preset(corruption_name(args.prior_corruption), args.prior_seed)?;
    let source = prior_source(args, &sequence)?;
    let prior = PriorDescription {
        kind: source.as_ref().map_or("none", |s| s.describe()).to_string(),
        corruption: corruption_name(args.prior_corruption).to_string(),
    };
    let segmenter: Option<Box<dyn Segmenter>> = match source {
        Some(s) => Some(Box::new(SequenceSegmenter::new(
            sequence.clone(),
            s,
            Some(Corruption::new(corruption)),
        ))),
        None => {
            eprintln!(
                "dags-slam-edge run: no instance prior given (--seg-model, --masks or --gt-masks): \
                 running without one (no scheduler)"
            );
            None
        }
    };
    let mode = match config.system.mode {
        ExecutionMode::Deterministic => "deterministic",
        ExecutionMode::Concurrent => "concurrent",
    };
    let mut line = ProgressLine {
        tty: std::io::stderr().is_terminal(),
        quiet: args.quiet,
        last_print: 0.0,
    };
    let tty = line.tty && !args.quiet;
    let mut warn = |m: &str| {
        if tty {
            // Off the progress line first.
            eprint!("\r\x1b[2K");
        }
        eprintln!("dags-slam-edge run: warning: {m}");
    };
    let on_bad_frame = match args.on_bad_frame {
        BadFrame::Stop => OnBadFrame::Stop,
        BadFrame::Skip => OnBadFrame::Skip,
    };
    let mut progress = |p: &Progress| line.show(p);
    let result = run_sequence(
        sequence.clone(),
        &config,
        segmenter,
        RunControl {
            limit: args.frames.map(|n| n as usize),
            on_bad_frame,
            progress: &mut progress,
            warn: &mut warn,
            interrupted,
        },
    );
    let report: RunReport = match result {
        Ok(r) => r,
        Err(stopped) => {
            for w in &stopped.warnings {
                warn(w);
            }
            if stopped.interrupted {
                if !stopped.report.frames.is_empty() {
                    outputs::write_trajectory_and_frames(&args.out, &stopped.report)?;
                }
                eprintln!(
                    "dags-slam-edge run: interrupted; the frames tracked so far are in {}",
                    args.out.join("trajectory.txt").display()
                );
                return Ok(ExitCode::from(130));
            }
            if !stopped.report.frames.is_empty() {
                outputs::write_trajectory_and_frames(&args.out, &stopped.report)?;
                anyhow::bail!(
                    "{}; the frames tracked so far are in {}, every frame's status in {}",
                    stopped.error,
                    args.out.join("trajectory.txt").display(),
                    args.out.join("frames.tsv").display()
                );
            }
            return Err(stopped.error.into());
        }
    };
    outputs::write_trajectory_and_frames(&args.out, &report)?;
    let written = outputs::write_map(&args.out, &report)?;
    let downscale = config.mapping.as_ref().map(|m| m.downscale);
    let metrics = outputs::metrics(&sequence, &report, mode, downscale, written, &prior)?;
    if let Some(why) = metrics.get("ate_error").and_then(|v| v.as_str()) {
        eprintln!("dags-slam-edge run: warning: no ATE: {why}");
    }
    outputs::write_json(&args.out.join("metrics.json"), &metrics)?;
    let get = |k: &str| metrics.get(k).and_then(|v| v.as_f64()).unwrap_or(0.0);
    let mut summary = format!(
        "{}/{} frames tracked, {:.1} FPS, {} keyframes, {} segmentation calls, {} Gaussians",
        get("frames_tracked"),
        get("frames"),
        get("fps"),
        get("keyframes"),
        get("segmentation_calls"),
        get("gaussians")
    );
    if metrics.get("ate_rmse_cm").is_some() {
        summary.push_str(&format!(", ATE RMSE {:.2} cm", get("ate_rmse_cm")));
    }
    eprintln!(
        "dags-slam-edge run: {summary}; wrote {}/ (trajectory.txt, frames.tsv, map.ply, metrics.json)",
        args.out.display()
    );
    Ok(if report.errors.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
