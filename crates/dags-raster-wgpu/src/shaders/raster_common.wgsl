// Per-tile batching shared by the forward, backward and contributor kernels: one workgroup
// of 16 x 16 threads per tile, one thread per pixel; the tile's depth-ordered Gaussians are
// loaded 256 at a time into workgroup memory.

const BATCH: u32 = 256u;

// mean.x, mean.y, conic.a, conic.b
var<workgroup> batch_a: array<vec4<f32>, 256>;
// conic.c, opacity, depth, static_prob
var<workgroup> batch_b: array<vec4<f32>, 256>;
// colour rgb, unused
var<workgroup> batch_c: array<vec4<f32>, 256>;
// pixel rect packed: x_lo | x_hi << 16, y_lo | y_hi << 16
var<workgroup> batch_rect: array<vec2<u32>, 256>;
var<workgroup> batch_id: array<u32, 256>;
var<workgroup> done_count: atomic<u32>;
var<workgroup> done_snapshot: u32;

fn load_batch(slot: u32, id: u32) {
    let base = id * PROJ_STRIDE;
    batch_a[slot] = vec4<f32>(projected[base], projected[base + 1u], projected[base + 2u], projected[base + 3u]);
    batch_b[slot] = vec4<f32>(projected[base + 4u], projected[base + 6u], projected[base + 5u], projected[base + 10u]);
    batch_c[slot] = vec4<f32>(projected[base + 7u], projected[base + 8u], projected[base + 9u], 0.0);
    let r = vec4<u32>(
        bitcast<u32>(projected[base + 12u]),
        bitcast<u32>(projected[base + 13u]),
        bitcast<u32>(projected[base + 14u]),
        bitcast<u32>(projected[base + 15u]),
    );
    batch_rect[slot] = vec2<u32>(r.x | (r.z << 16u), r.y | (r.w << 16u));
    batch_id[slot] = id;
}

fn in_rect(slot: u32, px: u32, py: u32) -> bool {
    let r = batch_rect[slot];
    return px >= (r.x & 0xFFFFu) && px <= (r.x >> 16u) && py >= (r.y & 0xFFFFu) && py <= (r.y >> 16u);
}

// power = -(a dx² + c dy²)/2 - b dx dy at offset d = pixel - mean.
fn gaussian_power(slot: u32, d: vec2<f32>) -> f32 {
    let a = batch_a[slot];
    let c = batch_b[slot].x;
    return -0.5 * (a.z * d.x * d.x + c * d.y * d.y) - a.w * d.x * d.y;
}
