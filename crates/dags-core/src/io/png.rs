//! PNG images as the sequence readers need them (SPEC, File formats): 8-bit colour or grey
//! (`rgb/`), 16-bit grey (`depth/`, `masks/`), 8-bit grey (`dynamic/`), decoded by the `png`
//! crate. Palette and sub-byte images are expanded to 8 bits (a palette's transparency to an
//! alpha channel); 16-bit samples are returned in native order; otherwise the channels stay
//! as stored (grey, grey + alpha, RGB, RGBA): a grey or RGB image's transparent-colour chunk
//! (tRNS) adds no alpha channel, as with OpenCV's unchanged read.

use std::io::Cursor;
use std::path::Path;

use crate::error::{CoreError, CoreResult};

/// Decoded samples, row-major, `channels` interleaved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PngSamples {
    U8(Vec<u8>),
    U16(Vec<u16>),
}

/// A decoded PNG.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PngImage {
    pub width: usize,
    pub height: usize,
    /// 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA.
    pub channels: usize,
    pub samples: PngSamples,
}

fn format_error(path: &Path, reason: impl std::fmt::Display) -> CoreError {
    CoreError::FileFormat {
        path: path.display().to_string(),
        reason: format!("not a readable PNG image: {reason}"),
    }
}

/// Reads and decodes the PNG at `path`. A missing file is [`CoreError::Io`], anything that
/// does not decode (truncated, not a PNG, bad CRC) is [`CoreError::FileFormat`], both naming
/// the path.
pub fn read_png(path: impl AsRef<Path>) -> CoreResult<PngImage> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| CoreError::Io {
        path: path.display().to_string(),
        kind: e.kind(),
        reason: e.to_string(),
    })?;
    decode_png(&bytes).map_err(|e| format_error(path, e))
}

/// Decodes PNG bytes (errors as text; [`read_png`] adds the path).
pub fn decode_png(bytes: &[u8]) -> Result<PngImage, String> {
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(|e| e.to_string())?;
    let stored = reader.info().color_type;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| "image too large".to_string())?;
    let mut buffer = vec![0u8; size];
    let info = reader.next_frame(&mut buffer).map_err(|e| e.to_string())?;
    buffer.truncate(info.buffer_size());
    let (width, height) = (info.width as usize, info.height as usize);
    let mut channels = info.color_type.samples();
    // EXPAND turns a grey or RGB image's tRNS colour into an alpha channel: drop it again.
    let strip_alpha = matches!(stored, png::ColorType::Grayscale | png::ColorType::Rgb)
        && channels == stored.samples() + 1;
    let samples = match info.bit_depth {
        png::BitDepth::Sixteen => {
            let values = buffer
                .chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]]));
            PngSamples::U16(keep_colour(values, channels, strip_alpha))
        }
        png::BitDepth::Eight if strip_alpha => {
            PngSamples::U8(keep_colour(buffer.into_iter(), channels, true))
        }
        png::BitDepth::Eight => PngSamples::U8(buffer),
        other => return Err(format!("unexpected bit depth {other:?} after expansion")),
    };
    if strip_alpha {
        channels -= 1;
    }
    let expected = width * height * channels;
    let got = match &samples {
        PngSamples::U8(v) => v.len(),
        PngSamples::U16(v) => v.len(),
    };
    if got != expected {
        return Err(format!(
            "decoded {got} samples for {width}x{height}x{channels}"
        ));
    }
    Ok(PngImage {
        width,
        height,
        channels,
        samples,
    })
}

/// The samples of `channels`-interleaved pixels, without the last channel when `strip_alpha`.
fn keep_colour<T>(values: impl Iterator<Item = T>, channels: usize, strip_alpha: bool) -> Vec<T> {
    if !strip_alpha {
        return values.collect();
    }
    values
        .enumerate()
        .filter(|(i, _)| (i + 1) % channels != 0)
        .map(|(_, v)| v)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Encodes with the `png` crate's encoder (a second implementation of the format).
    fn encode(
        width: u32,
        height: u32,
        color: png::ColorType,
        depth: png::BitDepth,
        data: &[u8],
    ) -> Vec<u8> {
        encode_with(width, height, color, depth, data, |_| {})
    }

    fn encode_with(
        width: u32,
        height: u32,
        color: png::ColorType,
        depth: png::BitDepth,
        data: &[u8],
        extra: impl FnOnce(&mut png::Encoder<&mut Vec<u8>>),
    ) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, width, height);
            enc.set_color(color);
            enc.set_depth(depth);
            enc.set_filter(png::Filter::Paeth);
            extra(&mut enc);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(data).unwrap();
        }
        out
    }

    #[test]
    fn palettes_expand_to_their_colours_and_transparency_to_alpha() {
        let palette = [10u8, 20, 30, 200, 100, 0, 0, 255, 0];
        let index = [0u8, 1, 2, 1, 0, 2];
        let colour = |i: u8| palette[3 * i as usize..3 * i as usize + 3].to_vec();
        let plain = encode_with(
            3,
            2,
            png::ColorType::Indexed,
            png::BitDepth::Eight,
            &index,
            |e| e.set_palette(palette.to_vec()),
        );
        let img = decode_png(&plain).unwrap();
        assert_eq!(img.channels, 3);
        let rgb: Vec<u8> = index.iter().flat_map(|&i| colour(i)).collect();
        assert_eq!(img.samples, PngSamples::U8(rgb));
        // Entry 1 half transparent, the others opaque.
        let seen = encode_with(
            3,
            2,
            png::ColorType::Indexed,
            png::BitDepth::Eight,
            &index,
            |e| {
                e.set_palette(palette.to_vec());
                e.set_trns(vec![255u8, 128]);
            },
        );
        let img = decode_png(&seen).unwrap();
        assert_eq!(img.channels, 4);
        let rgba: Vec<u8> = index
            .iter()
            .flat_map(|&i| {
                let mut px = colour(i);
                px.push(if i == 1 { 128 } else { 255 });
                px
            })
            .collect();
        assert_eq!(img.samples, PngSamples::U8(rgba));
    }

    #[test]
    fn a_transparent_colour_adds_no_channel_to_grey_or_rgb() {
        let values: Vec<u16> = vec![0, 7, 65535, 7, 300, 0];
        let be: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
        let grey = encode_with(
            3,
            2,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &be,
            |e| e.set_trns(vec![0u8, 7]),
        );
        let img = decode_png(&grey).unwrap();
        assert_eq!(img.channels, 1);
        assert_eq!(img.samples, PngSamples::U16(values));
        let rgb: Vec<u8> = (0..4 * 3).map(|i| (i * 19) as u8).collect();
        let bytes = encode_with(2, 2, png::ColorType::Rgb, png::BitDepth::Eight, &rgb, |e| {
            e.set_trns(vec![0u8, 0, 0, 19, 0, 38])
        });
        let img = decode_png(&bytes).unwrap();
        assert_eq!(img.channels, 3);
        assert_eq!(img.samples, PngSamples::U8(rgb));
    }

    #[test]
    fn sixteen_bit_colour_keeps_its_samples() {
        let values: Vec<u16> = (0..2 * 2 * 3).map(|i| 65535 - i * 4099).collect();
        let be: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
        let img = decode_png(&encode(
            2,
            2,
            png::ColorType::Rgb,
            png::BitDepth::Sixteen,
            &be,
        ));
        let img = img.unwrap();
        assert_eq!(img.channels, 3);
        assert_eq!(img.samples, PngSamples::U16(values));
    }

    #[test]
    fn sixteen_bit_grey_comes_back_in_native_order() {
        let values: Vec<u16> = (0..12u16).map(|i| i * 5003 + 1).collect();
        let be: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
        let bytes = encode(4, 3, png::ColorType::Grayscale, png::BitDepth::Sixteen, &be);
        let img = decode_png(&bytes).unwrap();
        assert_eq!((img.width, img.height, img.channels), (4, 3, 1));
        assert_eq!(img.samples, PngSamples::U16(values));
    }

    #[test]
    fn colour_keeps_its_channels_and_sub_byte_grey_expands() {
        let rgb: Vec<u8> = (0..2 * 2 * 3).map(|i| (i * 21) as u8).collect();
        let img = decode_png(&encode(
            2,
            2,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &rgb,
        ))
        .unwrap();
        assert_eq!(img.channels, 3);
        assert_eq!(img.samples, PngSamples::U8(rgb));
        // One-bit grey expands to 0 / 255.
        let bits = [0b1010_0000u8, 0b0101_0000];
        let img = decode_png(&encode(
            4,
            2,
            png::ColorType::Grayscale,
            png::BitDepth::One,
            &bits,
        ))
        .unwrap();
        assert_eq!(img.channels, 1);
        assert_eq!(
            img.samples,
            PngSamples::U8(vec![255, 0, 255, 0, 0, 255, 0, 255])
        );
    }

    #[test]
    fn damaged_and_missing_files_name_the_path() {
        let dir = std::env::temp_dir().join(format!("dags-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rgb = vec![7u8; 8 * 8 * 3];
        let bytes = encode(8, 8, png::ColorType::Rgb, png::BitDepth::Eight, &rgb);
        let cut = dir.join("cut.png");
        std::fs::write(&cut, &bytes[..bytes.len() - 20]).unwrap();
        let e = read_png(&cut).unwrap_err();
        assert!(
            matches!(e, CoreError::FileFormat { .. }) && e.to_string().contains("cut.png"),
            "{e}"
        );
        let text = dir.join("text.png");
        std::fs::write(&text, b"not an image").unwrap();
        assert!(read_png(&text)
            .unwrap_err()
            .to_string()
            .contains("text.png"));
        let e = read_png(dir.join("missing.png")).unwrap_err();
        assert!(
            matches!(
                e,
                CoreError::Io {
                    kind: std::io::ErrorKind::NotFound,
                    ..
                }
            ),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
