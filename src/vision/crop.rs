//! Filling a network's input tensor straight from the raw camera image: every tensor pixel is
//! mapped to a raw-image position (an affine ROI, or a per-pixel warp through the camera model) and
//! sampled bilinearly. Nothing is remapped at full frame size.

use crate::image::{bilinear::LANES, RgbImage};
use nalgebra::{Matrix2, Point2, Vector2};

/// How 0..255 pixel values become tensor values: (pixel − mean) / std per channel, in RGB order
/// (or a single luma channel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelNormalisation {
    pub mean: [f32; 3],
    pub std: [f32; 3],
    pub grey: bool,
}

impl PixelNormalisation {
    pub fn from_spec(spec: &crate::infer::TensorSpec) -> Self {
        let grey = spec.colour.as_deref() == Some("GREY");
        let pick = |v: &[f32], k: usize, default: f32| v.get(k).or(v.first()).copied().unwrap_or(default);
        Self {
            mean: [0, 1, 2].map(|k| pick(&spec.mean, k, 0.0)),
            std: [0, 1, 2].map(|k| pick(&spec.std, k, 1.0)),
            grey,
        }
    }
}

/// BT.601 luma, as OpenCV's BGR2GRAY.
pub fn luma(rgb: [f32; 3]) -> f32 {
    0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]
}

/// A square or rectangular region of the image, rotated: tensor coordinates (s, t) ∈ [0, 1]² map
/// to `centre + (s − ½)·width·u + (t − ½)·height·v` with u = (cos θ, sin θ), v = (−sin θ, cos θ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roi {
    pub centre: Point2<f64>,
    pub width: f64,
    pub height: f64,
    /// Rotation of the ROI's x axis in the image, radians (clockwise on screen, as y points down).
    pub rotation: f64,
}

impl Roi {
    pub(crate) fn axes(&self) -> Matrix2<f64> {
        let (s, c) = self.rotation.sin_cos();
        Matrix2::new(c * self.width, -s * self.height, s * self.width, c * self.height)
    }

    /// Image position of normalised ROI coordinates (0..1 across the ROI).
    pub fn to_image(&self, s: f64, t: f64) -> Point2<f64> {
        self.centre + self.axes() * Vector2::new(s - 0.5, t - 0.5)
    }

    /// Normalised ROI coordinates of an image position.
    pub fn from_image(&self, p: &Point2<f64>) -> Option<Vector2<f64>> {
        self.axes()
            .try_inverse()
            .map(|inv| inv * (p - self.centre) + Vector2::new(0.5, 0.5))
    }
}

/// Fills an NCHW tensor of `width × height` from the ROI, averaging `supersample²` bilinear
/// samples per tensor pixel so a large ROI shrunk to a small input does not alias. Samples outside
/// the image read as black (MediaPipe's BORDER_ZERO).
#[allow(clippy::too_many_arguments)]
pub fn fill_from_roi(
    image: &RgbImage,
    roi: &Roi,
    width: usize,
    height: usize,
    supersample: u32,
    norm: &PixelNormalisation,
    dst: &mut [f32],
) {
    let n = supersample.max(1);
    // The ROI is affine: image = origin + s·du + t·dv, with (s, t) in tensor-pixel units; the
    // trigonometry happens once here, not per sample.
    let axes = roi.axes();
    let du = axes.column(0) / width as f64;
    let dv = axes.column(1) / height as f64;
    let origin = roi.centre.coords - axes.column(0) * 0.5 - axes.column(1) * 0.5;
    if !norm.grey {
        fill_rgb(image, &origin, (&du, &dv), (width, height), n, norm, dst);
        return;
    }
    let step = 1.0 / n as f64;
    let weight = 1.0 / (n * n) as f32;
    fill_mapped(width, height, norm, dst, |x, y, out: &mut [f32; 3]| {
        let mut acc = [0.0f32; 3];
        for sy in 0..n {
            let t = y as f64 + (sy as f64 + 0.5) * step;
            for sx in 0..n {
                let s = x as f64 + (sx as f64 + 0.5) * step;
                let p = origin + du * s + dv * t;
                if let Some(rgb) = image.sample_bilinear(p.x, p.y) {
                    for k in 0..3 {
                        acc[k] += rgb[k];
                    }
                }
            }
        }
        *out = acc.map(|v| v * weight);
    });
}

/// [`fill_from_roi`] into three colour planes, one sample row at a time, sixteen samples at
/// once ([`RgbImage::sample_lanes`]): the face mesh's and the detector's crops, on every
/// frame's critical path. The sums run in the same order as the mapped fill's.
fn fill_rgb(
    image: &RgbImage,
    origin: &Vector2<f64>,
    (du, dv): (&Vector2<f64>, &Vector2<f64>),
    (width, height): (usize, usize),
    n: u32,
    norm: &PixelNormalisation,
    dst: &mut [f32],
) {
    let plane = width * height;
    let (r, rest) = dst[..plane * 3].split_at_mut(plane);
    let (g, b) = rest.split_at_mut(plane);
    let scale = norm.std.map(|s| 1.0 / s);
    let step = 1.0 / n as f64;
    let weight = 1.0 / (n * n) as f32;
    let mut values = [[0f32; LANES]; 3];
    for y in 0..height {
        let span = y * width..(y + 1) * width;
        let (r, g, b) = (&mut r[span.clone()], &mut g[span.clone()], &mut b[span]);
        for plane in [&mut *r, &mut *g, &mut *b] {
            plane.fill(0.0);
        }
        for sy in 0..n {
            let t = y as f64 + (sy as f64 + 0.5) * step;
            for sx in 0..n {
                let start = origin + du * ((sx as f64 + 0.5) * step) + dv * t;
                for x0 in (0..width).step_by(LANES) {
                    let count = LANES.min(width - x0);
                    let taps = std::array::from_fn(|j| {
                        let p = start + du * (x0 + j) as f64;
                        (j < count).then(|| image.tap(p.x, p.y)).flatten()
                    });
                    // A sample outside adds 0, which leaves the sum as it is.
                    image.sample_lanes(&taps, &mut values);
                    let [vr, vg, vb] = &values;
                    for (x, j) in (x0..x0 + count).zip(0..) {
                        r[x] += vr[j];
                        g[x] += vg[j];
                        b[x] += vb[j];
                    }
                }
            }
        }
        for (k, plane) in [r, g, b].into_iter().enumerate() {
            for v in plane.iter_mut() {
                *v = (*v * weight - norm.mean[k]) * scale[k];
            }
        }
    }
}

/// Fills a square `size`×`size` NCHW tensor from a square ROI (mesh, iris), with up to 3×3
/// samples per tensor pixel once the ROI is at least twice the tensor's size.
pub fn fill_square(image: &RgbImage, roi: &Roi, size: usize, norm: &PixelNormalisation, dst: &mut [f32]) {
    let supersample = ((roi.height.abs() / size as f64).floor() as u32).clamp(1, 3);
    fill_from_roi(image, roi, size, size, supersample, norm, dst);
}

/// Fills an NCHW tensor with a caller-defined sampler giving the RGB value of tensor pixel (x, y).
pub fn fill_mapped(
    width: usize,
    height: usize,
    norm: &PixelNormalisation,
    dst: &mut [f32],
    mut sample: impl FnMut(usize, usize, &mut [f32; 3]),
) {
    let plane = width * height;
    let channels = if norm.grey { 1 } else { 3 };
    debug_assert!(dst.len() >= plane * channels);
    // A multiply, not a divide, per value: this runs for every tensor pixel of every crop.
    let scale = norm.std.map(|s| 1.0 / s);
    let mut rgb = [0.0f32; 3];
    for y in 0..height {
        for x in 0..width {
            sample(x, y, &mut rgb);
            let i = y * width + x;
            if norm.grey {
                dst[i] = (luma(rgb) - norm.mean[0]) * scale[0];
            } else {
                for k in 0..3 {
                    dst[k * plane + i] = (rgb[k] - norm.mean[k]) * scale[k];
                }
            }
        }
    }
}
