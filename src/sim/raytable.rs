//! Per-pixel bearings of one camera, computed once (the camera model's `unproject` is the costly
//! part of a render) and reused for every frame rendered through that camera.

use crate::geometry::{Camera, ImageSize};
use nalgebra::Point2;
use rayon::prelude::*;

/// Bearings at the pixel-corner lattice: entry (i, j) is the ray through pixel coordinate
/// (i − ½, j − ½), 0 ≤ i ≤ width, 0 ≤ j ≤ height; NaN where the pixel has no preimage.
/// Sub-pixel samples interpolate the corners of their pixel bilinearly: across one pixel the
/// bearing field is so nearly linear (curvature ~ 1/f²) that the error is ~1e-4 px even for the
/// wide Mei eyes, and the table stays (w+1)(h+1) entries whatever the supersampling.
#[derive(Debug, Clone)]
pub struct RayTable {
    size: ImageSize,
    stride: usize,
    bearings: Vec<[f32; 3]>,
}

impl RayTable {
    pub fn new(camera: &Camera) -> Self {
        let size = camera.image_size();
        let stride = size.width as usize + 1;
        let mut bearings = vec![[f32::NAN; 3]; stride * (size.height as usize + 1)];
        bearings.par_chunks_mut(stride).enumerate().for_each(|(j, row)| {
            for (i, b) in row.iter_mut().enumerate() {
                if let Some(d) = camera.unproject(&Point2::new(i as f64 - 0.5, j as f64 - 0.5)) {
                    *b = [d.x as f32, d.y as f32, d.z as f32];
                }
            }
        });
        Self {
            size,
            stride,
            bearings,
        }
    }

    pub fn size(&self) -> ImageSize {
        self.size
    }

    /// Bearing at lattice point (i, j) = pixel coordinate (i − ½, j − ½).
    pub fn corner(&self, i: usize, j: usize) -> [f32; 3] {
        self.bearings[j * self.stride + i]
    }

    /// The four corner bearings of pixel (i, j): top-left, top-right, bottom-left, bottom-right.
    pub fn pixel_corners(&self, i: usize, j: usize) -> [[f32; 3]; 4] {
        let k = j * self.stride + i;
        [
            self.bearings[k],
            self.bearings[k + 1],
            self.bearings[k + self.stride],
            self.bearings[k + self.stride + 1],
        ]
    }
}

/// Bearing (not normalised) at offset (fx, fy) ∈ [0, 1]² from a pixel's top-left corner.
pub fn interpolate(corners: &[[f32; 3]; 4], fx: f32, fy: f32) -> [f32; 3] {
    let [a, b, c, d] = corners;
    std::array::from_fn(|k| {
        let top = a[k] + (b[k] - a[k]) * fx;
        let bottom = c[k] + (d[k] - c[k]) * fx;
        top + (bottom - top) * fy
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Mei, Pinhole, RadialTangential};
    use nalgebra::Vector3;

    fn angle(a: [f32; 3], b: &Vector3<f64>) -> f64 {
        let a = Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64).normalize();
        a.dot(&b.normalize()).clamp(-1.0, 1.0).acos()
    }

    #[test]
    fn lattice_is_the_pixel_corners_of_an_image() {
        let cam = Camera::Pinhole(Pinhole::new(
            ImageSize::new(4, 3),
            100.0,
            100.0,
            1.5,
            1.0,
            RadialTangential::default(),
        ));
        let t = RayTable::new(&cam);
        assert_eq!(t.size(), ImageSize::new(4, 3));
        // Corner (0, 0) is pixel coordinate (−0.5, −0.5): x = −2/100, y = −1.5/100.
        let c = t.corner(0, 0);
        assert!((c[0] / c[2] + 0.02).abs() < 1e-7 && (c[1] / c[2] + 0.015).abs() < 1e-7);
        let last = t.corner(4, 3);
        assert!((last[0] / last[2] - 0.02).abs() < 1e-7 && (last[1] / last[2] - 0.015).abs() < 1e-7);
        // The centre of pixel (1, 1) (x = −0.005, y = 0): interpolating unit bearings is exact to
        // second order, here 1e-6 = 1e-4 px.
        let m = interpolate(&t.pixel_corners(1, 1), 0.5, 0.5);
        assert!((m[0] / m[2] + 0.005).abs() < 1e-6 && (m[1] / m[2]).abs() < 1e-6);
    }

    #[test]
    fn interpolated_mei_bearings_match_unproject_to_a_thousandth_of_a_pixel() {
        // The example NICO eye: 1350 px focal, ξ = 1.2 (≈ 614 px at the centre).
        let mei = Mei::new(
            ImageSize::new(1280, 720),
            1350.0,
            1348.0,
            0.0,
            642.5,
            357.5,
            1.2,
            RadialTangential {
                k1: -0.12,
                k2: 0.03,
                p1: 1e-4,
                p2: -2e-4,
                k3: 0.0,
            },
        );
        let focal_px = 1350.0 / 2.2;
        let cam = Camera::Mei(mei);
        let t = RayTable::new(&cam);
        for (i, j) in [(0, 0), (100, 70), (1279, 719), (640, 360)] {
            for (fx, fy) in [(0.125, 0.125), (0.5, 0.5), (0.875, 0.375)] {
                let px = Point2::new(i as f64 - 0.5 + fx, j as f64 - 0.5 + fy);
                let exact = cam.unproject(&px).unwrap().into_inner();
                let got = interpolate(&t.pixel_corners(i, j), fx as f32, fy as f32);
                let err_px = angle(got, &exact) * focal_px;
                assert!(err_px < 1e-3, "pixel {px}: {err_px} px");
            }
        }
    }
}
