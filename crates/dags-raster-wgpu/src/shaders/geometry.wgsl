// Projection geometry shared by the forward and backward projection kernels (needs the
// `params` uniform and the `gaussians` / `sh` buffers of the including kernel).

struct Geometry {
    valid: bool,
    t: vec3<f32>,
    // Rows of R (rotation of the normalised quaternion).
    r0: vec3<f32>,
    r1: vec3<f32>,
    r2: vec3<f32>,
    unit_quat: vec4<f32>,
    quat_norm: f32,
    scale: vec3<f32>,
    // Rows of the camera-frame covariance W Σ Wᵀ.
    c0: vec3<f32>,
    c1: vec3<f32>,
    c2: vec3<f32>,
    // Rows of the 2 x 3 projection Jacobian.
    j0: vec3<f32>,
    j1: vec3<f32>,
    ratios_free: vec2<bool>,
    ratios: vec2<f32>,
    // Σ' (xx, xy, yy) with the low-pass.
    cov2d: vec3<f32>,
}

fn w_row(k: u32) -> vec3<f32> {
    if k == 0u {
        return params.rot0.xyz;
    }
    if k == 1u {
        return params.rot1.xyz;
    }
    return params.rot2.xyz;
}

fn compute_geometry(i: u32) -> Geometry {
    var geo: Geometry;
    geo.valid = false;
    let g = i * 12u;
    let m = vec3<f32>(gaussians[g], gaussians[g + 1u], gaussians[g + 2u]);
    let w0 = params.rot0.xyz;
    let w1 = params.rot1.xyz;
    let w2 = params.rot2.xyz;
    let t = vec3<f32>(dot(w0, m), dot(w1, m), dot(w2, m)) + params.translation.xyz;
    geo.t = t;
    if !(t.z >= params.extra.y) {
        return geo;
    }
    let q = vec4<f32>(gaussians[g + 6u], gaussians[g + 7u], gaussians[g + 8u], gaussians[g + 9u]);
    let norm = sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w);
    let u = q / norm;
    let qw = u.x;
    let qx = u.y;
    let qy = u.z;
    let qz = u.w;
    geo.r0 = vec3<f32>(1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy));
    geo.r1 = vec3<f32>(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx));
    geo.r2 = vec3<f32>(2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy));
    geo.unit_quat = u;
    geo.quat_norm = norm;
    let s = exp(vec3<f32>(gaussians[g + 3u], gaussians[g + 4u], gaussians[g + 5u]));
    geo.scale = s;
    // M = R S (columns scaled); WM = W M; Σ_c = WM WMᵀ.
    let m0 = geo.r0 * s;
    let m1 = geo.r1 * s;
    let m2 = geo.r2 * s;
    // Row a of W M: Σ_k W[a][k] M[k].
    let wm0 = w0.x * m0 + w0.y * m1 + w0.z * m2;
    let wm1 = w1.x * m0 + w1.y * m1 + w1.z * m2;
    let wm2 = w2.x * m0 + w2.y * m1 + w2.z * m2;
    geo.c0 = vec3<f32>(dot(wm0, wm0), dot(wm0, wm1), dot(wm0, wm2));
    geo.c1 = vec3<f32>(dot(wm1, wm0), dot(wm1, wm1), dot(wm1, wm2));
    geo.c2 = vec3<f32>(dot(wm2, wm0), dot(wm2, wm1), dot(wm2, wm2));
    let rx = t.x / t.z;
    let ry = t.y / t.z;
    let lim = params.tan_limits;
    let crx = min(max(rx, lim.x), lim.y);
    let cry = min(max(ry, lim.z), lim.w);
    geo.ratios = vec2<f32>(crx, cry);
    geo.ratios_free = vec2<bool>(rx >= lim.x && rx <= lim.y, ry >= lim.z && ry <= lim.w);
    let iz = 1.0 / t.z;
    let fx = params.intrinsics.x;
    let fy = params.intrinsics.y;
    geo.j0 = vec3<f32>(fx * iz, 0.0, -fx * crx * iz);
    geo.j1 = vec3<f32>(0.0, fy * iz, -fy * cry * iz);
    // Row r of J Σ_c: Σ_k J[r][k] Σ_c[k].
    let jc0 = geo.j0.x * geo.c0 + geo.j0.y * geo.c1 + geo.j0.z * geo.c2;
    let jc1 = geo.j1.x * geo.c0 + geo.j1.y * geo.c1 + geo.j1.z * geo.c2;
    let low_pass = params.extra.z;
    geo.cov2d = vec3<f32>(dot(jc0, geo.j0) + low_pass, dot(jc0, geo.j1), dot(jc1, geo.j1) + low_pass);
    geo.valid = true;
    return geo;
}
