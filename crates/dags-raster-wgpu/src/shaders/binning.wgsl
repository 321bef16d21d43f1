// Stages 2-3: tile intersection lists. Gaussians are first sorted by depth (radix sort, stable,
// so equal depths keep index order); gather_counts puts their tile counts in that order, a
// prefix sum gives each its output offset, emit_intersections writes (tile id, Gaussian id)
// pairs in depth order, and a stable sort by tile id then yields per-tile lists ordered by
// (depth, id) as on the CPU. tile_ranges finds each tile's [start, end) in the sorted list.

struct BinParams {
    n: u32,
    intersections: u32,
    tiles_x: u32,
    tiles: u32,
}

@group(0) @binding(0) var<uniform> bin_params: BinParams;
@group(0) @binding(1) var<storage, read> tile_counts: array<u32>;
@group(0) @binding(2) var<storage, read> sorted_ids: array<u32>;
@group(0) @binding(3) var<storage, read_write> offsets: array<u32>;
@group(0) @binding(4) var<storage, read> projected: array<f32>;
@group(0) @binding(5) var<storage, read_write> tile_keys: array<u32>;
@group(0) @binding(6) var<storage, read_write> tile_values: array<u32>;
@group(0) @binding(7) var<storage, read_write> tile_ranges: array<u32>;

fn thread_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 256u;
}

@compute @workgroup_size(256)
fn gather_counts(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let j = thread_index(gid, nwg);
    if j < bin_params.n {
        offsets[j] = tile_counts[sorted_ids[j]];
    }
}

@compute @workgroup_size(256)
fn emit_intersections(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let j = thread_index(gid, nwg);
    if j >= bin_params.n {
        return;
    }
    let id = sorted_ids[j];
    if tile_counts[id] == 0u {
        return;
    }
    let base = id * PROJ_STRIDE;
    let x0 = bitcast<u32>(projected[base + 12u]) / TILE;
    let y0 = bitcast<u32>(projected[base + 13u]) / TILE;
    let x1 = bitcast<u32>(projected[base + 14u]) / TILE;
    let y1 = bitcast<u32>(projected[base + 15u]) / TILE;
    var out = offsets[j];
    for (var ty = y0; ty <= y1; ty = ty + 1u) {
        for (var tx = x0; tx <= x1; tx = tx + 1u) {
            tile_keys[out] = ty * bin_params.tiles_x + tx;
            tile_values[out] = id;
            out = out + 1u;
        }
    }
}

@compute @workgroup_size(256)
fn find_tile_ranges(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = thread_index(gid, nwg);
    let m = bin_params.intersections;
    if i >= m {
        return;
    }
    let tile = tile_keys[i];
    if i == 0u || tile_keys[i - 1u] != tile {
        tile_ranges[2u * tile] = i;
    }
    if i + 1u == m || tile_keys[i + 1u] != tile {
        tile_ranges[2u * tile + 1u] = i + 1u;
    }
}
