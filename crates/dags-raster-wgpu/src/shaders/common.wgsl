// Shared declarations of the rasteriser kernels: render parameters (camera, thresholds,
// sizes) and the layout of one projected Gaussian (16 floats).

struct RenderParams {
    // fx, fy, cx, cy
    intrinsics: vec4<f32>,
    // Rows of the rotation W of camera_from_world (w unused).
    rot0: vec4<f32>,
    rot1: vec4<f32>,
    rot2: vec4<f32>,
    // Translation of camera_from_world.
    translation: vec4<f32>,
    // Camera centre in world coordinates.
    center: vec4<f32>,
    // Clamp range of x/z and y/z in the projection Jacobian: min_x, max_x, min_y, max_y.
    tan_limits: vec4<f32>,
    // alpha_min, alpha_max, transmittance_min, power_extent (-k^2 / 2)
    thresholds: vec4<f32>,
    // extent_sigma, near, low_pass, unused
    extra: vec4<f32>,
    // width, height, tiles_x, tiles_y
    dims: vec4<u32>,
    // Gaussian count, SH coefficients per channel, contributor pixels, top_k
    counts: vec4<u32>,
}

// Projected Gaussian record (stride 16 f32):
// 0-1 mean2d, 2-4 conic (a, b, c), 5 depth, 6 opacity, 7-9 colour, 10 static_prob (1 - M),
// 11 unused, 12-15 inclusive pixel rect x_lo, y_lo, x_hi, y_hi as u32 bit patterns
// (x_lo > x_hi for culled Gaussians).
const PROJ_STRIDE: u32 = 16u;

const TILE: u32 = 16u;
const F32_MAX: f32 = 3.4028235e38;

fn is_finite(x: f32) -> bool {
    return abs(x) <= F32_MAX;
}

fn linear_group(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.x + wid.y * nwg.x;
}
