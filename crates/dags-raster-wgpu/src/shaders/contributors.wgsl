// Contribution records: for each requested pixel, the top_k Gaussians by blending weight
// (largest first, ties by lower id), walking the pixel's tile list with the forward's rule.
// One thread per requested pixel; the running top-k list lives in the output buffer.

@group(0) @binding(0) var<uniform> params: RenderParams;
@group(0) @binding(1) var<storage, read> tile_ranges: array<u32>;
@group(0) @binding(2) var<storage, read> tile_values: array<u32>;
@group(0) @binding(3) var<storage, read> projected: array<f32>;
// Requested pixels as (u, v) pairs.
@group(0) @binding(4) var<storage, read> request: array<u32>;
// Per requested pixel: count, then top_k (id, weight bits) pairs.
@group(0) @binding(5) var<storage, read_write> records: array<u32>;

fn better(weight: f32, id: u32, other_weight: f32, other_id: u32) -> bool {
    return weight > other_weight || (weight == other_weight && id < other_id);
}

@compute @workgroup_size(64)
fn pixel_contributors(@builtin(global_invocation_id) gid: vec3<u32>) {
    let r = gid.x;
    if r >= params.counts.z {
        return;
    }
    let top_k = params.counts.w;
    let px = request[2u * r];
    let py = request[2u * r + 1u];
    let tiles_x = params.dims.z;
    let tile = (py / TILE) * tiles_x + px / TILE;
    let start = tile_ranges[2u * tile];
    let end = max(tile_ranges[2u * tile + 1u], start);
    let alpha_min = params.thresholds.x;
    let alpha_max = params.thresholds.y;
    let trans_min = params.thresholds.z;
    let power_extent = params.thresholds.w;
    let out = r * (1u + 2u * top_k);
    var count = 0u;
    var trans = 1.0;
    for (var e = start; e < end; e = e + 1u) {
        let id = tile_values[e];
        let base = id * PROJ_STRIDE;
        let x_lo = bitcast<u32>(projected[base + 12u]);
        let y_lo = bitcast<u32>(projected[base + 13u]);
        let x_hi = bitcast<u32>(projected[base + 14u]);
        let y_hi = bitcast<u32>(projected[base + 15u]);
        if px < x_lo || px > x_hi || py < y_lo || py > y_hi {
            continue;
        }
        let d = vec2<f32>(f32(px) - projected[base], f32(py) - projected[base + 1u]);
        let power = -0.5 * (projected[base + 2u] * d.x * d.x + projected[base + 4u] * d.y * d.y)
            - projected[base + 3u] * d.x * d.y;
        if power < power_extent {
            continue;
        }
        let alpha = min(alpha_max, projected[base + 6u] * exp(power));
        if alpha < alpha_min {
            continue;
        }
        if trans * (1.0 - alpha) < trans_min {
            break;
        }
        let w = alpha * trans;
        trans = trans * (1.0 - alpha);
        if top_k == 0u {
            continue;
        }
        // Insert (id, w) into the sorted list of length count (capped at top_k).
        var slot = count;
        if count == top_k {
            let last = out + 1u + 2u * (top_k - 1u);
            if !better(w, id, bitcast<f32>(records[last + 1u]), records[last]) {
                continue;
            }
            slot = top_k - 1u;
        } else {
            count = count + 1u;
        }
        loop {
            if slot == 0u {
                break;
            }
            let prev = out + 1u + 2u * (slot - 1u);
            if !better(w, id, bitcast<f32>(records[prev + 1u]), records[prev]) {
                break;
            }
            records[prev + 2u] = records[prev];
            records[prev + 3u] = records[prev + 1u];
            slot = slot - 1u;
        }
        let at = out + 1u + 2u * slot;
        records[at] = id;
        records[at + 1u] = bitcast<u32>(w);
    }
    records[out] = count;
}
