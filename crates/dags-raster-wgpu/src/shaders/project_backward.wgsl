// Stage 1, backward: chains each visible Gaussian's summed projected gradients (mean2d, conic,
// opacity, colour, depth) to its parameters and to the camera pose (left perturbation of
// camera_from_world, ξ = (ρ, φ), translation first; SPEC, Conventions), following the CPU
// reference's derivation: conic → Σ' → (Σ_c, J) → (Σ, t) → (log-scale, quaternion, mean).

@group(0) @binding(0) var<uniform> params: RenderParams;
@group(0) @binding(1) var<storage, read> gaussians: array<f32>;
@group(0) @binding(2) var<storage, read> sh: array<f32>;
@group(0) @binding(3) var<storage, read> projected: array<f32>;
@group(0) @binding(4) var<storage, read> projected_grads: array<f32>;
// Per Gaussian (stride 20): mean (3), log-scale (3), quaternion (4), opacity logit, mean2d (2),
// pose (6), unused.
@group(0) @binding(5) var<storage, read_write> param_grads: array<f32>;
@group(0) @binding(6) var<storage, read_write> sh_grads: array<f32>;

fn outer_rows(a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, k: u32) -> vec3<f32> {
    // Column k of the matrix with rows a, b, c.
    return vec3<f32>(a[k], b[k], c[k]);
}

@compute @workgroup_size(256)
fn project_backward(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 256u;
    let n = params.counts.x;
    if i >= n {
        return;
    }
    let out = i * 20u;
    for (var k = 0u; k < 20u; k = k + 1u) {
        param_grads[out + k] = 0.0;
    }
    let k_count = params.counts.y;
    let pbase = i * PROJ_STRIDE;
    let rect_x0 = bitcast<u32>(projected[pbase + 12u]);
    let rect_x1 = bitcast<u32>(projected[pbase + 14u]);
    let geo = compute_geometry(i);
    if rect_x0 > rect_x1 || !geo.valid {
        for (var k = 0u; k < k_count * 3u; k = k + 1u) {
            sh_grads[i * k_count * 3u + k] = 0.0;
        }
        return;
    }
    let gb = i * 10u;
    let dl_mean2d = vec2<f32>(projected_grads[gb], projected_grads[gb + 1u]);
    let dl_conic = vec3<f32>(projected_grads[gb + 2u], projected_grads[gb + 3u], projected_grads[gb + 4u]);
    let dl_opacity = projected_grads[gb + 5u];
    let dl_color = vec3<f32>(projected_grads[gb + 6u], projected_grads[gb + 7u], projected_grads[gb + 8u]);
    let dl_depth = projected_grads[gb + 9u];
    let opacity = projected[pbase + 6u];
    let t = geo.t;
    let fx = params.intrinsics.x;
    let fy = params.intrinsics.y;

    let g_logit = dl_opacity * opacity * (1.0 - opacity);

    let g = i * 12u;
    let mean = vec3<f32>(gaussians[g], gaussians[g + 1u], gaussians[g + 2u]);
    let g_dir = sh_color_backward(i, mean - params.center.xyz, dl_color);

    // Conic Q = Σ'^-1: ∂L/∂Σ' = -Q Ḡ Q, Ḡ the symmetric gradient of Q.
    let qa = projected[pbase + 2u];
    let qb = projected[pbase + 3u];
    let qc = projected[pbase + 4u];
    let gq = mat2x2<f32>(vec2<f32>(dl_conic.x, 0.5 * dl_conic.y), vec2<f32>(0.5 * dl_conic.y, dl_conic.z));
    let q = mat2x2<f32>(vec2<f32>(qa, qb), vec2<f32>(qb, qc));
    let g2 = (q * gq * q) * -1.0;
    // g2 is symmetric; rows equal columns. g2j = G2 J (2 x 3), rows r.
    let g2j0 = g2[0][0] * geo.j0 + g2[0][1] * geo.j1;
    let g2j1 = g2[1][0] * geo.j0 + g2[1][1] * geo.j1;
    // Ḡ_c = Jᵀ G2 J: row r = J[0][r] g2j0 + J[1][r] g2j1.
    let gc0 = geo.j0.x * g2j0 + geo.j1.x * g2j1;
    let gc1 = geo.j0.y * g2j0 + geo.j1.y * g2j1;
    let gc2 = geo.j0.z * g2j0 + geo.j1.z * g2j1;
    // Ḡ_J = 2 G2 J Σ_c: row r, column c = 2 Σ_k g2j_r[k] Σ_c[k][c].
    let gj0 = 2.0 * (g2j0.x * geo.c0 + g2j0.y * geo.c1 + g2j0.z * geo.c2);
    let gj1 = 2.0 * (g2j1.x * geo.c0 + g2j1.y * geo.c1 + g2j1.z * geo.c2);

    let iz = 1.0 / t.z;
    let iz2 = iz * iz;
    var g_t = vec3<f32>(0.0, 0.0, dl_depth);
    g_t.x = g_t.x + dl_mean2d.x * fx * iz;
    g_t.y = g_t.y + dl_mean2d.y * fy * iz;
    g_t.z = g_t.z - (dl_mean2d.x * fx * t.x + dl_mean2d.y * fy * t.y) * iz2;
    g_t.z = g_t.z - (gj0.x * fx + gj1.y * fy) * iz2;
    if geo.ratios_free.x {
        g_t.x = g_t.x - gj0.z * fx * iz2;
        g_t.z = g_t.z + gj0.z * 2.0 * fx * t.x * iz2 * iz;
    } else {
        g_t.z = g_t.z + gj0.z * fx * geo.ratios.x * iz2;
    }
    if geo.ratios_free.y {
        g_t.y = g_t.y - gj1.z * fy * iz2;
        g_t.z = g_t.z + gj1.z * 2.0 * fy * t.y * iz2 * iz;
    } else {
        g_t.z = g_t.z + gj1.z * fy * geo.ratios.y * iz2;
    }

    // Σ_c = W Σ Wᵀ: Ḡ_Σ = Wᵀ Ḡ_c W; camera rotation φ adds 2 tr(Ḡ_c [e_k]x Σ_c).
    let w0 = params.rot0.xyz;
    let w1 = params.rot1.xyz;
    let w2 = params.rot2.xyz;
    // A = Wᵀ Ḡ_c: row a = Σ_k W[k][a] Ḡ_c[k].
    let a0 = w0.x * gc0 + w1.x * gc1 + w2.x * gc2;
    let a1 = w0.y * gc0 + w1.y * gc1 + w2.y * gc2;
    let a2 = w0.z * gc0 + w1.z * gc1 + w2.z * gc2;
    // Ḡ_Σ = A W: row a = Σ_k A[a][k] W[k].
    let gs0 = a0.x * w0 + a0.y * w1 + a0.z * w2;
    let gs1 = a1.x * w0 + a1.y * w1 + a1.z * w2;
    let gs2 = a2.x * w0 + a2.y * w1 + a2.z * w2;
    // P = Σ_c Ḡ_c: row a = Σ_k Σ_c[a][k] Ḡ_c[k].
    let p0 = geo.c0.x * gc0 + geo.c0.y * gc1 + geo.c0.z * gc2;
    let p1 = geo.c1.x * gc0 + geo.c1.y * gc1 + geo.c1.z * gc2;
    let p2 = geo.c2.x * gc0 + geo.c2.y * gc1 + geo.c2.z * gc2;
    let pose_rot_cov = vec3<f32>(2.0 * (p1.z - p2.y), 2.0 * (p2.x - p0.z), 2.0 * (p0.y - p1.x));

    // Σ = M Mᵀ, M = R S: Ḡ_M = 2 Ḡ_Σ M.
    let s = geo.scale;
    let m0 = geo.r0 * s;
    let m1 = geo.r1 * s;
    let m2 = geo.r2 * s;
    let gm0 = 2.0 * (gs0.x * m0 + gs0.y * m1 + gs0.z * m2);
    let gm1 = 2.0 * (gs1.x * m0 + gs1.y * m1 + gs1.z * m2);
    let gm2 = 2.0 * (gs2.x * m0 + gs2.y * m1 + gs2.z * m2);
    // ∂L/∂s_j = Σ_a Ḡ_M[a][j] R[a][j]; log-scale: times s_j.
    let ds = gm0 * geo.r0 + gm1 * geo.r1 + gm2 * geo.r2;
    let g_log_scale = ds * s;
    // Ḡ_R[a][b] = Ḡ_M[a][b] s_b.
    let gr0 = gm0 * s;
    let gr1 = gm1 * s;
    let gr2 = gm2 * s;
    let u = geo.unit_quat;
    let qw = u.x;
    let qx = u.y;
    let qy = u.z;
    let qz = u.w;
    let gqn = vec4<f32>(
        2.0 * (-qz * gr0.y + qy * gr0.z + qz * gr1.x - qx * gr1.z - qy * gr2.x + qx * gr2.y),
        2.0 * (qy * gr0.y + qz * gr0.z + qy * gr1.x - qw * gr1.z + qz * gr2.x + qw * gr2.y)
            - 4.0 * qx * (gr1.y + gr2.z),
        2.0 * (qx * gr0.y + qw * gr0.z + qx * gr1.x + qz * gr1.z - qw * gr2.x + qz * gr2.y)
            - 4.0 * qy * (gr0.x + gr2.z),
        2.0 * (-qw * gr0.y + qx * gr0.z + qw * gr1.x + qy * gr1.z + qx * gr2.x + qy * gr2.y)
            - 4.0 * qz * (gr0.x + gr1.y),
    );
    let g_quat = (gqn - u * dot(gqn, u)) / geo.quat_norm;

    // t = W μ + t_cw: ∂L/∂μ = Wᵀ g_t + g_dir.
    let g_mean = w0 * g_t.x + w1 * g_t.y + w2 * g_t.z + g_dir;
    // Pose: δt = ρ + φ x t, δdir = Wᵀ ρ.
    let w_gdir = vec3<f32>(dot(w0, g_dir), dot(w1, g_dir), dot(w2, g_dir));
    let pose_t = g_t + w_gdir;
    let pose_r = cross(t, g_t) + pose_rot_cov;

    param_grads[out] = g_mean.x;
    param_grads[out + 1u] = g_mean.y;
    param_grads[out + 2u] = g_mean.z;
    param_grads[out + 3u] = g_log_scale.x;
    param_grads[out + 4u] = g_log_scale.y;
    param_grads[out + 5u] = g_log_scale.z;
    param_grads[out + 6u] = g_quat.x;
    param_grads[out + 7u] = g_quat.y;
    param_grads[out + 8u] = g_quat.z;
    param_grads[out + 9u] = g_quat.w;
    param_grads[out + 10u] = g_logit;
    param_grads[out + 11u] = dl_mean2d.x;
    param_grads[out + 12u] = dl_mean2d.y;
    param_grads[out + 13u] = pose_t.x;
    param_grads[out + 14u] = pose_t.y;
    param_grads[out + 15u] = pose_t.z;
    param_grads[out + 16u] = pose_r.x;
    param_grads[out + 17u] = pose_r.y;
    param_grads[out + 18u] = pose_r.z;
}
