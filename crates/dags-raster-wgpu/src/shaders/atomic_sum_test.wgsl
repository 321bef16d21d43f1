// Test kernel: every thread adds values[i] to bins[i % bin_count] with the float-atomic add
// of the active variant (native or compare-exchange). Heavy contention on purpose.

struct Params {
    n: u32,
    bin_count: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> values: array<f32>;
@group(0) @binding(2) var<storage, read_write> bins: array<AtomicF32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 256u;
    if i < params.n {
        atomic_add_f32_bins(i % params.bin_count, values[i]);
    }
}
