// Stage 4, backward: walks each pixel front to back again with the forward's decisions and,
// from the final outputs X, gets the contribution behind Gaussian i as X − X≤ᵢ, so
// ∂L/∂αᵢ = Tᵢ (g·xᵢ) − g·(X − X≤ᵢ)/(1 − αᵢ) for the outputs x = (rgb, depth, 1) with loss
// gradient g (the CPU reference's formulation). Per-Gaussian gradients of the projected
// quantities are summed with float atomics (native or compare-exchange).

@group(0) @binding(0) var<uniform> params: RenderParams;
@group(0) @binding(1) var<storage, read> tile_ranges: array<u32>;
@group(0) @binding(2) var<storage, read> tile_values: array<u32>;
@group(0) @binding(3) var<storage, read> projected: array<f32>;
@group(0) @binding(4) var<storage, read> pixels: array<f32>;
// Per pixel (stride 5): ∂L/∂(r, g, b, D_acc, A).
@group(0) @binding(5) var<storage, read> pixel_grads: array<f32>;
// Per Gaussian (stride 10): mean2d (2), conic (3), opacity, colour (3), depth.
@group(0) @binding(6) var<storage, read_write> projected_grads: array<AtomicF32>;

fn add_grad(id: u32, k: u32, value: f32) {
    if value != 0.0 {
        atomic_add_f32_projected_grads(id * 10u + k, value);
    }
}

@compute @workgroup_size(16, 16)
fn rasterize_backward(
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(local_invocation_index) lindex: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let tile = linear_group(wid, nwg);
    let tiles_x = params.dims.z;
    let tile_count = tiles_x * params.dims.w;
    if tile >= tile_count {
        return;
    }
    let px = (tile % tiles_x) * TILE + lid.x;
    let py = (tile / tiles_x) * TILE + lid.y;
    let inside = px < params.dims.x && py < params.dims.y;
    let start = tile_ranges[2u * tile];
    let end = max(tile_ranges[2u * tile + 1u], start);
    let alpha_min = params.thresholds.x;
    let alpha_max = params.thresholds.y;
    let trans_min = params.thresholds.z;
    let power_extent = params.thresholds.w;
    let pixel = vec2<f32>(f32(px), f32(py));

    var fin_color = vec3<f32>(0.0);
    var fin_depth = 0.0;
    var fin_alpha = 0.0;
    var g_color = vec3<f32>(0.0);
    var g_depth = 0.0;
    var g_alpha = 0.0;
    if inside {
        let p = py * params.dims.x + px;
        fin_color = vec3<f32>(pixels[8u * p], pixels[8u * p + 1u], pixels[8u * p + 2u]);
        fin_depth = pixels[8u * p + 3u];
        fin_alpha = pixels[8u * p + 4u];
        g_color = vec3<f32>(pixel_grads[5u * p], pixel_grads[5u * p + 1u], pixel_grads[5u * p + 2u]);
        g_depth = pixel_grads[5u * p + 3u];
        g_alpha = pixel_grads[5u * p + 4u];
    }
    if lindex == 0u {
        atomicStore(&done_count, 0u);
    }
    workgroupBarrier();
    // A pixel without loss gradient contributes nothing: it is done from the start.
    var done = !inside || (all(g_color == vec3<f32>(0.0)) && g_depth == 0.0 && g_alpha == 0.0);
    if done {
        atomicAdd(&done_count, 1u);
    }
    var trans = 1.0;
    var acc_color = vec3<f32>(0.0);
    var acc_depth = 0.0;
    var acc_alpha = 0.0;

    for (var batch_start = start; batch_start < end; batch_start = batch_start + BATCH) {
        workgroupBarrier();
        if lindex == 0u {
            done_snapshot = atomicLoad(&done_count);
        }
        if workgroupUniformLoad(&done_snapshot) == 256u {
            break;
        }
        let load_index = batch_start + lindex;
        if load_index < end {
            load_batch(lindex, tile_values[load_index]);
        }
        workgroupBarrier();
        let batch_len = min(BATCH, end - batch_start);
        for (var j = 0u; j < batch_len; j = j + 1u) {
            if done {
                break;
            }
            if !in_rect(j, px, py) {
                continue;
            }
            let a = batch_a[j];
            let d = pixel - a.xy;
            let power = gaussian_power(j, d);
            if power < power_extent {
                continue;
            }
            let b = batch_b[j];
            let gauss = exp(power);
            let raw = b.y * gauss;
            let clamped = raw > alpha_max;
            let alpha = select(raw, alpha_max, clamped);
            if alpha < alpha_min {
                continue;
            }
            if trans * (1.0 - alpha) < trans_min {
                done = true;
                atomicAdd(&done_count, 1u);
                break;
            }
            let w = alpha * trans;
            let color = batch_c[j].xyz;
            acc_color = acc_color + w * color;
            acc_depth = acc_depth + w * b.z;
            acc_alpha = acc_alpha + w;
            let front = dot(g_color, color) + g_depth * b.z + g_alpha;
            let behind = dot(g_color, fin_color - acc_color) + g_depth * (fin_depth - acc_depth)
                + g_alpha * (fin_alpha - acc_alpha);
            let dl_dalpha = trans * front - behind / (1.0 - alpha);
            let id = batch_id[j];
            add_grad(id, 6u, w * g_color.x);
            add_grad(id, 7u, w * g_color.y);
            add_grad(id, 8u, w * g_color.z);
            add_grad(id, 9u, w * g_depth);
            trans = trans * (1.0 - alpha);
            if !clamped {
                add_grad(id, 5u, dl_dalpha * gauss);
                let dp = dl_dalpha * alpha;
                add_grad(id, 2u, -0.5 * d.x * d.x * dp);
                add_grad(id, 3u, -d.x * d.y * dp);
                add_grad(id, 4u, -0.5 * d.y * d.y * dp);
                add_grad(id, 0u, (a.z * d.x + a.w * d.y) * dp);
                add_grad(id, 1u, (a.w * d.x + b.x * d.y) * dp);
            }
        }
    }
}
