//! The keyframe both MP benchmarks update (`mp.rs` wall time, `mp_cpu.rs` CPU time): 640×480,
//! 1500 features with ORB's level mix (10 % without a reprojection error), a person instance
//! covering a fifth of the image, and N visible Gaussians laid out in raster order (as mapping
//! creates them, sub-pixel jitter) or shuffled (the cache worst case).

use dags_core::mp::{
    FeatureObservation, GaussianViews, InstanceInfo, InstancePrior, KeyframeInput, MpConfig,
    MpState,
};
use rand::rngs::StdRng;
use rand::Rng;

pub const W: usize = 640;
pub const H: usize = 480;

/// Features and instance prior of the benchmark keyframe.
pub fn keyframe(rng: &mut StdRng) -> (Vec<FeatureObservation>, InstancePrior) {
    let features = (0..1500)
        .map(|_| {
            let mut level = 0u8;
            while level < 7 && rng.random_bool(0.3) {
                level += 1;
            }
            FeatureObservation {
                uv: [
                    rng.random_range(0.0..W as f32),
                    rng.random_range(0.0..H as f32),
                ],
                level,
                reprojection_error: rng.random_bool(0.9).then(|| rng.random_range(0.0..3.0)),
            }
        })
        .collect();
    let ids: Vec<u16> = (0..W * H)
        .map(|i| {
            let (x, y) = (i % W, i / W);
            u16::from((200..360).contains(&x) && (100..460).contains(&y))
        })
        .collect();
    let info = InstanceInfo {
        class_id: 0,
        confidence: 0.9,
    };
    let prior = InstancePrior::new(W, H, &ids, &[(1, info)]).expect("benchmark prior");
    (features, prior)
}

/// Projected means of `n` Gaussians (`layout` "raster" or "shuffled") and their MP state with
/// random motion probabilities.
pub fn gaussians(
    cfg: &MpConfig,
    n: usize,
    layout: &str,
    rng: &mut StdRng,
) -> (Vec<[f32; 2]>, MpState) {
    let step = ((W * H) as f64 / n as f64).sqrt() as f32;
    let per_row = (W as f32 / step) as usize;
    let mut uv: Vec<[f32; 2]> = (0..n)
        .map(|i| {
            let (x, y) = ((i % per_row) as f32 * step, (i / per_row) as f32 * step);
            [
                (x + rng.random_range(0.0..step)).min(W as f32 - 1.0),
                (y + rng.random_range(0.0..step)).min(H as f32 - 1.0),
            ]
        })
        .collect();
    if layout == "shuffled" {
        use rand::seq::SliceRandom;
        uv.shuffle(rng);
    }
    let mut state = MpState::new(n, cfg.temporal.initial_motion_prob).expect("validated config");
    for m in state.motion_prob.iter_mut() {
        *m = rng.random_range(0.0..1.0);
    }
    (uv, state)
}

/// The benchmark keyframe's update input: every Gaussian visible, the prior reused.
pub fn keyframe_input<'a>(
    features: &'a [FeatureObservation],
    prior: &'a InstancePrior,
    uv: &'a [[f32; 2]],
    visible: &'a [bool],
) -> KeyframeInput<'a> {
    KeyframeInput {
        image_width: W,
        image_height: H,
        features,
        prior: Some(prior),
        prior_refreshed: false,
        gaussians: GaussianViews { uv, visible },
    }
}
