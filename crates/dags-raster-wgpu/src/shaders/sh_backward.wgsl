// Backward of sh_color: writes ∂L/∂coefficients of Gaussian i to sh_grads and returns
// ∂L/∂dir. Channels clamped at zero in the forward pass get no gradient.

// ∂Y_k/∂n for basis function k (k >= 1).
fn sh_basis_gradient(k: u32, n: vec3<f32>) -> vec3<f32> {
    let x = n.x;
    let y = n.y;
    let z = n.z;
    let xx = x * x;
    let yy = y * y;
    let zz = z * z;
    switch k {
        case 1u: { return vec3<f32>(0.0, -SH_C1, 0.0); }
        case 2u: { return vec3<f32>(0.0, 0.0, SH_C1); }
        case 3u: { return vec3<f32>(-SH_C1, 0.0, 0.0); }
        case 4u: { return vec3<f32>(SH_C2_0 * y, SH_C2_0 * x, 0.0); }
        case 5u: { return vec3<f32>(0.0, SH_C2_1 * z, SH_C2_1 * y); }
        case 6u: { return vec3<f32>(-2.0 * SH_C2_2 * x, -2.0 * SH_C2_2 * y, 4.0 * SH_C2_2 * z); }
        case 7u: { return vec3<f32>(SH_C2_3 * z, 0.0, SH_C2_3 * x); }
        case 8u: { return vec3<f32>(2.0 * SH_C2_4 * x, -2.0 * SH_C2_4 * y, 0.0); }
        case 9u: { return vec3<f32>(6.0 * SH_C3_0 * x * y, 3.0 * SH_C3_0 * (xx - yy), 0.0); }
        case 10u: { return vec3<f32>(SH_C3_1 * y * z, SH_C3_1 * x * z, SH_C3_1 * x * y); }
        case 11u: {
            return vec3<f32>(-2.0 * SH_C3_2 * x * y, SH_C3_2 * (4.0 * zz - xx - 3.0 * yy), 8.0 * SH_C3_2 * y * z);
        }
        case 12u: {
            return vec3<f32>(-6.0 * SH_C3_3 * x * z, -6.0 * SH_C3_3 * y * z, SH_C3_3 * (6.0 * zz - 3.0 * xx - 3.0 * yy));
        }
        case 13u: {
            return vec3<f32>(SH_C3_4 * (4.0 * zz - 3.0 * xx - yy), -2.0 * SH_C3_4 * x * y, 8.0 * SH_C3_4 * x * z);
        }
        case 14u: { return vec3<f32>(2.0 * SH_C3_5 * x * z, -2.0 * SH_C3_5 * y * z, SH_C3_5 * (xx - yy)); }
        case 15u: { return vec3<f32>(3.0 * SH_C3_6 * (xx - yy), -6.0 * SH_C3_6 * x * y, 0.0); }
        default: { return vec3<f32>(0.0); }
    }
}

fn sh_color_backward(i: u32, dir: vec3<f32>, grad_rgb: vec3<f32>) -> vec3<f32> {
    let k_count = params.counts.y;
    let raw = sh_raw_color(i, dir);
    let g = select(vec3<f32>(0.0), grad_rgb, raw >= vec3<f32>(0.0));
    let unit = normalize_dir(dir);
    let basis = sh_basis(k_count, unit.n);
    for (var k = 0u; k < k_count; k = k + 1u) {
        let base = (i * k_count + k) * 3u;
        let gk = g * basis[k];
        sh_grads[base] = gk.x;
        sh_grads[base + 1u] = gk.y;
        sh_grads[base + 2u] = gk.z;
    }
    if k_count <= 1u || unit.norm <= 0.0 {
        return vec3<f32>(0.0);
    }
    var grad_n = vec3<f32>(0.0);
    for (var k = 1u; k < k_count; k = k + 1u) {
        let s = dot(sh_coeff(i, k), g);
        grad_n = grad_n + s * sh_basis_gradient(k, unit.n);
    }
    let n = unit.n;
    return (grad_n - n * dot(grad_n, n)) / unit.norm;
}
