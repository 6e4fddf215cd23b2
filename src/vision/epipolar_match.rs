//! The right view's eye midpoint without a second face mesh (issue #13 §3). A grey patch of the
//! left view is searched along its epipolar curve in the right view — the left pixel's ray,
//! swept over a range of depths, projected through the right camera (a curve for the Mei model)
//! — by normalised cross-correlation, refined to a sub-sample by a parabola. In two stages
//! ([`EpipolarMatcher::eye_midpoint`]): the wide patch around the eyes (both eyes and the nose
//! bridge, the most textured part of a face) over every depth a person can stand at gives the
//! face's depth; then each of the four eye corners, a small patch over a few centimetres
//! behind that, gives the corners' own disparity. The corners, not the bridge: the head point
//! is the eye-corner midpoint, which lies ~13 mm behind the skin at that pixel (measured: one
//! wide match put the head point 13.4 mm off truth, median, against the meshes' 4.8).
//!
//! A match lies on the curve by construction, so its triangulation has no reprojection
//! residual to judge it by: the correlation is the quality gate.
//!
//! Fixed memory: the template and the correlation scores are sized at construction.

use crate::geometry::stereo::StereoRig;
use crate::image::RgbImage;
use nalgebra::{Point2, Point3};

/// Template samples across and down.
const COLS: usize = 33;
const ROWS: usize = 17;
/// Sample spacing as a fraction of the eye span (outer corner to outer corner): the face patch
/// covers 0.8 × 0.4 of the span, a corner patch 0.32 × 0.16.
const FACE_STEP_OF_SPAN: f64 = 0.8 / (COLS - 1) as f64;
const CORNER_STEP_OF_SPAN: f64 = 0.32 / (COLS - 1) as f64;
/// Depths the face is sought at (mm, along the left ray): closer than a person sits, farther
/// than the table.
const NEAREST_MM: f64 = 250.0;
const FARTHEST_MM: f64 = 3000.0;
/// Where an eye corner is sought relative to the face patch's depth (mm): the corners lie
/// behind the nose bridge, never far in front of it.
const CORNERS_FROM_MM: f64 = -15.0;
const CORNERS_TO_MM: f64 = 45.0;
/// While tracking, the face is sought this far (mm) either side of the last frame's depth
/// first — a head does not move 15 cm in depth between frames — and over every depth only when
/// that fails: a fifth of the candidates.
const TRACKED_DEPTH_MM: f64 = 150.0;
/// Candidates along the curve at most (about two per pixel of the curve's length).
const MAX_CANDIDATES: usize = 512;

/// Where the left view's point lies in the right view, and how alike the two patches are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpipolarMatch {
    pub right_px: Point2<f64>,
    /// Depth along the left pixel's ray, mm (the sweep's sample nearest the match).
    pub depth_mm: f64,
    /// Zero-mean normalised cross-correlation of the best candidate, −1 … 1.
    pub correlation: f64,
}

pub struct EpipolarMatcher {
    /// Least correlation a match must reach.
    min_correlation: f64,
    template: [f32; COLS * ROWS],
    patch: [f32; COLS * ROWS],
    scores: [f64; MAX_CANDIDATES],
    candidates: [Point2<f64>; MAX_CANDIDATES],
    /// The face's depth in the last frame matched (`None` before the first, or after a failure).
    last_depth_mm: Option<f64>,
}

impl EpipolarMatcher {
    pub fn new(min_correlation: f64) -> Self {
        Self {
            min_correlation,
            template: [0.0; COLS * ROWS],
            patch: [0.0; COLS * ROWS],
            scores: [f64::NAN; MAX_CANDIDATES],
            candidates: [Point2::origin(); MAX_CANDIDATES],
            last_depth_mm: None,
        }
    }

    /// Forgets the last face depth: the next match sweeps every depth (a new face was found).
    pub fn forget_depth(&mut self) {
        self.last_depth_mm = None;
    }

    /// The right view's eye midpoint (the mean of its four eye corners, as
    /// `Landmarks::eye_midpoint`) for the left view's `corners` (outer and inner of the
    /// image-left eye, inner and outer of the image-right one) and their `midpoint`. `None` when
    /// any of the five matches fails.
    pub fn eye_midpoint(
        &mut self,
        rig: &StereoRig,
        left: &RgbImage,
        right: &RgbImage,
        midpoint: &Point2<f64>,
        corners: &[Point2<f64>; 4],
    ) -> Option<Point2<f64>> {
        let span = (corners[3] - corners[0]).norm();
        let step = span * FACE_STEP_OF_SPAN;
        let near_last = self.last_depth_mm.and_then(|d| {
            let range = (
                (d - TRACKED_DEPTH_MM).max(NEAREST_MM),
                (d + TRACKED_DEPTH_MM).min(FARTHEST_MM),
            );
            self.find(rig, left, right, midpoint, step, range)
        });
        let face =
            near_last.or_else(|| self.find(rig, left, right, midpoint, step, (NEAREST_MM, FARTHEST_MM)));
        self.last_depth_mm = face.map(|f| f.depth_mm);
        let face = face?;
        let depths = (face.depth_mm + CORNERS_FROM_MM, face.depth_mm + CORNERS_TO_MM);
        let mut sum = nalgebra::Vector2::zeros();
        for corner in corners {
            sum += self
                .find(rig, left, right, corner, span * CORNER_STEP_OF_SPAN, depths)?
                .right_px
                .coords;
        }
        Some(Point2::from(sum / 4.0))
    }

    /// Finds `left_px` of `left` in `right` at a depth in `depths_mm` (along the left ray),
    /// comparing patches sampled `step_px` apart (the same in both views: they see the face at
    /// nearly the same size). `None`: the ray does not reach the right image, a patch leaves its
    /// image, or no candidate correlates well enough.
    pub fn find(
        &mut self,
        rig: &StereoRig,
        left: &RgbImage,
        right: &RgbImage,
        left_px: &Point2<f64>,
        step_px: f64,
        depths_mm: (f64, f64),
    ) -> Option<EpipolarMatch> {
        let (nearest, farthest) = depths_mm;
        if !(step_px.is_finite()
            && step_px > 0.0
            && nearest > 0.0
            && farthest > nearest
            && farthest.is_finite())
        {
            return None;
        }
        if !sample_patch(left, left_px, step_px, &mut self.template) {
            return None;
        }
        normalise(&mut self.template)?;
        let n = self.sweep(rig, left_px, 1.0 / nearest, 1.0 / farthest)?;
        let mut best: Option<usize> = None;
        for k in 0..n {
            let score = if sample_patch(right, &self.candidates[k], step_px, &mut self.patch) {
                normalise(&mut self.patch).map_or(f64::NAN, |_| correlation(&self.template, &self.patch))
            } else {
                f64::NAN
            };
            self.scores[k] = score;
            if score.is_finite() && best.is_none_or(|b| score > self.scores[b]) {
                best = Some(k);
            }
        }
        let k = best?;
        let correlation = self.scores[k];
        if correlation < self.min_correlation {
            return None;
        }
        let t = k as f64 / (n - 1) as f64;
        Some(EpipolarMatch {
            right_px: self.refined(k, n),
            depth_mm: 1.0 / (1.0 / farthest + t * (1.0 / nearest - 1.0 / farthest)),
            correlation,
        })
    }

    /// Fills `candidates` with the right-view pixels of the left ray at depths spaced evenly in
    /// inverse depth (disparity), about half a pixel apart; returns how many.
    fn sweep(&mut self, rig: &StereoRig, left_px: &Point2<f64>, near: f64, far: f64) -> Option<usize> {
        let ray = rig.left.unproject(left_px)?;
        let at = |inverse_depth: f64| -> Option<Point2<f64>> {
            let point = Point3::from(ray.into_inner() / inverse_depth);
            rig.right.project(&(rig.right_from_left * point))
        };
        let length = (at(near)? - at(far)?).norm();
        let n = ((2.0 * length).ceil() as usize).clamp(3, MAX_CANDIDATES);
        for k in 0..n {
            let t = k as f64 / (n - 1) as f64;
            self.candidates[k] = at(far + t * (near - far))?;
        }
        Some(n)
    }

    /// The best candidate moved to the vertex of the parabola through its neighbours' scores.
    fn refined(&self, k: usize, n: usize) -> Point2<f64> {
        if k == 0 || k + 1 >= n {
            return self.candidates[k];
        }
        let (a, b, c) = (self.scores[k - 1], self.scores[k], self.scores[k + 1]);
        let curvature = a - 2.0 * b + c;
        if !(a.is_finite() && c.is_finite()) || curvature >= 0.0 {
            return self.candidates[k];
        }
        let offset = (0.5 * (a - c) / curvature).clamp(-0.5, 0.5);
        let neighbour = if offset < 0.0 { k - 1 } else { k + 1 };
        let (p, q) = (self.candidates[k], self.candidates[neighbour]);
        p + (q - p) * offset.abs()
    }
}

/// Grey samples on a `COLS` × `ROWS` grid `step` pixels apart, centred on `centre`, axis-aligned.
/// `false` when any sample falls outside the image.
fn sample_patch(image: &RgbImage, centre: &Point2<f64>, step: f64, out: &mut [f32; COLS * ROWS]) -> bool {
    let (half_w, half_h) = ((COLS - 1) as f64 / 2.0, (ROWS - 1) as f64 / 2.0);
    for row in 0..ROWS {
        for col in 0..COLS {
            let x = centre.x + (col as f64 - half_w) * step;
            let y = centre.y + (row as f64 - half_h) * step;
            let Some([r, g, b]) = image.sample_bilinear(x, y) else {
                return false;
            };
            out[row * COLS + col] = (r + g + b) / 3.0;
        }
    }
    true
}

/// Zero mean, unit norm in place; `None` for a flat patch (nothing to correlate).
fn normalise(values: &mut [f32]) -> Option<()> {
    let mean = values.iter().sum::<f32>() / values.len() as f32;
    let mut energy = 0.0f32;
    for v in values.iter_mut() {
        *v -= mean;
        energy += *v * *v;
    }
    let norm = energy.sqrt();
    // NaN-safe: a NaN energy is no patch either.
    if norm.is_nan() || norm <= 1e-3 {
        return None;
    }
    values.iter_mut().for_each(|v| *v /= norm);
    Some(())
}

fn correlation(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x * y) as f64).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Camera, ImageSize, Pinhole, Pose, RadialTangential};
    use nalgebra::{Translation3, UnitQuaternion};

    const WIDE: (f64, f64) = (NEAREST_MM, FARTHEST_MM);

    fn rig() -> StereoRig {
        let camera = Camera::Pinhole(Pinhole::new(
            ImageSize::new(320, 240),
            300.0,
            300.0,
            160.0,
            120.0,
            RadialTangential::default(),
        ));
        StereoRig {
            left: camera.clone(),
            right: camera,
            right_from_left: Pose::from_parts(Translation3::new(-65.0, 0.0, 0.0), UnitQuaternion::identity()),
        }
    }

    /// A textured fronto-parallel plane at `depth_mm`, seen by both cameras of the rig.
    fn views(rig: &StereoRig, depth_mm: f64) -> (RgbImage, RgbImage) {
        let texture = |x: f64, y: f64| -> u8 {
            let v = 128.0 + 60.0 * (x * 0.11).sin() * (y * 0.07).cos() + 40.0 * (x * 0.031 + y * 0.053).sin();
            v.clamp(0.0, 255.0) as u8
        };
        let render = |from_left: &Pose, camera: &Camera| {
            let mut img = RgbImage::new(320, 240);
            for y in 0..240 {
                for x in 0..320 {
                    let ray = camera
                        .unproject(&Point2::new(x as f64, y as f64))
                        .unwrap()
                        .into_inner();
                    // The ray in the left frame, cut with z = depth.
                    let origin = from_left.inverse_transform_point(&Point3::origin());
                    let dir = from_left.inverse_transform_vector(&ray);
                    let s = (depth_mm - origin.z) / dir.z;
                    let hit = origin + dir * s;
                    let g = texture(hit.x, hit.y);
                    img.put_pixel(x, y, [g, g, g]);
                }
            }
            img
        };
        (
            render(&Pose::identity(), &rig.left),
            render(&rig.right_from_left, &rig.right),
        )
    }

    #[test]
    fn finds_the_point_of_a_textured_plane_at_its_depth() {
        let rig = rig();
        for depth in [500.0, 900.0, 1500.0] {
            let (left, right) = views(&rig, depth);
            let left_px = Point2::new(171.3, 118.6);
            let mut matcher = EpipolarMatcher::new(0.8);
            let found = matcher
                .find(&rig, &left, &right, &left_px, 1.5, WIDE)
                .expect("a match");
            let truth = rig
                .right
                .project(
                    &(rig.right_from_left
                        * Point3::from(
                            rig.left.unproject(&left_px).unwrap().into_inner() * depth
                                / rig.left.unproject(&left_px).unwrap().z,
                        )),
                )
                .unwrap();
            let error = (found.right_px - truth).norm();
            assert!(
                error < 0.3,
                "depth {depth}: {error} px off ({:?} vs {truth:?})",
                found.right_px
            );
            assert!(found.correlation > 0.95, "{}", found.correlation);
            assert!(
                (found.depth_mm - depth).abs() < depth * 0.02,
                "depth {} vs {depth}",
                found.depth_mm
            );
            let narrow = matcher
                .find(&rig, &left, &right, &left_px, 1.0, (depth - 30.0, depth + 30.0))
                .unwrap();
            assert!(
                (narrow.right_px - truth).norm() < 0.3,
                "a narrow sweep around the depth agrees"
            );
            let elsewhere = matcher.find(&rig, &left, &right, &left_px, 1.0, (depth + 200.0, depth + 250.0));
            assert!(
                elsewhere.is_none_or(|m| m.correlation < found.correlation),
                "a sweep that misses the depth"
            );
            let head = rig.triangulate_pixels(&left_px, &found.right_px).unwrap();
            assert!((head.point.z - depth).abs() < depth * depth * 0.3 / (300.0 * 65.0) + 1.0);
        }
    }

    #[test]
    fn refuses_a_flat_patch_and_a_point_with_no_counterpart() {
        let rig = rig();
        let flat = RgbImage::new(320, 240);
        let mut matcher = EpipolarMatcher::new(0.8);
        assert_eq!(
            matcher.find(&rig, &flat, &flat, &Point2::new(160.0, 120.0), 1.5, WIDE),
            None
        );
        let (left, _) = views(&rig, 800.0);
        let other = RgbImage::new(320, 240);
        assert_eq!(
            matcher.find(&rig, &left, &other, &Point2::new(160.0, 120.0), 1.5, WIDE),
            None
        );
        assert_eq!(
            matcher.find(&rig, &left, &left, &Point2::new(2.0, 120.0), 1.5, WIDE),
            None,
            "patch leaves the image"
        );
        assert_eq!(
            matcher.find(&rig, &left, &left, &Point2::new(160.0, 120.0), f64::NAN, WIDE),
            None
        );
        assert_eq!(
            matcher.find(
                &rig,
                &left,
                &left,
                &Point2::new(160.0, 120.0),
                1.5,
                (900.0, 800.0)
            ),
            None
        );
    }

    #[test]
    fn a_match_below_the_correlation_bound_is_refused() {
        let rig = rig();
        let (left, right) = views(&rig, 800.0);
        let mut noisy = right.clone();
        let mut state = 12345u32;
        for v in noisy.as_raw_mut() {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            *v = (state >> 24) as u8;
        }
        let mut matcher = EpipolarMatcher::new(0.8);
        assert_eq!(
            matcher.find(&rig, &left, &noisy, &Point2::new(171.0, 118.0), 1.5, WIDE),
            None
        );
        assert!(matcher
            .find(&rig, &left, &right, &Point2::new(171.0, 118.0), 1.5, WIDE)
            .is_some());
    }
}
