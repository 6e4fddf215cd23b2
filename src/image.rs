//! 8-bit RGB images in preallocated buffers: what frame sources fill and what crops sample from.
//! Pixel centres sit at integer coordinates, as in the camera models.

pub mod bilinear;
pub mod font;

use thiserror::Error;

pub mod file;
pub mod png_check;

/// The longest image side (px) anything decodes or allocates: a frame or photo header claiming
/// more is refused before its pixels are allocated (8192² RGB is 200 MB; no camera of the robot
/// comes near it).
pub const MAX_SIDE_PX: u32 = 8192;

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ImageError {
    #[error("image of {width}×{height} does not fit a buffer sized for {capacity} pixels")]
    TooLarge {
        width: u32,
        height: u32,
        capacity: usize,
    },
    #[error("image data of {got} bytes does not match {width}×{height} RGB ({expected} bytes)")]
    WrongLength {
        width: u32,
        height: u32,
        expected: usize,
        got: usize,
    },
}

/// An RGB8 image whose buffer is allocated once; [`RgbImage::reshape`] reuses it for any size up
/// to the capacity, so a frame loop never reallocates.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl RgbImage {
    /// A black image of the given size.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; width as usize * height as usize * 3],
        }
    }

    /// Wraps existing RGB data (row-major, no padding).
    pub fn from_raw(width: u32, height: u32, data: Vec<u8>) -> Result<Self, ImageError> {
        let expected = width as usize * height as usize * 3;
        if data.len() != expected {
            return Err(ImageError::WrongLength {
                width,
                height,
                expected,
                got: data.len(),
            });
        }
        Ok(Self { width, height, data })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn as_raw(&self) -> &[u8] {
        &self.data[..self.width as usize * self.height as usize * 3]
    }

    pub fn as_raw_mut(&mut self) -> &mut [u8] {
        let n = self.width as usize * self.height as usize * 3;
        &mut self.data[..n]
    }

    /// Pixels the buffer can hold without reallocating.
    pub fn capacity_pixels(&self) -> usize {
        self.data.len() / 3
    }

    /// Changes the logical size within the existing buffer.
    pub fn reshape(&mut self, width: u32, height: u32) -> Result<(), ImageError> {
        let needed = width as usize * height as usize;
        if needed > self.capacity_pixels() {
            return Err(ImageError::TooLarge {
                width,
                height,
                capacity: self.capacity_pixels(),
            });
        }
        self.width = width;
        self.height = height;
        Ok(())
    }

    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    pub fn put_pixel(&mut self, x: u32, y: u32, rgb: [u8; 3]) {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        self.data[i..i + 3].copy_from_slice(&rgb);
    }

    /// Bilinear sample at a sub-pixel position; `None` outside the image (a crop that leaves the
    /// frame is filled by the caller, e.g. with black as the models were trained on).
    #[inline]
    pub fn sample_bilinear(&self, x: f64, y: f64) -> Option<[f32; 3]> {
        self.tap(x, y).map(|tap| self.sample_tap(&tap))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_interpolates_between_pixel_centres() {
        let mut img = RgbImage::new(2, 2);
        img.put_pixel(1, 0, [100, 0, 0]);
        img.put_pixel(1, 1, [100, 200, 0]);
        assert_eq!(img.sample_bilinear(0.5, 0.0), Some([50.0, 0.0, 0.0]));
        assert_eq!(img.sample_bilinear(1.0, 0.5), Some([100.0, 100.0, 0.0]));
        assert_eq!(img.sample_bilinear(1.01, 0.0), None);
        assert_eq!(img.sample_bilinear(f64::NAN, 0.0), None);
    }

    #[test]
    fn a_tap_on_the_last_column_or_row_steps_no_further() {
        let img = RgbImage::new(5, 4);
        let inside = img.tap(3.99, 2.5).unwrap();
        assert_eq!(
            (inside.index, inside.right, inside.down),
            ((2 * 5 + 3) * 3, 3, 15)
        );
        let corner = img.tap(4.0, 3.0).unwrap();
        assert_eq!((corner.index, corner.right, corner.down), ((3 * 5 + 4) * 3, 0, 0));
        assert_eq!(img.tap(4.001, 1.0), None);
        assert_eq!(img.tap(f64::NAN, 1.0), None);
    }

    #[test]
    fn reshape_reuses_the_buffer_and_refuses_to_grow() {
        let mut img = RgbImage::new(4, 4);
        img.reshape(2, 8).unwrap();
        assert_eq!(img.as_raw().len(), 48);
        assert!(matches!(img.reshape(5, 4), Err(ImageError::TooLarge { .. })));
        assert!(RgbImage::from_raw(2, 2, vec![0; 11]).is_err());
    }
}
