// Exclusive prefix sum of u32 values, in place, in blocks of 512 (256 threads x 2 values).
// scan_blocks scans each block and writes the block totals; add_block_offsets adds the scanned
// totals of the level above back. Hillis-Steele within the workgroup: no subgroup operations.

struct ScanParams {
    n: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> block_sums: array<u32>;

var<workgroup> partial: array<u32, 256>;

@compute @workgroup_size(256)
fn scan_blocks(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let block = wid.x + wid.y * nwg.x;
    let blocks = (params.n + 511u) / 512u;
    if block >= blocks {
        return;
    }
    let i0 = block * 512u + 2u * lid;
    var a = 0u;
    var b = 0u;
    if i0 < params.n {
        a = data[i0];
    }
    if i0 + 1u < params.n {
        b = data[i0 + 1u];
    }
    partial[lid] = a + b;
    workgroupBarrier();
    for (var offset = 1u; offset < 256u; offset = offset * 2u) {
        var v = partial[lid];
        if lid >= offset {
            v = v + partial[lid - offset];
        }
        workgroupBarrier();
        partial[lid] = v;
        workgroupBarrier();
    }
    let inclusive = partial[lid];
    let exclusive = inclusive - (a + b);
    if i0 < params.n {
        data[i0] = exclusive;
    }
    if i0 + 1u < params.n {
        data[i0 + 1u] = exclusive + a;
    }
    if lid == 255u {
        block_sums[block] = inclusive;
    }
}

@compute @workgroup_size(256)
fn add_block_offsets(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let block = wid.x + wid.y * nwg.x;
    let blocks = (params.n + 511u) / 512u;
    if block >= blocks {
        return;
    }
    let offset = block_sums[block];
    let i0 = block * 512u + lid;
    if i0 < params.n {
        data[i0] = data[i0] + offset;
    }
    if i0 + 256u < params.n {
        data[i0 + 256u] = data[i0 + 256u] + offset;
    }
}
