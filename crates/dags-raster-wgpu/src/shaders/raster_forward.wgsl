// Stage 4, forward: front-to-back blending per pixel (SPEC, Rasteriser), the CPU reference's
// rule: a Gaussian contributes when the pixel lies in its extent box, power >= -k²/2 and
// α = min(α_max, o·exp(power)) >= α_min; one that would bring T below T_min is not blended
// and ends the pixel. Writes colour, D_acc, A, the static weight and the summed blending
// weight per Gaussian (float atomics).

@group(0) @binding(0) var<uniform> params: RenderParams;
@group(0) @binding(1) var<storage, read> tile_ranges: array<u32>;
@group(0) @binding(2) var<storage, read> tile_values: array<u32>;
@group(0) @binding(3) var<storage, read> projected: array<f32>;
// Per pixel (stride 8): r, g, b, D_acc, A, static weight, final T, unused.
@group(0) @binding(4) var<storage, read_write> pixels: array<f32>;
@group(0) @binding(5) var<storage, read_write> gaussian_weight: array<AtomicF32>;

@compute @workgroup_size(16, 16)
fn rasterize_forward(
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

    if lindex == 0u {
        atomicStore(&done_count, 0u);
    }
    workgroupBarrier();
    var done = !inside;
    if done {
        atomicAdd(&done_count, 1u);
    }
    var trans = 1.0;
    var color = vec3<f32>(0.0);
    var depth = 0.0;
    var alpha_sum = 0.0;
    var static_sum = 0.0;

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
            let power = gaussian_power(j, pixel - a.xy);
            if power < power_extent {
                continue;
            }
            let b = batch_b[j];
            let alpha = min(alpha_max, b.y * exp(power));
            if alpha < alpha_min {
                continue;
            }
            if trans * (1.0 - alpha) < trans_min {
                done = true;
                atomicAdd(&done_count, 1u);
                break;
            }
            let w = alpha * trans;
            color = color + w * batch_c[j].xyz;
            depth = depth + w * b.z;
            alpha_sum = alpha_sum + w;
            static_sum = static_sum + w * b.w;
            atomic_add_f32_gaussian_weight(batch_id[j], w);
            trans = trans * (1.0 - alpha);
        }
    }
    if inside {
        let base = (py * params.dims.x + px) * 8u;
        pixels[base] = color.x;
        pixels[base + 1u] = color.y;
        pixels[base + 2u] = color.z;
        pixels[base + 3u] = depth;
        pixels[base + 4u] = alpha_sum;
        pixels[base + 5u] = select(1.0, static_sum / alpha_sum, alpha_sum > 0.0);
        pixels[base + 6u] = trans;
        pixels[base + 7u] = 0.0;
    }
}
