//! Real spherical-harmonics colour, degree 0–3, in the INRIA 3DGS convention:
//! colour = max(0, Σₖ fₖ Yₖ(d) + 0.5) with d the unit direction from the camera centre to the
//! Gaussian mean, Y₀ = C0 (so degree 0 gives 0.5 + C0·f_dc), and the signs and constants of
//! the 3DGS reference so that PLY maps from other tools render alike. Also the backward pass.

use super::real::Real;

pub const SH_C0: f64 = 0.282_094_791_773_878_14;
const SH_C1: f64 = 0.488_602_511_902_919_9;
const SH_C2: [f64; 5] = [
    1.092_548_430_592_079_2,
    -1.092_548_430_592_079_2,
    0.315_391_565_252_520_05,
    -1.092_548_430_592_079_2,
    0.546_274_215_296_039_6,
];
const SH_C3: [f64; 7] = [
    -0.590_043_589_926_643_5,
    2.890_611_442_640_554,
    -0.457_045_799_464_465_8,
    0.373_176_332_590_115_4,
    -0.457_045_799_464_465_8,
    1.445_305_721_320_277,
    -0.590_043_589_926_643_5,
];

/// The K = (degree + 1)² basis values at the unit direction `n` (only the first K are set).
pub fn sh_basis<T: Real>(k: usize, n: [T; 3]) -> [T; 16] {
    let c = T::from_f64;
    let mut b = [T::ZERO; 16];
    b[0] = c(SH_C0);
    if k <= 1 {
        return b;
    }
    let [x, y, z] = n;
    b[1] = -c(SH_C1) * y;
    b[2] = c(SH_C1) * z;
    b[3] = -c(SH_C1) * x;
    if k <= 4 {
        return b;
    }
    let (xx, yy, zz) = (x * x, y * y, z * z);
    b[4] = c(SH_C2[0]) * x * y;
    b[5] = c(SH_C2[1]) * y * z;
    b[6] = c(SH_C2[2]) * (c(2.0) * zz - xx - yy);
    b[7] = c(SH_C2[3]) * x * z;
    b[8] = c(SH_C2[4]) * (xx - yy);
    if k <= 9 {
        return b;
    }
    b[9] = c(SH_C3[0]) * y * (c(3.0) * xx - yy);
    b[10] = c(SH_C3[1]) * x * y * z;
    b[11] = c(SH_C3[2]) * y * (c(4.0) * zz - xx - yy);
    b[12] = c(SH_C3[3]) * z * (c(2.0) * zz - c(3.0) * xx - c(3.0) * yy);
    b[13] = c(SH_C3[4]) * x * (c(4.0) * zz - xx - yy);
    b[14] = c(SH_C3[5]) * z * (xx - yy);
    b[15] = c(SH_C3[6]) * x * (xx - c(3.0) * yy);
    b
}

/// ∂Yₖ/∂n for the first K basis functions (rows k, columns x, y, z of the unit direction).
fn sh_basis_jacobian<T: Real>(k: usize, n: [T; 3]) -> [[T; 3]; 16] {
    let c = T::from_f64;
    let z0 = T::ZERO;
    let mut j = [[z0; 3]; 16];
    if k <= 1 {
        return j;
    }
    let [x, y, z] = n;
    j[1] = [z0, -c(SH_C1), z0];
    j[2] = [z0, z0, c(SH_C1)];
    j[3] = [-c(SH_C1), z0, z0];
    if k <= 4 {
        return j;
    }
    let (xx, yy, zz) = (x * x, y * y, z * z);
    j[4] = [c(SH_C2[0]) * y, c(SH_C2[0]) * x, z0];
    j[5] = [z0, c(SH_C2[1]) * z, c(SH_C2[1]) * y];
    j[6] = [
        -c(2.0 * SH_C2[2]) * x,
        -c(2.0 * SH_C2[2]) * y,
        c(4.0 * SH_C2[2]) * z,
    ];
    j[7] = [c(SH_C2[3]) * z, z0, c(SH_C2[3]) * x];
    j[8] = [c(2.0 * SH_C2[4]) * x, -c(2.0 * SH_C2[4]) * y, z0];
    if k <= 9 {
        return j;
    }
    j[9] = [c(6.0 * SH_C3[0]) * x * y, c(3.0 * SH_C3[0]) * (xx - yy), z0];
    j[10] = [
        c(SH_C3[1]) * y * z,
        c(SH_C3[1]) * x * z,
        c(SH_C3[1]) * x * y,
    ];
    j[11] = [
        -c(2.0 * SH_C3[2]) * x * y,
        c(SH_C3[2]) * (c(4.0) * zz - xx - c(3.0) * yy),
        c(8.0 * SH_C3[2]) * y * z,
    ];
    j[12] = [
        -c(6.0 * SH_C3[3]) * x * z,
        -c(6.0 * SH_C3[3]) * y * z,
        c(SH_C3[3]) * (c(6.0) * zz - c(3.0) * xx - c(3.0) * yy),
    ];
    j[13] = [
        c(SH_C3[4]) * (c(4.0) * zz - c(3.0) * xx - yy),
        -c(2.0 * SH_C3[4]) * x * y,
        c(8.0 * SH_C3[4]) * x * z,
    ];
    j[14] = [
        c(2.0 * SH_C3[5]) * x * z,
        -c(2.0 * SH_C3[5]) * y * z,
        c(SH_C3[5]) * (xx - yy),
    ];
    j[15] = [
        c(3.0 * SH_C3[6]) * (xx - yy),
        -c(6.0 * SH_C3[6]) * x * y,
        z0,
    ];
    j
}

fn normalize<T: Real>(v: [T; 3]) -> ([T; 3], T) {
    let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if norm > T::ZERO {
        ([v[0] / norm, v[1] / norm, v[2] / norm], norm)
    } else {
        ([T::ZERO, T::ZERO, T::ONE], T::ZERO)
    }
}

/// Colour of one Gaussian from its K coefficients `coeffs` and the (unnormalised) view
/// direction `dir` = mean − camera centre. Returns the colour and a per-channel mask that is
/// false where the clamp at 0 was active (those channels get no gradient).
pub fn sh_color<T: Real>(coeffs: &[[T; 3]], dir: [T; 3]) -> ([T; 3], [bool; 3]) {
    let k = coeffs.len();
    let (n, _) = normalize(dir);
    let basis = sh_basis(k, n);
    let half = T::from_f64(0.5);
    let mut rgb = [half; 3];
    for (coef, &b) in coeffs.iter().zip(basis.iter()) {
        for ch in 0..3 {
            rgb[ch] += coef[ch] * b;
        }
    }
    let mut active = [true; 3];
    for ch in 0..3 {
        if rgb[ch] < T::ZERO {
            rgb[ch] = T::ZERO;
            active[ch] = false;
        }
    }
    (rgb, active)
}

/// Backward of [`sh_color`]: adds ∂L/∂coefficients to `grad_coeffs` and returns ∂L/∂dir.
pub fn sh_color_backward<T: Real>(
    coeffs: &[[T; 3]],
    dir: [T; 3],
    active: [bool; 3],
    grad_rgb: [T; 3],
    grad_coeffs: &mut [[T; 3]],
) -> [T; 3] {
    let k = coeffs.len();
    let g = [0, 1, 2].map(|ch| if active[ch] { grad_rgb[ch] } else { T::ZERO });
    let (n, norm) = normalize(dir);
    let basis = sh_basis(k, n);
    for (gc, &b) in grad_coeffs.iter_mut().zip(basis.iter()) {
        for ch in 0..3 {
            gc[ch] += g[ch] * b;
        }
    }
    if k <= 1 || norm <= T::ZERO {
        return [T::ZERO; 3];
    }
    let jac = sh_basis_jacobian(k, n);
    let mut grad_n = [T::ZERO; 3];
    for (coef, row) in coeffs.iter().zip(jac.iter()).skip(1) {
        let s = coef[0] * g[0] + coef[1] * g[1] + coef[2] * g[2];
        for a in 0..3 {
            grad_n[a] += s * row[a];
        }
    }
    // n = v / |v|: ∂L/∂v = (g − n (n·g)) / |v|.
    let dot = grad_n[0] * n[0] + grad_n[1] * n[1] + grad_n[2] * n[2];
    [0, 1, 2].map(|a| (grad_n[a] - n[a] * dot) / norm)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn degree_zero_is_inria_convention() {
        let (rgb, active) = sh_color(&[[1.0f64, -1.0, 0.0]], [0.3, 0.1, 2.0]);
        assert!((rgb[0] - (0.5 + SH_C0)).abs() < 1e-15);
        assert!((rgb[1] - (0.5 - SH_C0)).abs() < 1e-15);
        assert!((rgb[2] - 0.5).abs() < 1e-15);
        assert_eq!(active, [true; 3]);
        let (rgb, active) = sh_color(&[[-10.0f64, 0.0, 0.0]], [0.0, 0.0, 1.0]);
        assert_eq!(rgb[0], 0.0);
        assert!(!active[0]);
    }

    #[test]
    fn basis_is_orthonormal_on_the_sphere() {
        // ∫ Yᵢ Yⱼ dΩ = δᵢⱼ: Monte-Carlo-free check on a Fibonacci sphere with 20k points.
        let m = 20_000;
        let mut gram = [[0.0f64; 16]; 16];
        for i in 0..m {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / m as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let b = sh_basis(16, [r * phi.cos(), r * phi.sin(), z]);
            for a in 0..16 {
                for c in 0..16 {
                    gram[a][c] += b[a] * b[c] * 4.0 * std::f64::consts::PI / m as f64;
                }
            }
        }
        for a in 0..16 {
            for c in 0..16 {
                let expected = if a == c { 1.0 } else { 0.0 };
                assert!(
                    (gram[a][c] - expected).abs() < 2e-3,
                    "gram[{a}][{c}] = {}",
                    gram[a][c]
                );
            }
        }
    }

    #[test]
    fn backward_matches_finite_differences() {
        let coeffs: Vec<[f64; 3]> = (0..16)
            .map(|i| {
                let f = i as f64;
                [
                    0.3 * (f * 0.7).sin(),
                    0.2 * (f * 1.3).cos(),
                    0.25 * (f * 0.4 + 1.0).sin(),
                ]
            })
            .collect();
        let dir = [0.4, -0.7, 1.3];
        let gout = [0.7, -0.3, 1.1];
        for k in [1usize, 4, 9, 16] {
            let c = &coeffs[..k];
            let loss = |c: &[[f64; 3]], d: [f64; 3]| {
                let (rgb, _) = sh_color(c, d);
                rgb[0] * gout[0] + rgb[1] * gout[1] + rgb[2] * gout[2]
            };
            let (_, active) = sh_color(c, dir);
            let mut gc = vec![[0.0; 3]; k];
            let gd = sh_color_backward(c, dir, active, gout, &mut gc);
            let h = 1e-6;
            for a in 0..3 {
                let (mut p, mut q) = (dir, dir);
                p[a] += h;
                q[a] -= h;
                let num = (loss(c, p) - loss(c, q)) / (2.0 * h);
                assert!(
                    (num - gd[a]).abs() < 1e-7,
                    "k={k} dir[{a}]: {num} vs {}",
                    gd[a]
                );
            }
            for i in 0..k {
                for ch in 0..3 {
                    let (mut p, mut q) = (c.to_vec(), c.to_vec());
                    p[i][ch] += h;
                    q[i][ch] -= h;
                    let num = (loss(&p, dir) - loss(&q, dir)) / (2.0 * h);
                    assert!((num - gc[i][ch]).abs() < 1e-7);
                }
            }
        }
    }
}
