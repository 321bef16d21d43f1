//! Adam (Kingma & Ba 2015) for the Gaussian parameter groups and the keyframe poses:
//! m ← β1 m + (1 − β1) g, v ← β2 v + (1 − β2) g², θ ← θ − lr · m̂ / (√v̂ + ε) with
//! m̂ = m / (1 − β1ᵗ), v̂ = v / (1 − β2ᵗ).
//!
//! Gaussian groups are updated sparsely (gsplat's `SparseAdam`, what 3DGS SLAM back-ends
//! need): only rows flagged active — the Gaussians that took part in the render — change,
//! moments included; t counts the map's steps. Poses: ξ = −lr ⊙ m̂ / (√v̂ + ε), applied as the
//! left perturbation camera_from_world ← exp(ξ) camera_from_world (SPEC, Conventions).

use nalgebra::Vector6;

use crate::geometry::{se3, Pose};
use crate::map::gaussians::Moments;

/// β1, β2, ε.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamHyper {
    pub beta1: f64,
    pub beta2: f64,
    pub epsilon: f64,
}

/// The bias corrections (1 − β1ᵗ, 1 − β2ᵗ) of the first and second moments, `t` ≥ 1.
fn corrections(h: &AdamHyper, t: u64) -> (f64, f64) {
    let t = t.max(1) as i32;
    (1.0 - h.beta1.powi(t), 1.0 - h.beta2.powi(t))
}

/// One Adam step on `params` (rows of `moments.width` floats) with `grads` of the same
/// layout, for the rows where `active[row]`; `lr[k]` is the learning rate of column k (one
/// per float of a row: SH DC and higher bands differ).
pub fn step_rows(
    params: &mut [f32],
    grads: &[f32],
    moments: &mut Moments,
    active: &[bool],
    lr: &[f64],
    h: &AdamHyper,
    t: u64,
) {
    let width = moments.width;
    let (c1, c2) = corrections(h, t);
    let (b1, b2) = (h.beta1 as f32, h.beta2 as f32);
    let rows = active.len().min(params.len() / width.max(1));
    for (row, _) in active.iter().enumerate().take(rows).filter(|(_, &a)| a) {
        for k in row * width..(row + 1) * width {
            let g = grads[k];
            let m = b1 * moments.first[k] + (1.0 - b1) * g;
            let v = b2 * moments.second[k] + (1.0 - b2) * g * g;
            moments.first[k] = m;
            moments.second[k] = v;
            let m_hat = f64::from(m) / c1;
            let v_hat = f64::from(v) / c2;
            let rate = lr.get(k - row * width).copied().unwrap_or(0.0);
            params[k] -= (rate * m_hat / (v_hat.sqrt() + h.epsilon)) as f32;
        }
    }
}

/// Adam state of one keyframe pose.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PoseAdam {
    pub first: [f64; 6],
    pub second: [f64; 6],
    pub steps: u64,
}

impl PoseAdam {
    /// One step with gradient `grad` = ∂L/∂ξ (translation first) and per-component learning
    /// rates `lr` (ρ: translation, φ: rotation); returns the updated pose.
    pub fn step(&mut self, pose: &Pose, grad: &[f64; 6], lr: &[f64; 6], h: &AdamHyper) -> Pose {
        self.steps += 1;
        let (c1, c2) = corrections(h, self.steps);
        let mut xi = Vector6::zeros();
        for k in 0..6 {
            self.first[k] = h.beta1 * self.first[k] + (1.0 - h.beta1) * grad[k];
            self.second[k] = h.beta2 * self.second[k] + (1.0 - h.beta2) * grad[k] * grad[k];
            let m_hat = self.first[k] / c1;
            let v_hat = self.second[k] / c2;
            xi[k] = -lr[k] * m_hat / (v_hat.sqrt() + h.epsilon);
        }
        se3::left_perturb(pose, &xi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: AdamHyper = AdamHyper {
        beta1: 0.9,
        beta2: 0.999,
        epsilon: 1e-8,
    };

    /// The closed form for a gradient sequence: m_t = (1 − β1) Σ β1^(t−s) g_s, likewise v_t.
    fn reference(grads: &[f64], lr: f64, p0: f64) -> f64 {
        let mut p = p0;
        for t in 1..=grads.len() {
            let m: f64 = (1..=t)
                .map(|s| (1.0 - H.beta1) * H.beta1.powi((t - s) as i32) * grads[s - 1])
                .sum();
            let v: f64 = (1..=t)
                .map(|s| (1.0 - H.beta2) * H.beta2.powi((t - s) as i32) * grads[s - 1].powi(2))
                .sum();
            let m_hat = m / (1.0 - H.beta1.powi(t as i32));
            let v_hat = v / (1.0 - H.beta2.powi(t as i32));
            p -= lr * m_hat / (v_hat.sqrt() + H.epsilon);
        }
        p
    }

    #[test]
    fn matches_the_closed_form_and_skips_inactive_rows() {
        let grads_seq = [0.5, -0.2, 0.8, 0.1, -1.5, 0.3];
        let mut params = vec![1.0f32, 2.0, -1.0, 4.0];
        let mut moments = Moments {
            width: 2,
            first: vec![0.0; 4],
            second: vec![0.0; 4],
        };
        for (t, &g) in grads_seq.iter().enumerate() {
            let grads = [g as f32, 2.0 * g as f32, 9.0, 9.0];
            step_rows(
                &mut params,
                &grads,
                &mut moments,
                &[true, false],
                &[0.01; 2],
                &H,
                t as u64 + 1,
            );
        }
        let expected0 = reference(&grads_seq, 0.01, 1.0);
        let g2: Vec<f64> = grads_seq.iter().map(|g| 2.0 * g).collect();
        let expected1 = reference(&g2, 0.01, 2.0);
        assert!(
            (f64::from(params[0]) - expected0).abs() < 1e-6,
            "{} vs {expected0}",
            params[0]
        );
        assert!((f64::from(params[1]) - expected1).abs() < 1e-6);
        // The first step of Adam moves by lr · sign(g) (bias correction).
        assert!((expected0 - reference(&grads_seq[..1], 0.01, 1.0)).abs() > 1e-3);
        assert!((reference(&grads_seq[..1], 0.01, 1.0) - 0.99).abs() < 1e-6);
        assert_eq!(&params[2..], &[-1.0, 4.0], "inactive row unchanged");
        assert_eq!(&moments.first[2..], &[0.0, 0.0]);
    }

    #[test]
    fn pose_step_is_a_left_perturbation_by_the_adam_step() {
        let mut s = PoseAdam::default();
        let pose = se3::exp(&Vector6::new(0.1, -0.2, 0.3, 0.01, 0.02, -0.03));
        let grad = [1.0, -2.0, 0.0, 0.5, 0.0, -0.1];
        let lr = [1e-3, 1e-3, 1e-3, 3e-3, 3e-3, 3e-3];
        let out = s.step(&pose, &grad, &lr, &H);
        // First step: ξ_k = −lr_k · sign(g_k) (0 where g_k = 0).
        let xi = se3::log(&(out * pose.inverse()));
        let expected = [-1e-3, 1e-3, 0.0, -3e-3, 0.0, 3e-3];
        for k in 0..6 {
            assert!(
                (xi[k] - expected[k]).abs() < 1e-9,
                "{k}: {} vs {}",
                xi[k],
                expected[k]
            );
        }
        assert_eq!(s.steps, 1);
    }
}
