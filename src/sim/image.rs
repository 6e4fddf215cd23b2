//! Frames: the renderer's floating-point image, its 8-bit form, and image files on disk.

use super::texture::Rgb;
use super::SimError;
use image::{codecs::jpeg::JpegEncoder, DynamicImage, GrayImage, ImageFormat, RgbImage};
use std::path::Path;

/// Linear RGB in [0, 1], row-major: what the renderer and the photometric stages work on.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Rgb>,
}

/// Channels of the 8-bit output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PixelFormat {
    #[default]
    Rgb,
    Grey,
}
crate::choice::named_choices!(PixelFormat { "rgb" => Rgb, "grey" => Grey });

/// Image file encoding of written frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileFormat {
    Png,
    Jpeg { quality: u8 },
}

impl FileFormat {
    pub fn extension(self) -> &'static str {
        match self {
            FileFormat::Png => "png",
            FileFormat::Jpeg { .. } => "jpg",
        }
    }
}

impl LinearImage {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![[0.0; 3]; width as usize * height as usize],
        }
    }

    /// Rounds to 8 bits (clamped); grey is Rec. 601 luma.
    pub fn to_8bit(&self, format: PixelFormat) -> DynamicImage {
        let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        match format {
            PixelFormat::Rgb => {
                let raw = self.pixels.iter().flat_map(|p| p.map(q)).collect();
                DynamicImage::ImageRgb8(
                    RgbImage::from_raw(self.width, self.height, raw).expect("sized buffer"),
                )
            }
            PixelFormat::Grey => {
                let raw = self
                    .pixels
                    .iter()
                    .map(|p| q(0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]))
                    .collect();
                DynamicImage::ImageLuma8(
                    GrayImage::from_raw(self.width, self.height, raw).expect("sized buffer"),
                )
            }
        }
    }
}

/// Encodes an 8-bit frame as JPEG in memory and decodes it again: real compression artefacts,
/// deterministic for a given quality.
pub fn jpeg_round_trip(image: &DynamicImage, quality: u8) -> Result<DynamicImage, SimError> {
    let mut bytes = Vec::new();
    JpegEncoder::new_with_quality(&mut bytes, quality.clamp(1, 100))
        .encode_image(image)
        .map_err(|e| SimError::Encode(e.to_string()))?;
    let decoded = image::load_from_memory_with_format(&bytes, ImageFormat::Jpeg)
        .map_err(|e| SimError::Encode(e.to_string()))?;
    Ok(match image {
        DynamicImage::ImageLuma8(_) => DynamicImage::ImageLuma8(decoded.to_luma8()),
        _ => DynamicImage::ImageRgb8(decoded.to_rgb8()),
    })
}

/// Writes a frame; the parent directory must exist.
pub fn save(image: &DynamicImage, path: &Path, format: FileFormat) -> Result<(), SimError> {
    let write_err = |e: std::io::Error| SimError::Write {
        path: path.to_owned(),
        source: e,
    };
    let file = std::fs::File::create(path).map_err(write_err)?;
    let mut out = std::io::BufWriter::new(file);
    let encoded = match format {
        FileFormat::Png => image.write_to(&mut out, ImageFormat::Png),
        FileFormat::Jpeg { quality } => {
            JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100)).encode_image(image)
        }
    };
    encoded.map_err(|e| SimError::Write {
        path: path.to_owned(),
        source: std::io::Error::other(e.to_string()),
    })?;
    std::io::Write::flush(&mut out).map_err(write_err)
}

/// Reads a frame or photo (PNG or JPEG).
pub fn load(path: &Path) -> Result<DynamicImage, SimError> {
    Ok(crate::image::file::load(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantises_and_converts_to_grey() {
        let mut img = LinearImage::new(2, 1);
        img.pixels = vec![[1.5, 0.5, -1.0], [0.2, 0.2, 0.2]];
        let rgb = img.to_8bit(PixelFormat::Rgb).to_rgb8();
        assert_eq!(rgb.get_pixel(0, 0).0, [255, 128, 0]);
        assert_eq!(rgb.get_pixel(1, 0).0, [51, 51, 51]);
        let grey = img.to_8bit(PixelFormat::Grey).to_luma8();
        assert_eq!(grey.get_pixel(1, 0).0, [51]);
    }

    #[test]
    fn missing_file_is_an_error_naming_the_path() {
        let err = load(Path::new("/nonexistent/photo.png")).unwrap_err();
        assert!(err.to_string().contains("/nonexistent/photo.png"), "{err}");
    }
}
