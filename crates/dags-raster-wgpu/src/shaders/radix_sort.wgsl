// Stable least-significant-digit radix sort of (u32 key, u32 value) pairs, 4 bits per pass.
// Each workgroup owns a block of 1024 elements (256 threads x 4). Per pass:
//   radix_histogram: digit counts per block, stored digit-major (hist[digit * blocks + block]);
//   (prefix sum of hist, done by scan.wgsl) gives each (digit, block) its global start;
//   radix_scatter: ranks elements inside the block stably by four 1-bit splits (workgroup
//   scans, no subgroups), then writes each element to start + rank.

const BLOCK: u32 = 1024u;
const ITEMS: u32 = 4u;
const THREADS: u32 = 256u;

struct SortParams {
    n: u32,
    shift: u32,
    blocks: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: SortParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> values_in: array<u32>;
@group(0) @binding(3) var<storage, read_write> hist: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> values_out: array<u32>;

var<workgroup> local_hist: array<atomic<u32>, 16>;
var<workgroup> digit_start: array<u32, 16>;
var<workgroup> scan_buf: array<u32, 256>;
var<workgroup> staged: array<u32, 1024>;

fn block_index(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.x + wid.y * nwg.x;
}

@compute @workgroup_size(256)
fn radix_histogram(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let block = block_index(wid, nwg);
    if block >= params.blocks {
        return;
    }
    if lid < 16u {
        atomicStore(&local_hist[lid], 0u);
    }
    workgroupBarrier();
    for (var k = 0u; k < ITEMS; k = k + 1u) {
        let g = block * BLOCK + lid * ITEMS + k;
        if g < params.n {
            let digit = (keys_in[g] >> params.shift) & 15u;
            atomicAdd(&local_hist[digit], 1u);
        }
    }
    workgroupBarrier();
    if lid < 16u {
        hist[lid * params.blocks + block] = atomicLoad(&local_hist[lid]);
    }
}

// Exclusive scan of one value per thread over the workgroup; returns (exclusive, total).
fn workgroup_exclusive_scan(lid: u32, value: u32) -> vec2<u32> {
    scan_buf[lid] = value;
    workgroupBarrier();
    for (var offset = 1u; offset < THREADS; offset = offset * 2u) {
        var v = scan_buf[lid];
        if lid >= offset {
            v = v + scan_buf[lid - offset];
        }
        workgroupBarrier();
        scan_buf[lid] = v;
        workgroupBarrier();
    }
    let inclusive = scan_buf[lid];
    let total = scan_buf[THREADS - 1u];
    workgroupBarrier();
    return vec2<u32>(inclusive - value, total);
}

@compute @workgroup_size(256)
fn radix_scatter(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let block = block_index(wid, nwg);
    if block >= params.blocks {
        return;
    }
    if lid < 16u {
        atomicStore(&local_hist[lid], 0u);
    }
    workgroupBarrier();
    // packed = digit << 16 | local index; elements past n get digit 15 and stay last.
    var packed: array<u32, 4>;
    for (var k = 0u; k < ITEMS; k = k + 1u) {
        let local_index = lid * ITEMS + k;
        let g = block * BLOCK + local_index;
        var digit = 15u;
        if g < params.n {
            digit = (keys_in[g] >> params.shift) & 15u;
            atomicAdd(&local_hist[digit], 1u);
        }
        packed[k] = (digit << 16u) | local_index;
    }
    for (var bit = 0u; bit < 4u; bit = bit + 1u) {
        var zeros = 0u;
        for (var k = 0u; k < ITEMS; k = k + 1u) {
            zeros = zeros + (1u - ((packed[k] >> (16u + bit)) & 1u));
        }
        let scanned = workgroup_exclusive_scan(lid, zeros);
        var zeros_before = scanned.x;
        let total_zeros = scanned.y;
        var destination: array<u32, 4>;
        for (var k = 0u; k < ITEMS; k = k + 1u) {
            let position = lid * ITEMS + k;
            if ((packed[k] >> (16u + bit)) & 1u) == 0u {
                destination[k] = zeros_before;
                zeros_before = zeros_before + 1u;
            } else {
                destination[k] = total_zeros + (position - zeros_before);
            }
        }
        for (var k = 0u; k < ITEMS; k = k + 1u) {
            staged[destination[k]] = packed[k];
        }
        workgroupBarrier();
        for (var k = 0u; k < ITEMS; k = k + 1u) {
            packed[k] = staged[lid * ITEMS + k];
        }
        workgroupBarrier();
    }
    if lid == 0u {
        var running = 0u;
        for (var d = 0u; d < 16u; d = d + 1u) {
            digit_start[d] = running;
            running = running + atomicLoad(&local_hist[d]);
        }
    }
    workgroupBarrier();
    let valid = min(params.n - min(params.n, block * BLOCK), BLOCK);
    for (var k = 0u; k < ITEMS; k = k + 1u) {
        let position = lid * ITEMS + k;
        let local_index = packed[k] & 0xFFFFu;
        if local_index < valid {
            let digit = packed[k] >> 16u;
            let rank = position - digit_start[digit];
            let destination = hist[digit * params.blocks + block] + rank;
            let g = block * BLOCK + local_index;
            keys_out[destination] = keys_in[g];
            values_out[destination] = values_in[g];
        }
    }
}
