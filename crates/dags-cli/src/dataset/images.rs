//! Image readers of sequence folders (`dags_slam.datasets.images`), with the same checks and
//! messages, each naming the file.
//!
//! * colour: 8-bit PNG/JPEG → H×W×3 `u8` **RGB**; a grey image is replicated to three channels,
//!   an alpha channel dropped.
//! * depth: single-channel `u16` PNG → `f32` metres, `(value as f64 / depth_scale) as f32`
//!   (numpy's `(image.astype(float64) / depth_scale).astype(float32)`); 0 = missing.
//! * instance masks `masks/<stem>.png`: single-channel `u16` (or `u8`) ids → `u16`.
//! * dynamic masks `dynamic/<stem>.png`: single-channel `u8`, `> 127` = moving surface.
//!
//! Decoding gives what OpenCV's `cv2.imread(path, IMREAD_UNCHANGED)` gives Python, channel for
//! channel (see [`load_image`]): PNG pixels are identical (lossless; palette, 1/2/4-bit grey and
//! tRNS expanded the way libpng does for OpenCV). JPEG is decoded by the `image` crate
//! (zune-jpeg), not libjpeg-turbo: equal on the baseline colour (4:2:0) and grey JPEGs tried,
//! but not guaranteed for every file (other chroma subsampling, progressive or damaged files
//! may differ by a few levels). The format is told from the content; only PNG and JPEG are read
//! (OpenCV also reads BMP, TIFF, WebP, ...).

use std::io::Cursor;
use std::path::Path;

use image::{DynamicImage, ImageFormat, ImageReader};

use super::intrinsics::Intrinsics;
use crate::error::{EdgeError, EdgeResult};

/// Samples of a decoded image, interleaved row-major.
#[derive(Debug, Clone, PartialEq)]
pub enum Samples {
    U8(Vec<u8>),
    U16(Vec<u16>),
}

impl Samples {
    /// numpy's name of the sample type.
    pub fn dtype(&self) -> &'static str {
        match self {
            Samples::U8(_) => "uint8",
            Samples::U16(_) => "uint16",
        }
    }
}

/// An image as `cv2.imread(path, IMREAD_UNCHANGED)` sees it: 1, 3 or 4 channels of `u8` or
/// `u16` (colour in RGB(A) order here, where OpenCV has BGR(A)).
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    pub width: usize,
    pub height: usize,
    pub channels: usize,
    pub samples: Samples,
}

/// The PNG colour type of the IHDR chunk (0 grey, 2 RGB, 3 palette, 4 grey+alpha, 6 RGBA).
fn png_colour_type(bytes: &[u8]) -> Option<u8> {
    let signature = b"\x89PNG\r\n\x1a\n";
    (bytes.len() > 25 && bytes.starts_with(signature) && &bytes[12..16] == b"IHDR")
        .then(|| bytes[25])
}

/// Grey+alpha as OpenCV returns it: 1 channel for a grey PNG whose transparency (tRNS) was
/// expanded to alpha (OpenCV ignores tRNS for grey images), otherwise 4 channels g, g, g, a.
fn grey_alpha<T: Copy>(samples: Vec<T>, grey_with_trns: bool) -> (usize, Vec<T>) {
    if grey_with_trns {
        (1, samples.chunks_exact(2).map(|p| p[0]).collect())
    } else {
        let rgba = samples
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0], p[1]])
            .collect();
        (4, rgba)
    }
}

/// Decodes a PNG or JPEG file as OpenCV's `IMREAD_UNCHANGED` would (no EXIF rotation).
pub fn load_image(path: &Path) -> EdgeResult<Decoded> {
    if !path.is_file() {
        return Err(EdgeError::file(path, "image file not found"));
    }
    let unreadable = || EdgeError::file(path, "unreadable image (not a valid PNG/JPEG file)");
    let bytes = std::fs::read(path).map_err(|_| unreadable())?;
    let grey_with_trns = png_colour_type(&bytes) == Some(0);
    let reader = ImageReader::new(Cursor::new(&bytes))
        .with_guessed_format()
        .map_err(|_| unreadable())?;
    if !matches!(reader.format(), Some(ImageFormat::Png | ImageFormat::Jpeg)) {
        return Err(unreadable());
    }
    let image = reader.decode().map_err(|_| unreadable())?;
    let (width, height) = (image.width() as usize, image.height() as usize);
    let (channels, samples) = match image {
        DynamicImage::ImageLuma8(b) => (1, Samples::U8(b.into_raw())),
        DynamicImage::ImageLumaA8(b) => {
            let (c, s) = grey_alpha(b.into_raw(), grey_with_trns);
            (c, Samples::U8(s))
        }
        DynamicImage::ImageRgb8(b) => (3, Samples::U8(b.into_raw())),
        DynamicImage::ImageRgba8(b) => (4, Samples::U8(b.into_raw())),
        DynamicImage::ImageLuma16(b) => (1, Samples::U16(b.into_raw())),
        DynamicImage::ImageLumaA16(b) => {
            let (c, s) = grey_alpha(b.into_raw(), grey_with_trns);
            (c, Samples::U16(s))
        }
        DynamicImage::ImageRgb16(b) => (3, Samples::U16(b.into_raw())),
        DynamicImage::ImageRgba16(b) => (4, Samples::U16(b.into_raw())),
        _ => return Err(unreadable()),
    };
    Ok(Decoded {
        width,
        height,
        channels,
        samples,
    })
}

fn check_size(path: &Path, image: &Decoded, size: Option<(usize, usize)>) -> EdgeResult<()> {
    match size {
        Some((w, h)) if (image.width, image.height) != (w, h) => Err(EdgeError::file(
            path,
            format!(
                "image is {}x{} but the intrinsics say {w}x{h}",
                image.width, image.height
            ),
        )),
        _ => Ok(()),
    }
}

/// A colour image as H×W×3 `u8` RGB; `size` (width, height), when given, must match.
pub fn read_rgb(path: &Path, size: Option<(usize, usize)>) -> EdgeResult<Vec<u8>> {
    let image = load_image(path)?;
    let Samples::U8(samples) = &image.samples else {
        return Err(EdgeError::file(
            path,
            format!("colour image must be 8-bit, got {}", image.samples.dtype()),
        ));
    };
    let rgb: Vec<u8> = match image.channels {
        1 => samples.iter().flat_map(|&g| [g, g, g]).collect(),
        3 => samples.clone(),
        4 => samples
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        n => {
            return Err(EdgeError::file(
                path,
                format!("colour image has {n} channels"),
            ))
        }
    };
    check_size(path, &image, size)?;
    Ok(rgb)
}

/// A `u16` depth PNG as `f32` metres (`value / intrinsics.depth_scale`); its size must be the
/// intrinsics' width × height.
pub fn read_depth(path: &Path, intrinsics: &Intrinsics) -> EdgeResult<Vec<f32>> {
    let image = load_image(path)?;
    let values = match (&image.samples, image.channels) {
        (Samples::U16(values), 1) => values,
        (samples, channels) => {
            return Err(EdgeError::file(
                path,
                format!(
                    "depth image must be single-channel uint16, got {channels} channel(s) of {}",
                    samples.dtype()
                ),
            ))
        }
    };
    let size = (intrinsics.width as usize, intrinsics.height as usize);
    check_size(path, &image, Some(size))?;
    let scale = intrinsics.depth_scale;
    Ok(values
        .iter()
        .map(|&v| (f64::from(v) / scale) as f32)
        .collect())
}

/// `masks/<stem>.png` as `u16` instance ids (0 = background); `u8` PNGs are widened.
pub fn read_instance_mask(path: &Path, size: Option<(usize, usize)>) -> EdgeResult<Vec<u16>> {
    let image = load_image(path)?;
    let ids = match (&image.samples, image.channels) {
        (Samples::U16(v), 1) => v.clone(),
        (Samples::U8(v), 1) => v.iter().map(|&x| u16::from(x)).collect(),
        _ => {
            return Err(EdgeError::file(
                path,
                "instance mask must be a single-channel uint16 PNG",
            ))
        }
    };
    check_size(path, &image, size)?;
    Ok(ids)
}

/// `dynamic/<stem>.png` (`u8`, 255 = moving) as a mask: true where the value is above 127.
pub fn read_dynamic_mask(path: &Path, size: Option<(usize, usize)>) -> EdgeResult<Vec<bool>> {
    let image = load_image(path)?;
    let Samples::U8(values) = &image.samples else {
        return Err(EdgeError::file(
            path,
            "dynamic mask must be a single-channel uint8 PNG",
        ));
    };
    if image.channels != 1 {
        return Err(EdgeError::file(
            path,
            "dynamic mask must be a single-channel uint8 PNG",
        ));
    }
    check_size(path, &image, size)?;
    Ok(values.iter().map(|&v| v > 127).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::testdir::TestDir;
    use image::{ImageBuffer, Luma, LumaA, Rgb, Rgba};

    #[test]
    fn colour_conversions() {
        let dir = TestDir::new("img_colour");
        let rgb = dir.path().join("rgb.png");
        ImageBuffer::from_fn(3, 2, |u, v| Rgb([u as u8, v as u8, 200]))
            .save(&rgb)
            .unwrap();
        assert_eq!(
            read_rgb(&rgb, Some((3, 2))).unwrap(),
            vec![0, 0, 200, 1, 0, 200, 2, 0, 200, 0, 1, 200, 1, 1, 200, 2, 1, 200]
        );
        let rgba = dir.path().join("rgba.png");
        ImageBuffer::from_fn(2, 1, |u, _| Rgba([10 + u as u8, 20, 30, 40]))
            .save(&rgba)
            .unwrap();
        assert_eq!(read_rgb(&rgba, None).unwrap(), vec![10, 20, 30, 11, 20, 30]);
        let grey = dir.path().join("grey.png");
        ImageBuffer::from_fn(2, 1, |u, _| Luma([7 + u as u8]))
            .save(&grey)
            .unwrap();
        assert_eq!(read_rgb(&grey, None).unwrap(), vec![7, 7, 7, 8, 8, 8]);
        let la = dir.path().join("la.png");
        ImageBuffer::from_fn(2, 1, |u, _| LumaA([7 + u as u8, 9]))
            .save(&la)
            .unwrap();
        assert_eq!(read_rgb(&la, None).unwrap(), vec![7, 7, 7, 8, 8, 8]);
        assert_eq!(load_image(&la).unwrap().channels, 4);
        let wide = dir.path().join("wide.png");
        ImageBuffer::from_fn(2, 1, |_, _| Rgb([1u16, 2, 3]))
            .save(&wide)
            .unwrap();
        assert_eq!(
            read_rgb(&wide, None).unwrap_err().to_string(),
            format!("{}: colour image must be 8-bit, got uint16", wide.display())
        );
        assert_eq!(
            read_rgb(&rgb, Some((4, 2))).unwrap_err().to_string(),
            format!("{}: image is 3x2 but the intrinsics say 4x2", rgb.display())
        );
    }

    #[test]
    fn depth_scaling_and_checks() {
        let dir = TestDir::new("img_depth");
        let path = dir.path().join("d.png");
        let values = [0u16, 1, 5000, 12345, 65535, 3];
        ImageBuffer::from_fn(3, 2, |u, v| Luma([values[(v * 3 + u) as usize]]))
            .save(&path)
            .unwrap();
        let k = Intrinsics::new(100.0, 100.0, 1.5, 1.0, 3, 2, 5000.0, None).unwrap();
        let depth = read_depth(&path, &k).unwrap();
        let expected: Vec<f32> = values
            .iter()
            .map(|&v| (f64::from(v) / 5000.0) as f32)
            .collect();
        assert_eq!(depth, expected);
        assert_eq!(depth[2], 1.0);
        assert_eq!(depth[1].to_bits(), 0x3951b717); // float32(1 / 5000), as numpy rounds it
                                                    // Dividing in f32 would round 12345 / 5000 differently from numpy's float64 division.
        assert_eq!(depth[3], 2.469f32);
        let k1000 = Intrinsics {
            depth_scale: 1000.0,
            ..k
        };
        assert_eq!(read_depth(&path, &k1000).unwrap()[3], 12.345f32);
        let small = Intrinsics { width: 4, ..k };
        assert_eq!(
            read_depth(&path, &small).unwrap_err().to_string(),
            format!(
                "{}: image is 3x2 but the intrinsics say 4x2",
                path.display()
            )
        );
        let grey8 = dir.path().join("g8.png");
        ImageBuffer::from_fn(3, 2, |_, _| Luma([1u8]))
            .save(&grey8)
            .unwrap();
        assert_eq!(
            read_depth(&grey8, &k).unwrap_err().to_string(),
            format!(
                "{}: depth image must be single-channel uint16, got 1 channel(s) of uint8",
                grey8.display()
            )
        );
        let rgb16 = dir.path().join("rgb16.png");
        ImageBuffer::from_fn(3, 2, |_, _| Rgb([1u16, 2, 3]))
            .save(&rgb16)
            .unwrap();
        assert_eq!(
            read_depth(&rgb16, &k).unwrap_err().to_string(),
            format!(
                "{}: depth image must be single-channel uint16, got 3 channel(s) of uint16",
                rgb16.display()
            )
        );
    }

    #[test]
    fn masks_and_unreadable_files() {
        let dir = TestDir::new("img_masks");
        let ids8 = dir.path().join("ids8.png");
        ImageBuffer::from_fn(2, 1, |u, _| Luma([u as u8 * 3]))
            .save(&ids8)
            .unwrap();
        assert_eq!(read_instance_mask(&ids8, Some((2, 1))).unwrap(), vec![0, 3]);
        let ids16 = dir.path().join("ids16.png");
        ImageBuffer::from_fn(2, 1, |u, _| Luma([u as u16 * 700]))
            .save(&ids16)
            .unwrap();
        assert_eq!(read_instance_mask(&ids16, None).unwrap(), vec![0, 700]);
        let dynamic = dir.path().join("dyn.png");
        ImageBuffer::from_fn(4, 1, |u, _| Luma([[0u8, 127, 128, 255][u as usize]]))
            .save(&dynamic)
            .unwrap();
        assert_eq!(
            read_dynamic_mask(&dynamic, None).unwrap(),
            vec![false, false, true, true]
        );
        assert_eq!(
            read_dynamic_mask(&ids16, None).unwrap_err().to_string(),
            format!(
                "{}: dynamic mask must be a single-channel uint8 PNG",
                ids16.display()
            )
        );
        let rgb = dir.path().join("rgb.png");
        ImageBuffer::from_fn(2, 1, |_, _| Rgb([1u8, 2, 3]))
            .save(&rgb)
            .unwrap();
        assert_eq!(
            read_instance_mask(&rgb, None).unwrap_err().to_string(),
            format!(
                "{}: instance mask must be a single-channel uint16 PNG",
                rgb.display()
            )
        );
        let junk = dir.write("junk.png", "not an image");
        assert_eq!(
            read_rgb(&junk, None).unwrap_err().to_string(),
            format!(
                "{}: unreadable image (not a valid PNG/JPEG file)",
                junk.display()
            )
        );
        let missing = dir.path().join("none.png");
        assert_eq!(
            read_rgb(&missing, None).unwrap_err().to_string(),
            format!("{}: image file not found", missing.display())
        );
    }

    /// PNG variants written by Pillow 10 from `a = np.arange(12).reshape(3, 4)`:
    /// `Image.fromarray(a * 20 > 100)` (1-bit grey), `Image.fromarray((a * 20).astype(np.uint8))`
    /// and `Image.fromarray((a * 1000).astype(np.uint16))` saved with `transparency=0` (grey
    /// with tRNS, 8 and 16 bit), a 3-colour palette `(a % 3)` with `transparency=0`, and RGB
    /// `(a * 20, a * 10, 255 - a * 20)` with `transparency=(0, 0, 255)`. The expected channels
    /// and values are what OpenCV 5.1's `cv2.imread(path, cv2.IMREAD_UNCHANGED)` returns (its
    /// BGR(A) order turned into RGB(A)).
    #[test]
    fn png_variants_as_opencv_reads_them() {
        let dir = TestDir::new("img_variants");
        let read = |name: &str, bytes: &[u8]| load_image(&dir.write_bytes(name, bytes)).unwrap();
        let d = read("bit1.png", BIT1_PNG);
        assert_eq!((d.channels, d.width, d.height), (1, 4, 3));
        assert_eq!(
            d.samples,
            Samples::U8(vec![0, 0, 0, 0, 0, 0, 255, 255, 255, 255, 255, 255])
        );
        // OpenCV ignores tRNS of grey images: one channel.
        let d = read("ltrns.png", LTRNS_PNG);
        assert_eq!(d.channels, 1);
        assert_eq!(d.samples, Samples::U8((0..12).map(|k| k * 20).collect()));
        let d = read("l16trns.png", L16TRNS_PNG);
        assert_eq!(d.channels, 1);
        assert_eq!(d.samples, Samples::U16((0..12).map(|k| k * 1000).collect()));
        // Palette and RGB with tRNS: four channels.
        let d = read("p3trns.png", P3TRNS_PNG);
        assert_eq!(d.channels, 4);
        let Samples::U8(s) = d.samples else {
            panic!("8-bit")
        };
        assert_eq!(&s[..12], &[0, 0, 0, 0, 10, 20, 30, 255, 200, 100, 50, 255]);
        let d = read("rgbtrns.png", RGBTRNS_PNG);
        assert_eq!(d.channels, 4);
        let Samples::U8(s) = d.samples else {
            panic!("8-bit")
        };
        assert_eq!(&s[..8], &[0, 0, 255, 0, 20, 10, 235, 255]);
        let k = Intrinsics::new(10.0, 10.0, 2.0, 1.5, 4, 3, 5000.0, None).unwrap();
        let depth = read_depth(&dir.path().join("l16trns.png"), &k).unwrap();
        assert_eq!(depth[5], 1.0);
    }

    const BIT1_PNG: &[u8] = b"\
      \x89\x50\x4e\x47\x0d\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x48\x44\x52\x00\x00\x00\x04\x00\x00\
      \x00\x03\x01\x00\x00\x00\x00\x9c\x8f\x93\x6b\x00\x00\x00\x0e\x49\x44\x41\x54\x78\x9c\x63\
      \x60\x60\x30\x60\xf8\x00\x00\x01\x86\x01\x21\xa7\x0b\x8d\xab\x00\x00\x00\x00\x49\x45\x4e\
      \x44\xae\x42\x60\x82";
    const LTRNS_PNG: &[u8] = b"\
      \x89\x50\x4e\x47\x0d\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x48\x44\x52\x00\x00\x00\x04\x00\x00\
      \x00\x03\x08\x00\x00\x00\x00\x91\x9f\xf1\x1a\x00\x00\x00\x02\x74\x52\x4e\x53\x00\x00\x76\
      \x93\xcd\x38\x00\x00\x00\x17\x49\x44\x41\x54\x78\x9c\x63\x64\x10\x11\x11\x61\x0c\x10\x11\
      \x11\x61\x09\x10\x11\x11\x01\x00\x09\x38\x01\x5b\x69\xf3\x89\x5b\x00\x00\x00\x00\x49\x45\
      \x4e\x44\xae\x42\x60\x82";
    const L16TRNS_PNG: &[u8] = b"\
      \x89\x50\x4e\x47\x0d\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x48\x44\x52\x00\x00\x00\x04\x00\x00\
      \x00\x03\x10\x00\x00\x00\x00\xc1\x0f\x2d\x59\x00\x00\x00\x02\x74\x52\x4e\x53\x00\x00\x76\
      \x93\xcd\x38\x00\x00\x00\x1f\x49\x44\x41\x54\x78\x9c\x63\x64\x60\x60\x7e\xc1\xf2\x82\xe5\
      \x05\x23\xff\x02\x16\x08\x43\xde\x81\xe5\x05\xcb\x0b\xe6\x17\x00\x71\xa2\x09\x5c\xb2\x90\
      \xa6\xb6\x00\x00\x00\x00\x49\x45\x4e\x44\xae\x42\x60\x82";
    const P3TRNS_PNG: &[u8] = b"\
      \x89\x50\x4e\x47\x0d\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x48\x44\x52\x00\x00\x00\x04\x00\x00\
      \x00\x03\x02\x03\x00\x00\x00\xc9\x9a\x46\x55\x00\x00\x00\x09\x50\x4c\x54\x45\x00\x00\x00\
      \x0a\x14\x1e\xc8\x64\x32\x51\xa4\xe3\x93\x00\x00\x00\x01\x74\x52\x4e\x53\x00\x40\xe6\xd8\
      \x66\x00\x00\x00\x0e\x49\x44\x41\x54\x78\x9c\x63\x90\x60\xf2\x64\x52\x05\x00\x01\x8a\x00\
      \x8b\xa9\xa7\x50\xb3\x00\x00\x00\x00\x49\x45\x4e\x44\xae\x42\x60\x82";
    const RGBTRNS_PNG: &[u8] = b"\
      \x89\x50\x4e\x47\x0d\x0a\x1a\x0a\x00\x00\x00\x0d\x49\x48\x44\x52\x00\x00\x00\x04\x00\x00\
      \x00\x03\x08\x02\x00\x00\x00\x3b\x96\x39\x91\x00\x00\x00\x06\x74\x52\x4e\x53\x00\x00\x00\
      \x00\x00\xff\x43\xa4\xe8\x1c\x00\x00\x00\x17\x49\x44\x41\x54\x78\x9c\x63\x64\x60\xf8\x2f\
      \xc2\xf5\x06\x82\x58\x02\x34\x36\x60\xe7\x00\x00\xed\x3a\x0c\xb3\x56\xc8\x1e\x2d\x00\x00\
      \x00\x00\x49\x45\x4e\x44\xae\x42\x60\x82";
}
