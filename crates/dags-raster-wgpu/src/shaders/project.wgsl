// Stage 1, forward: per-Gaussian EWA projection (SPEC, Rasteriser), identical in its decisions
// to the CPU reference: Σ = R S Sᵀ Rᵀ, Σ_c = W Σ Wᵀ, Σ' = J Σ_c Jᵀ + low_pass·I (J with x/z,
// y/z clamped 15 % beyond the image), near-plane cull, cull on a non-positive-definite Σ',
// opacity below alpha_min, or an extent box with no pixel centre. Writes the projected record,
// the power floor, the number of tiles touched and the depth sort key (f32 bits; culled: 0xFFFFFFFF).

@group(0) @binding(0) var<uniform> params: RenderParams;
// Per Gaussian (stride 12): mean xyz, log-scale xyz, quaternion wxyz, opacity logit, M.
@group(0) @binding(1) var<storage, read> gaussians: array<f32>;
@group(0) @binding(2) var<storage, read> sh: array<f32>;
@group(0) @binding(3) var<storage, read_write> projected: array<f32>;
@group(0) @binding(4) var<storage, read_write> tile_counts: array<u32>;
@group(0) @binding(5) var<storage, read_write> depth_keys: array<u32>;
@group(0) @binding(6) var<storage, read_write> ids: array<u32>;

fn write_culled(i: u32) {
    let base = i * PROJ_STRIDE;
    for (var k = 0u; k < 12u; k = k + 1u) {
        projected[base + k] = 0.0;
    }
    projected[base + 12u] = bitcast<f32>(1u);
    projected[base + 13u] = bitcast<f32>(1u);
    projected[base + 14u] = bitcast<f32>(0u);
    projected[base + 15u] = bitcast<f32>(0u);
}

@compute @workgroup_size(256)
fn project(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 256u;
    let n = params.counts.x;
    if i >= n {
        return;
    }
    ids[i] = i;
    depth_keys[i] = 0xFFFFFFFFu;
    tile_counts[i] = 0u;
    let geo = compute_geometry(i);
    if !geo.valid {
        write_culled(i);
        return;
    }
    let a = geo.cov2d.x;
    let b = geo.cov2d.y;
    let c = geo.cov2d.z;
    // Conic as the CPU reference's `conic_of`: when a·c overflows (a Gaussian far larger than
    // the image) the determinant is formed from Σ' / max(a, c), so it covers the image.
    if !is_finite(a) || !is_finite(b) || !is_finite(c) {
        write_culled(i);
        return;
    }
    var conic = vec3<f32>(0.0);
    let det = a * c - b * b;
    if is_finite(det) {
        if !(det > 0.0) {
            write_culled(i);
            return;
        }
        let inv_det = 1.0 / det;
        conic = vec3<f32>(c * inv_det, -b * inv_det, a * inv_det);
    } else {
        let s = max(a, c);
        let an = a / s;
        let bn = b / s;
        let cn = c / s;
        let det_n = an * cn - bn * bn;
        if !(det_n > 0.0) {
            write_culled(i);
            return;
        }
        let k = 1.0 / (det_n * s);
        conic = vec3<f32>(cn * k, -bn * k, an * k);
    }
    let g = i * 12u;
    let opacity = 1.0 / (1.0 + exp(-gaussians[g + 10u]));
    if opacity < params.thresholds.x {
        write_culled(i);
        return;
    }
    let t = geo.t;
    let fx = params.intrinsics.x;
    let fy = params.intrinsics.y;
    let mean2d = vec2<f32>(fx * t.x / t.z + params.intrinsics.z, fy * t.y / t.z + params.intrinsics.w);
    // Pixel box of the smaller of the k-sigma ellipse and the ellipse outside which
    // α < α_min (power floor, with the CPU reference's slack): work saving only.
    var power_floor = params.thresholds.w;
    if params.thresholds.x > 0.0 {
        power_floor = max(log(params.thresholds.x / opacity) - 1e-4, params.thresholds.w);
    }
    let r2 = -2.0 * power_floor;
    let rx = sqrt(r2 * a) + 1e-3;
    let ry = sqrt(r2 * c) + 1e-3;
    let w_max = f32(params.dims.x) - 1.0;
    let h_max = f32(params.dims.y) - 1.0;
    let x_lo = max(ceil(mean2d.x - rx), 0.0);
    let x_hi = min(floor(mean2d.x + rx), w_max);
    let y_lo = max(ceil(mean2d.y - ry), 0.0);
    let y_hi = min(floor(mean2d.y + ry), h_max);
    if !(x_lo <= x_hi && y_lo <= y_hi) {
        write_culled(i);
        return;
    }
    let rect = vec4<u32>(u32(x_lo), u32(y_lo), u32(x_hi), u32(y_hi));
    let tiles = (rect.z / TILE + 1u - rect.x / TILE) * (rect.w / TILE + 1u - rect.y / TILE);
    let mean = vec3<f32>(gaussians[g], gaussians[g + 1u], gaussians[g + 2u]);
    let color = sh_color(i, mean - params.center.xyz);
    let base = i * PROJ_STRIDE;
    projected[base] = mean2d.x;
    projected[base + 1u] = mean2d.y;
    projected[base + 2u] = conic.x;
    projected[base + 3u] = conic.y;
    projected[base + 4u] = conic.z;
    projected[base + 5u] = t.z;
    projected[base + 6u] = opacity;
    projected[base + 7u] = color.x;
    projected[base + 8u] = color.y;
    projected[base + 9u] = color.z;
    projected[base + 10u] = 1.0 - gaussians[g + 11u];
    projected[base + 11u] = power_floor;
    projected[base + 12u] = bitcast<f32>(rect.x);
    projected[base + 13u] = bitcast<f32>(rect.y);
    projected[base + 14u] = bitcast<f32>(rect.z);
    projected[base + 15u] = bitcast<f32>(rect.w);
    tile_counts[i] = tiles;
    depth_keys[i] = bitcast<u32>(t.z);
}
