// Real spherical-harmonics colour, degree 0-3, INRIA 3DGS convention (as the CPU reference):
// colour = max(0, 0.5 + Σ_k f_k Y_k(d)), d the unit direction from the camera centre to the
// mean; Y_0 = C0. Coefficients of Gaussian i: sh[(i * K + k) * 3 + channel].

const SH_C0: f32 = 0.28209479177387814;
const SH_C1: f32 = 0.4886025119029199;
const SH_C2_0: f32 = 1.0925484305920792;
const SH_C2_1: f32 = -1.0925484305920792;
const SH_C2_2: f32 = 0.31539156525252005;
const SH_C2_3: f32 = -1.0925484305920792;
const SH_C2_4: f32 = 0.5462742152960396;
const SH_C3_0: f32 = -0.5900435899266435;
const SH_C3_1: f32 = 2.890611442640554;
const SH_C3_2: f32 = -0.4570457994644658;
const SH_C3_3: f32 = 0.3731763325901154;
const SH_C3_4: f32 = -0.4570457994644658;
const SH_C3_5: f32 = 1.445305721320277;
const SH_C3_6: f32 = -0.5900435899266435;

struct UnitDir {
    n: vec3<f32>,
    norm: f32,
}

fn normalize_dir(v: vec3<f32>) -> UnitDir {
    let norm = sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
    if norm > 0.0 {
        return UnitDir(v / norm, norm);
    }
    return UnitDir(vec3<f32>(0.0, 0.0, 1.0), 0.0);
}

fn sh_basis(k: u32, n: vec3<f32>) -> array<f32, 16> {
    var b: array<f32, 16>;
    b[0] = SH_C0;
    if k <= 1u {
        return b;
    }
    let x = n.x;
    let y = n.y;
    let z = n.z;
    b[1] = -SH_C1 * y;
    b[2] = SH_C1 * z;
    b[3] = -SH_C1 * x;
    if k <= 4u {
        return b;
    }
    let xx = x * x;
    let yy = y * y;
    let zz = z * z;
    b[4] = SH_C2_0 * x * y;
    b[5] = SH_C2_1 * y * z;
    b[6] = SH_C2_2 * (2.0 * zz - xx - yy);
    b[7] = SH_C2_3 * x * z;
    b[8] = SH_C2_4 * (xx - yy);
    if k <= 9u {
        return b;
    }
    b[9] = SH_C3_0 * y * (3.0 * xx - yy);
    b[10] = SH_C3_1 * x * y * z;
    b[11] = SH_C3_2 * y * (4.0 * zz - xx - yy);
    b[12] = SH_C3_3 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy);
    b[13] = SH_C3_4 * x * (4.0 * zz - xx - yy);
    b[14] = SH_C3_5 * z * (xx - yy);
    b[15] = SH_C3_6 * x * (xx - 3.0 * yy);
    return b;
}

fn sh_coeff(i: u32, k: u32) -> vec3<f32> {
    let base = (i * params.counts.y + k) * 3u;
    return vec3<f32>(sh[base], sh[base + 1u], sh[base + 2u]);
}

// Colour before the clamp at zero.
fn sh_raw_color(i: u32, dir: vec3<f32>) -> vec3<f32> {
    let k_count = params.counts.y;
    let unit = normalize_dir(dir);
    let basis = sh_basis(k_count, unit.n);
    var rgb = vec3<f32>(0.5);
    for (var k = 0u; k < k_count; k = k + 1u) {
        rgb = rgb + sh_coeff(i, k) * basis[k];
    }
    return rgb;
}

fn sh_color(i: u32, dir: vec3<f32>) -> vec3<f32> {
    return max(sh_raw_color(i, dir), vec3<f32>(0.0));
}
