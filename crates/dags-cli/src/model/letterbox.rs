//! Letterbox: resize keeping the aspect ratio and pad to the model's input, as
//! `dags_slam.semantics.onnx_runtime.letterbox` does, and the image → tensor conversion
//! (`to_tensor`).
//!
//! Geometry: `scale = min(H / h, W / w)`; centred (ultralytics) rounds the resized size half to
//! even (Python's `round`) and pads `round(d − 0.1)` on the left/top with `d` half the spare
//! width/height; top-left (YOLOX) truncates the resized size and pads only right/bottom. The
//! resized size is kept within `1..=W` × `1..=H`. Resampling is OpenCV's bilinear, or
//! pixel-area averaging when shrinking both axes with `area_downscale` ([`super::resize`]); the
//! pad value is grey 114. Boxes map back with `(x − pad) / scale`, clipped to the frame.

use super::resize::{resize_area_u8, resize_linear_u8};
use crate::error::{EdgeError, EdgeResult};

/// The letterbox pad grey of both model families.
pub const PAD_VALUE: u8 = 114;

/// Resize-and-pad transform: input pixel = original pixel · `scale` + (`pad_x`, `pad_y`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    pub scale: f64,
    pub pad_x: usize,
    pub pad_y: usize,
    pub resized_w: usize,
    pub resized_h: usize,
}

impl Letterbox {
    /// The transform of a `w` × `h` frame into a `width` × `height` input.
    pub fn geometry(
        w: usize,
        h: usize,
        width: usize,
        height: usize,
        centred: bool,
    ) -> EdgeResult<Self> {
        if w < 1 || h < 1 || width < 1 || height < 1 {
            return Err(EdgeError::invalid(
                "letterbox",
                format!("empty image ({h}, {w}) or target ({height}, {width})"),
            ));
        }
        let scale = (height as f64 / h as f64).min(width as f64 / w as f64);
        let (new_w, new_h) = if centred {
            (
                (w as f64 * scale).round_ties_even(),
                (h as f64 * scale).round_ties_even(),
            )
        } else {
            ((w as f64 * scale).trunc(), (h as f64 * scale).trunc())
        };
        let new_w = (new_w as usize).clamp(1, width);
        let new_h = (new_h as usize).clamp(1, height);
        let (pad_x, pad_y) = if centred {
            let dw = (width - new_w) as f64 / 2.0;
            let dh = (height - new_h) as f64 / 2.0;
            (
                (dw - 0.1).round_ties_even().max(0.0) as usize,
                (dh - 0.1).round_ties_even().max(0.0) as usize,
            )
        } else {
            (0, 0)
        };
        Ok(Self {
            scale,
            pad_x,
            pad_y,
            resized_w: new_w,
            resized_h: new_h,
        })
    }

    /// Box `x1 y1 x2 y2` in input pixels → original pixels, clipped to `0..=w` × `0..=h`.
    pub fn to_original(&self, b: [f64; 4], w: usize, h: usize) -> [f64; 4] {
        let x = |v: f64| ((v - self.pad_x as f64) / self.scale).clamp(0.0, w as f64);
        let y = |v: f64| ((v - self.pad_y as f64) / self.scale).clamp(0.0, h as f64);
        [x(b[0]), y(b[1]), x(b[2]), y(b[3])]
    }
}

/// The `width` × `height` × 3 letterboxed image of the `w` × `h` × 3 frame `image` (any
/// channel order; it is kept).
pub fn letterbox(
    image: &[u8],
    w: usize,
    h: usize,
    width: usize,
    height: usize,
    centred: bool,
    area_downscale: bool,
) -> EdgeResult<(Vec<u8>, Letterbox)> {
    let lb = Letterbox::geometry(w, h, width, height, centred)?;
    if image.len() != w * h * 3 {
        return Err(EdgeError::invalid(
            "letterbox",
            format!("image of {} bytes is not {w}x{h}x3", image.len()),
        ));
    }
    let (nw, nh) = (lb.resized_w, lb.resized_h);
    let resized;
    let pixels: &[u8] = if (nw, nh) != (w, h) {
        let shrink = nw < w && nh < h;
        resized = if area_downscale && shrink {
            resize_area_u8(image, w, h, 3, nw, nh)
        } else {
            resize_linear_u8(image, w, h, 3, nw, nh)
        };
        &resized
    } else {
        image
    };
    let mut canvas = vec![PAD_VALUE; width * height * 3];
    for y in 0..nh {
        let dst = ((lb.pad_y + y) * width + lb.pad_x) * 3;
        canvas[dst..dst + nw * 3].copy_from_slice(&pixels[y * nw * 3..(y + 1) * nw * 3]);
    }
    Ok((canvas, lb))
}

/// How a model takes its image tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TensorLayout {
    /// NCHW (`true`) or NHWC.
    pub channels_first: bool,
    /// Divide by 255 (0-1 input) or keep 0-255.
    pub scale01: bool,
    /// Reverse the channel order (the RGB frame becomes BGR).
    pub swap_rb: bool,
}

/// `(H, W, 3)` uint8 → float32 batch of one in the model's layout (`to_tensor`).
pub fn to_tensor(image: &[u8], width: usize, height: usize, layout: TensorLayout) -> Vec<f32> {
    let n = width * height;
    let value = |v: u8| {
        if layout.scale01 {
            v as f32 / 255.0
        } else {
            v as f32
        }
    };
    let src_channel = |c: usize| if layout.swap_rb { 2 - c } else { c };
    let mut out = vec![0f32; n * 3];
    if layout.channels_first {
        for c in 0..3 {
            let s = src_channel(c);
            for (i, o) in out[c * n..(c + 1) * n].iter_mut().enumerate() {
                *o = value(image[i * 3 + s]);
            }
        }
    } else {
        for i in 0..n {
            for c in 0..3 {
                out[i * 3 + c] = value(image[i * 3 + src_channel(c)]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centred_geometry_of_the_bus_photo() {
        // 810x1080 into 320: scale 0.2963, 240x320, 40 px each side.
        let lb = Letterbox::geometry(810, 1080, 320, 320, true).unwrap();
        assert_eq!(
            (lb.resized_w, lb.resized_h, lb.pad_x, lb.pad_y),
            (240, 320, 40, 0)
        );
        // 1280x720 into 320: 320x180, dh = 70 -> round(69.9) = 70.
        let lb = Letterbox::geometry(1280, 720, 320, 320, true).unwrap();
        assert_eq!(
            (lb.resized_w, lb.resized_h, lb.pad_x, lb.pad_y),
            (320, 180, 0, 70)
        );
        // Odd spare: 5 px -> dw = 2.5 -> round(2.4) = 2 on the left.
        let lb = Letterbox::geometry(15, 20, 20, 20, true).unwrap();
        assert_eq!((lb.resized_w, lb.pad_x), (15, 2));
    }

    #[test]
    fn centred_size_rounds_half_to_even_top_left_truncates() {
        // 5 * (2/4)... w = 5, h = 4 into 2x2: scale 0.4 -> 2.0 x 1.6: centred 2 x 2, top-left 2 x 1.
        let c = Letterbox::geometry(5, 4, 2, 2, true).unwrap();
        assert_eq!((c.resized_w, c.resized_h), (2, 2));
        let t = Letterbox::geometry(5, 4, 2, 2, false).unwrap();
        assert_eq!((t.resized_w, t.resized_h, t.pad_x, t.pad_y), (2, 1, 0, 0));
        // 2.5 rounds to 2 (Python's round): w = 5 into width 5 with scale 0.5 via height.
        let e = Letterbox::geometry(5, 10, 5, 5, true).unwrap();
        assert_eq!(e.resized_w, 2);
    }

    #[test]
    fn extreme_aspect_keeps_one_pixel() {
        let lb = Letterbox::geometry(4000, 1, 320, 320, false).unwrap();
        assert_eq!((lb.resized_w, lb.resized_h), (320, 1));
        assert!(Letterbox::geometry(0, 1, 320, 320, false).is_err());
    }

    #[test]
    fn boxes_map_back_and_clip() {
        let lb = Letterbox {
            scale: 0.5,
            pad_x: 10,
            pad_y: 0,
            resized_w: 50,
            resized_h: 100,
        };
        let b = lb.to_original([5.0, 10.0, 40.0, 250.0], 100, 200);
        assert_eq!(b, [0.0, 20.0, 60.0, 200.0]);
    }

    #[test]
    fn canvas_is_padded_with_grey_and_holds_the_image() {
        let img = vec![7u8; 4 * 2 * 3];
        let (canvas, lb) = letterbox(&img, 4, 2, 4, 4, true, true).unwrap();
        assert_eq!(
            (lb.pad_x, lb.pad_y, lb.resized_w, lb.resized_h),
            (0, 1, 4, 2)
        );
        assert!(canvas[..4 * 3].iter().all(|&v| v == PAD_VALUE));
        assert!(canvas[4 * 3..3 * 4 * 3].iter().all(|&v| v == 7));
        assert!(canvas[3 * 4 * 3..].iter().all(|&v| v == PAD_VALUE));
        let (canvas, _) = letterbox(&img, 4, 2, 4, 4, false, false).unwrap();
        assert!(canvas[..2 * 4 * 3].iter().all(|&v| v == 7));
    }

    #[test]
    fn tensor_layouts() {
        let img = [10u8, 20, 30, 40, 50, 60]; // 2x1 RGB
        let nchw = to_tensor(
            &img,
            2,
            1,
            TensorLayout {
                channels_first: true,
                scale01: false,
                swap_rb: true,
            },
        );
        assert_eq!(nchw, vec![30.0, 60.0, 20.0, 50.0, 10.0, 40.0]);
        let nhwc = to_tensor(
            &img,
            2,
            1,
            TensorLayout {
                channels_first: false,
                scale01: true,
                swap_rb: false,
            },
        );
        assert_eq!(nhwc[0], 10.0 / 255.0);
        assert_eq!(nhwc[5], 60.0 / 255.0);
    }
}
