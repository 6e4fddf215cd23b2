//! Camera imperfections applied after rendering, in the order light meets them: lens blur,
//! vignetting, sensor noise, gamma, 8-bit quantisation, JPEG. Each is off by default; noise is
//! seeded per frame so a dataset renders byte-identically on any machine and thread count.

use super::image::{jpeg_round_trip, LinearImage, PixelFormat};
use super::SimError;
use crate::rng::gaussian_at;
use image::DynamicImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Photometric {
    /// Gaussian blur sigma in pixels (0 = off).
    pub blur_sigma_px: f64,
    /// Vignetting: brightness falls by this fraction at the image corners, quadratically in radius.
    pub vignetting: f64,
    /// Gaussian sensor noise sigma in 8-bit grey levels (0 = off).
    pub noise_sigma: f64,
    /// Display gamma: output = input^(1/gamma) (0 or 1 = off).
    pub gamma: f64,
    /// JPEG round trip at this quality, 1–100 (0 = off).
    pub jpeg_quality: u8,
}

impl Photometric {
    /// Applies every enabled stage; `seed` fixes the noise (use one per frame and eye).
    pub fn apply(
        &self,
        image: &LinearImage,
        format: PixelFormat,
        seed: u64,
    ) -> Result<DynamicImage, SimError> {
        let mut img = image.clone();
        if self.blur_sigma_px > 0.0 {
            blur(&mut img, self.blur_sigma_px as f32);
        }
        if self.vignetting > 0.0 {
            vignette(&mut img, self.vignetting as f32);
        }
        if self.noise_sigma > 0.0 {
            add_noise(&mut img, self.noise_sigma as f32 / 255.0, seed);
        }
        if self.gamma > 0.0 && self.gamma != 1.0 {
            let inv = 1.0 / self.gamma as f32;
            img.pixels
                .par_iter_mut()
                .for_each(|p| *p = p.map(|v| v.max(0.0).powf(inv)));
        }
        let out = img.to_8bit(format);
        if self.jpeg_quality > 0 {
            jpeg_round_trip(&out, self.jpeg_quality)
        } else {
            Ok(out)
        }
    }
}

/// Normalised Gaussian kernel of radius ⌈3σ⌉.
fn kernel(sigma: f32) -> Vec<f32> {
    let radius = (3.0 * sigma).ceil() as i32;
    let k: Vec<f32> = (-radius..=radius)
        .map(|x| (-(x * x) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f32 = k.iter().sum();
    k.into_iter().map(|v| v / sum).collect()
}

/// Separable Gaussian blur, edges clamped: a horizontal pass into a scratch image, then a
/// vertical one back.
fn blur(img: &mut LinearImage, sigma: f32) {
    let k = kernel(sigma);
    let (w, h) = (img.width as usize, img.height as usize);
    let mut tmp = vec![[0.0f32; 3]; w * h];
    tmp.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let src = &img.pixels[y * w..(y + 1) * w];
        for (x, o) in row.iter_mut().enumerate() {
            *o = convolve_at(&k, x, w, |xx| src[xx]);
        }
    });
    img.pixels.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            *o = convolve_at(&k, y, h, |yy| tmp[yy * w + x]);
        }
    });
}

/// Kernel centred at `at` along a line of `n` samples read by `sample`, clamping at the ends.
fn convolve_at(k: &[f32], at: usize, n: usize, sample: impl Fn(usize) -> [f32; 3]) -> [f32; 3] {
    let r = (k.len() / 2) as isize;
    let mut acc = [0.0f32; 3];
    for (t, kv) in k.iter().enumerate() {
        let s = sample((at as isize + t as isize - r).clamp(0, n as isize - 1) as usize);
        for c in 0..3 {
            acc[c] += kv * s[c];
        }
    }
    acc
}

fn vignette(img: &mut LinearImage, strength: f32) {
    let (w, h) = (img.width as usize, img.height as usize);
    let (cx, cy) = ((w as f32 - 1.0) / 2.0, (h as f32 - 1.0) / 2.0);
    let r2_max = cx * cx + cy * cy;
    img.pixels.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, p) in row.iter_mut().enumerate() {
            let r2 = ((x as f32 - cx).powi(2) + (y as f32 - cy).powi(2)) / r2_max.max(1.0);
            let gain = 1.0 - strength * r2;
            *p = p.map(|v| v * gain);
        }
    });
}

fn add_noise(img: &mut LinearImage, sigma: f32, seed: u64) {
    img.pixels.par_iter_mut().enumerate().for_each(|(i, p)| {
        for (c, v) in p.iter_mut().enumerate() {
            *v += sigma * gaussian_at(seed, (i * 3 + c) as u64);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step_image() -> LinearImage {
        let mut img = LinearImage::new(16, 4);
        for (i, p) in img.pixels.iter_mut().enumerate() {
            *p = if i % 16 < 8 { [0.0; 3] } else { [1.0; 3] };
        }
        img
    }

    #[test]
    fn everything_off_is_plain_quantisation() {
        let img = step_image();
        let out = Photometric::default().apply(&img, PixelFormat::Rgb, 1).unwrap();
        assert_eq!(out, img.to_8bit(PixelFormat::Rgb));
    }

    #[test]
    fn blur_conserves_brightness_and_softens_the_step() {
        let mut img = step_image();
        let before: f32 = img.pixels.iter().map(|p| p[0]).sum();
        blur(&mut img, 1.0);
        let after: f32 = img.pixels.iter().map(|p| p[0]).sum();
        assert!((before - after).abs() < 1e-3);
        let row: Vec<f32> = (0..16).map(|x| img.pixels[x][0]).collect();
        assert!(
            row[7] > 0.1 && row[7] < 0.5 && row[8] > 0.5 && row[8] < 0.9,
            "{row:?}"
        );
        assert_eq!(row[0], 0.0);
        assert!((kernel(2.0).iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn vignetting_darkens_corners_not_the_centre_and_gamma_brightens_midtones() {
        let mut img = LinearImage::new(5, 5);
        img.pixels.iter_mut().for_each(|p| *p = [0.5; 3]);
        vignette(&mut img, 0.4);
        assert_eq!(img.pixels[12], [0.5; 3]);
        assert!((img.pixels[0][0] - 0.3).abs() < 1e-6);
        let g = Photometric {
            gamma: 2.2,
            ..Default::default()
        };
        let out = g
            .apply(
                &LinearImage {
                    pixels: vec![[0.5; 3]; 25],
                    ..img
                },
                PixelFormat::Grey,
                0,
            )
            .unwrap();
        assert_eq!(out.to_luma8().get_pixel(0, 0).0, [186]);
    }

    #[test]
    fn noise_is_seeded() {
        let p = Photometric {
            noise_sigma: 5.0,
            ..Default::default()
        };
        let img = step_image();
        let a = p.apply(&img, PixelFormat::Rgb, 9).unwrap();
        assert_eq!(a, p.apply(&img, PixelFormat::Rgb, 9).unwrap());
        assert_ne!(a, p.apply(&img, PixelFormat::Rgb, 10).unwrap());
    }
}
