//! What `dags-slam-edge run` writes into `--out`, in the formats of `dags-slam run`
//! (`dags_slam.run_outputs`, `dags_slam.frames`):
//!
//! * `trajectory.txt`: TUM format, tracked frames only (stamp with 6 decimals, pose values
//!   with 9);
//! * `frames.tsv`: one tab-separated row per input frame: frame, timestamp, rgb, status, note;
//! * `map.ply`: the static map (M ≤ τ), INRIA 3DGS layout plus `motion_prob`;
//! * `metrics.json`: the keys of `dags-slam run --no-eval` (the rendered-map metrics need
//!   the Python evaluation and are absent), ATE by the TUM protocol when the sequence has
//!   ground truth.

use std::path::Path;

use nalgebra::{Matrix3, Matrix4, Vector3};
use serde_json::{json, Map, Value};

use crate::dataset::{associate, write_trajectory, Sequence};
use crate::error::{EdgeError, EdgeResult};
use crate::run::RunReport;

/// `trajectory.txt` and `frames.tsv` of `report` into `dir`.
pub fn write_trajectory_and_frames(dir: &Path, report: &RunReport) -> EdgeResult<()> {
    let tracked: Vec<_> = report.tracked_frames().collect();
    let stamps: Vec<f64> = tracked.iter().map(|f| f.timestamp).collect();
    let poses: Vec<Matrix4<f64>> = tracked
        .iter()
        .map(|f| f.world_from_camera.unwrap_or_else(Matrix4::identity))
        .collect();
    write_trajectory(&dir.join("trajectory.txt"), &stamps, &poses)?;
    let mut text = String::from("frame\ttimestamp\trgb\tstatus\tnote\n");
    for r in &report.frames {
        text.push_str(&format!(
            "{}\t{:.6}\t{}\t{}\t{}\n",
            r.index,
            r.timestamp,
            tsv_field(&r.rgb),
            r.status.name(),
            tsv_field(&r.note)
        ));
    }
    let path = dir.join("frames.tsv");
    std::fs::write(&path, text).map_err(|e| EdgeError::file(&path, format!("cannot write: {e}")))
}

/// Whitespace runs collapsed to one space; quoted as Python's csv module quotes (a field
/// holding a quote is wrapped in quotes, its quotes doubled).
fn tsv_field(text: &str) -> String {
    let clean = crate::dataset::py_split(text).join(" ");
    if clean.contains('"') {
        format!("\"{}\"", clean.replace('"', "\"\""))
    } else {
        clean
    }
}

/// `map.ply` (static map); returns the Gaussians written.
pub fn write_map(dir: &Path, report: &RunReport) -> EdgeResult<usize> {
    let Some(pipeline) = &report.pipeline else {
        return Ok(0);
    };
    let g = pipeline.map_gaussians(true);
    dags_core::io::ply::write_gaussians_ply(&dir.join("map.ply"), &g)?;
    Ok(g.len())
}

/// ATE of the tracked frames against the sequence's ground truth (TUM protocol: one-to-one
/// association within 0.02 s, rigid Umeyama alignment of positions).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ate {
    pub rmse: f64,
    pub mean: f64,
    pub max: f64,
    /// Population standard deviation of the per-pose error (numpy's `np.std`).
    pub std: f64,
    pub pairs: usize,
}

/// Why an ATE was not computed although ground truth exists (the `ate_error` key).
pub enum AteOutcome {
    NoGroundTruth,
    Measured(Ate),
    TooFewPairs(String),
}

/// The ATE as `dags_slam.run_outputs.run_metrics` computes it. Fewer than 3 tracked poses
/// near ground truth is an outcome (the run's outputs stand, the message goes to `ate_error`),
/// not an error.
pub fn ate(sequence: &Sequence, report: &RunReport) -> EdgeResult<AteOutcome> {
    let Some(gt) = &sequence.groundtruth else {
        return Ok(AteOutcome::NoGroundTruth);
    };
    let tracked: Vec<_> = report.tracked_frames().collect();
    if tracked.is_empty() {
        return Ok(AteOutcome::NoGroundTruth);
    }
    let stamps: Vec<f64> = tracked.iter().map(|f| f.timestamp).collect();
    let (gi, ei) = associate(&gt.timestamps, &stamps, 0.02);
    if gi.len() < 3 {
        return Ok(AteOutcome::TooFewPairs(format!(
            "ATE needs at least 3 estimated poses within 0.02 s of a ground-truth pose, found {}",
            gi.len()
        )));
    }
    let position = |m: &Matrix4<f64>| Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    let gt_xyz: Vec<Vector3<f64>> = gi
        .iter()
        .map(|&i| position(&gt.world_from_camera[i]))
        .collect();
    let est_xyz: Vec<Vector3<f64>> = ei
        .iter()
        .map(|&j| {
            position(
                &tracked[j]
                    .world_from_camera
                    .unwrap_or_else(Matrix4::identity),
            )
        })
        .collect();
    let (rotation, translation) = rigid_alignment(&est_xyz, &gt_xyz)?;
    let errors: Vec<f64> = est_xyz
        .iter()
        .zip(&gt_xyz)
        .map(|(e, g)| (rotation * e + translation - g).norm())
        .collect();
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    Ok(AteOutcome::Measured(Ate {
        rmse: (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
        mean,
        max: errors.iter().copied().fold(0.0, f64::max),
        std: (errors.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / n).sqrt(),
        pairs: errors.len(),
    }))
}

/// The rigid (SE(3)) Umeyama fit `target ≈ R source + t`, as `dags_slam.eval.alignment` computes
/// it: SVD of the covariance, the reflection fix on the smallest singular value. Degenerate
/// sets (a still camera: every position the same, or on a line) get a valid rotation and the
/// ATE of it, not an error; the engine's `geometry::umeyama` refuses them.
fn rigid_alignment(
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
) -> EdgeResult<(Matrix3<f64>, Vector3<f64>)> {
    let n = source.len() as f64;
    let mean = |set: &[Vector3<f64>]| set.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let (mean_src, mean_dst) = (mean(source), mean(target));
    let mut covariance = Matrix3::zeros();
    for (s, t) in source.iter().zip(target) {
        covariance += (t - mean_dst) * (s - mean_src).transpose();
    }
    covariance /= n;
    let svd = covariance
        .try_svd(true, true, f64::EPSILON, 10_000)
        .ok_or_else(|| EdgeError::invalid("ATE", "the alignment's SVD did not converge"))?;
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(EdgeError::invalid(
            "ATE",
            "the alignment's SVD gave no vectors",
        ));
    };
    let mut sign = Matrix3::identity();
    if u.determinant() * v_t.determinant() < 0.0 {
        sign[(2, 2)] = -1.0;
    }
    let rotation = u * sign * v_t;
    Ok((rotation, mean_dst - rotation * mean_src))
}

/// Peak resident memory of this process (MiB).
pub fn peak_rss_mb() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let ok = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } == 0;
    if ok {
        usage.ru_maxrss as f64 / 1024.0
    } else {
        0.0
    }
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// What metrics.json records of the prior.
#[derive(Debug, Clone)]
pub struct PriorDescription {
    /// `none`, `seg-model`, `masks` or `gt-masks`.
    pub kind: String,
    pub corruption: String,
}

/// metrics.json's object (the keys of `dags-slam run --no-eval`).
pub fn metrics(
    sequence: &Sequence,
    report: &RunReport,
    mode: &str,
    mapping_downscale: Option<usize>,
    static_gaussians: usize,
    prior: &PriorDescription,
) -> EdgeResult<Value> {
    let frames = report.frames.len();
    let tracked = report.tracked_frames().count();
    let keyframes = &report.keyframes;
    let latency = json!({
        "tracking_ms": mean(report.tracked.values().map(|t| t.track_ms)),
        "segmentation_ms": mean(keyframes.iter().filter_map(|k| k.segmentation_ms).filter(|&t| t != 0.0)),
        "mp_ms": mean(keyframes.iter().map(|k| k.mp_ms)),
        "mapping_ms": mean(keyframes.iter().filter_map(|k| match &k.mapping {
            Some(Ok(r)) => Some(r.ms),
            _ => None,
        })),
        "keyframe_latency_ms": mean(keyframes.iter().map(|k| k.latency_ms)),
    });
    let iterations: Vec<f64> = keyframes
        .iter()
        .filter_map(|k| match &k.mapping {
            Some(Ok(r)) => Some(r.iterations as f64),
            _ => None,
        })
        .collect();
    let flips: Vec<f64> = keyframes
        .iter()
        .filter_map(|k| match &k.mp {
            Some(Ok(r)) => r.update.flip_ratio.map(f64::from),
            _ => None,
        })
        .collect();
    let (gaussians, sh_coeffs, tau) = report.pipeline.as_ref().map_or((0, 0, 0.0), |p| {
        let map = &p.map().gaussians;
        (map.len(), map.sh_coeffs(), f64::from(p.tau()))
    });
    // As `dags_slam.run_outputs.learnable_parameters`: mean 3, log-scale 3, rotation 4,
    // opacity 1, SH 3 per coefficient; 6 per keyframe pose.
    let parameters = gaussians * (11 + 3 * sh_coeffs) + 6 * keyframes.len();
    let mut m = Map::new();
    m.insert(
        "sequence".into(),
        json!(sequence.path.display().to_string()),
    );
    m.insert("frames".into(), json!(frames));
    m.insert("frames_tracked".into(), json!(tracked));
    m.insert(
        "tracked_share".into(),
        json!(if frames > 0 {
            tracked as f64 / frames as f64
        } else {
            0.0
        }),
    );
    m.insert("keyframes".into(), json!(keyframes.len()));
    m.insert("mode".into(), json!(mode));
    m.insert("wall_s".into(), json!(report.wall_s));
    m.insert(
        "fps".into(),
        json!(if report.wall_s > 0.0 {
            frames as f64 / report.wall_s
        } else {
            0.0
        }),
    );
    m.insert("latency_ms".into(), latency);
    m.insert(
        "segmentation_calls".into(),
        json!(report.stats.segmentation_calls),
    );
    m.insert(
        "max_mapping_queue".into(),
        json!(report.stats.max_mapping_queue),
    );
    m.insert("cut_keyframes".into(), json!(report.stats.cut_keyframes));
    m.insert(
        "rerendered_iterations".into(),
        json!(report.stats.rerendered_iterations),
    );
    m.insert(
        "mapping_iterations_per_keyframe".into(),
        json!(mean(iterations.into_iter())),
    );
    m.insert("gaussians".into(), json!(gaussians));
    m.insert("parameters".into(), json!(parameters));
    m.insert("static_gaussians".into(), json!(static_gaussians));
    m.insert("tau".into(), json!(tau));
    m.insert("peak_rss_mb".into(), json!(peak_rss_mb()));
    m.insert(
        "errors".into(),
        Value::Array(report.errors.iter().map(|(i, e)| json!([i, e])).collect()),
    );
    if let Some(d) = mapping_downscale {
        m.insert("mapping_downscale".into(), json!(d));
    }
    if let Some(backend) = report
        .pipeline
        .as_ref()
        .and_then(|p| p.mapping())
        .map(|m| m.backend())
    {
        m.insert("mapping_backend".into(), json!(backend));
    }
    if !flips.is_empty() {
        m.insert("flip_ratio".into(), json!(mean(flips.into_iter())));
    }
    match ate(sequence, report)? {
        AteOutcome::Measured(a) => {
            m.insert("ate_rmse_cm".into(), json!(100.0 * a.rmse));
            m.insert("ate_mean_cm".into(), json!(100.0 * a.mean));
            m.insert("ate_max_cm".into(), json!(100.0 * a.max));
            m.insert("ate_std_cm".into(), json!(100.0 * a.std));
            m.insert("ate_pairs".into(), json!(a.pairs));
        }
        AteOutcome::TooFewPairs(why) => {
            m.insert("ate_error".into(), json!(why));
        }
        AteOutcome::NoGroundTruth => {}
    }
    m.insert("prior".into(), json!(prior.kind));
    m.insert("prior_corruption".into(), json!(prior.corruption));
    Ok(Value::Object(m))
}

/// Writes `value` as indented JSON (NaN and infinities as null, as the Python writer).
pub fn write_json(path: &Path, value: &Value) -> EdgeResult<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| EdgeError::file(path, format!("cannot encode: {e}")))?;
    std::fs::write(path, text + "\n")
        .map_err(|e| EdgeError::file(path, format!("cannot write: {e}")))
}
