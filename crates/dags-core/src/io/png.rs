//! PNG images as the sequence readers need them (SPEC, File formats): 8-bit colour or grey
//! (`rgb/`), 16-bit grey (`depth/`, `masks/`), 8-bit grey (`dynamic/`), decoded by the `png`
//! crate. Palette and sub-byte images are expanded to 8 bits; 16-bit samples are returned in
//! native order; channels stay as stored (grey, grey + alpha, RGB, RGBA).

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
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| "image too large".to_string())?;
    let mut buffer = vec![0u8; size];
    let info = reader.next_frame(&mut buffer).map_err(|e| e.to_string())?;
    buffer.truncate(info.buffer_size());
    let channels = info.color_type.samples();
    let (width, height) = (info.width as usize, info.height as usize);
    let samples = match info.bit_depth {
        png::BitDepth::Sixteen => PngSamples::U16(
            buffer
                .chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]]))
                .collect(),
        ),
        png::BitDepth::Eight => PngSamples::U8(buffer),
        other => return Err(format!("unexpected bit depth {other:?} after expansion")),
    };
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
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, width, height);
            enc.set_color(color);
            enc.set_depth(depth);
            enc.set_filter(png::Filter::Paeth);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(data).unwrap();
        }
        out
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
    fn colour_keeps_its_channels_and_palettes_expand() {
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
