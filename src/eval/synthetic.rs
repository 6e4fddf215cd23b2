//! A gaze "model" with known error: the true direction turned by a fixed yaw/pitch bias, then by
//! a seeded isotropic Gaussian angle on the sphere (the small-angle von Mises–Fisher). Its mean
//! angular error without bias is σ·√(π/2) (a Rayleigh distribution), so the metrics can be checked
//! against what was injected. Also: truth-only scenes (no images) on NICO geometry.

use super::dataset::{PairEntry, PairTruth};
use crate::calib::Calibration;
use crate::geometry::gaze::YawPitch;
use crate::rng::SplitMix64;
use nalgebra::{Point3, Rotation3, Unit, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SyntheticGaze {
    pub name: String,
    /// Per-axis standard deviation of the angular noise, degrees.
    pub sigma_deg: f64,
    pub bias_yaw_deg: f64,
    pub bias_pitch_deg: f64,
    pub seed: u64,
}

impl SyntheticGaze {
    /// `sigma_deg` noise, no bias; named `synthetic σ=…°`.
    pub fn new(sigma_deg: f64, seed: u64) -> Self {
        Self {
            name: format!("synthetic σ={sigma_deg}°"),
            sigma_deg,
            bias_yaw_deg: 0.0,
            bias_pitch_deg: 0.0,
            seed,
        }
    }

    /// The noise σ for a wanted mean angular error (Rayleigh mean σ√(π/2)).
    pub fn sigma_for_mean_deg(mean_deg: f64) -> f64 {
        mean_deg / (std::f64::consts::PI / 2.0).sqrt()
    }

    /// The estimate for sample `index` from its true direction. Depends only on (seed, index),
    /// so it is the same whatever the thread schedule.
    pub fn direction(&self, truth: &Vector3<f64>, index: u64) -> Vector3<f64> {
        let yp = YawPitch::from_vector(truth);
        let biased = YawPitch::new(
            yp.yaw + self.bias_yaw_deg.to_radians(),
            yp.pitch + self.bias_pitch_deg.to_radians(),
        )
        .to_vector()
        .into_inner();
        let mut rng = SplitMix64::new(self.seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let (a, b) = gaussian_pair(&mut rng);
        perturb(
            &biased,
            a * self.sigma_deg.to_radians(),
            b * self.sigma_deg.to_radians(),
        )
    }
}

/// Two independent standard normals (Box–Muller).
pub fn gaussian_pair(rng: &mut SplitMix64) -> (f64, f64) {
    let u = 1.0 - rng.uniform();
    let v = rng.uniform();
    let r = (-2.0 * u.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * v).sin_cos();
    (r * c, r * s)
}

/// Turns `d` by the tangent offset (a, b) radians along its yaw and pitch directions: the result is
/// exactly √(a² + b²) from `d`.
pub fn perturb(d: &Vector3<f64>, a: f64, b: f64) -> Vector3<f64> {
    let d = d.normalize();
    let (e_yaw, e_pitch) = tangent_basis(&d);
    let offset = e_yaw * a + e_pitch * b;
    let angle = offset.norm();
    match Unit::try_new(d.cross(&offset), 1e-15) {
        Some(axis) => Rotation3::from_axis_angle(&axis, angle) * d,
        None => d,
    }
}

/// Unit tangents of the sphere at `d` towards growing yaw and growing pitch.
pub fn tangent_basis(d: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let yp = YawPitch::from_vector(d);
    let (sy, cy) = yp.yaw.sin_cos();
    let (sp, cp) = yp.pitch.sin_cos();
    let e_yaw = Vector3::new(cy, 0.0, sy);
    let e_pitch = Vector3::new(-sp * sy, -cp, sp * cy);
    (e_yaw, e_pitch)
}

/// The tangent offset (a, b) of `estimate` from `truth` in `truth`'s yaw/pitch basis, radians:
/// the inverse of [`perturb`].
pub fn tangent_offset(estimate: &Vector3<f64>, truth: &Vector3<f64>) -> (f64, f64) {
    let (t, e) = (truth.normalize(), estimate.normalize());
    let (e_yaw, e_pitch) = tangent_basis(&t);
    let angle = t.cross(&e).norm().atan2(t.dot(&e));
    let along = e - t * t.dot(&e);
    let n = along.norm();
    if n < 1e-15 {
        return (0.0, 0.0);
    }
    let dir = along / n;
    (dir.dot(&e_yaw) * angle, dir.dot(&e_pitch) * angle)
}

/// How truth-only scenes are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneSpec {
    pub participants: u32,
    pub sessions: u32,
    pub pairs_per_target: u32,
    /// Session head offsets up to this far from the protocol position (mm, table axes).
    pub session_spread_mm: f64,
    pub jitter_mm: f64,
    pub seed: u64,
}

impl Default for SceneSpec {
    fn default() -> Self {
        Self {
            participants: 4,
            sessions: 2,
            pairs_per_target: 5,
            session_spread_mm: 80.0,
            jitter_mm: 8.0,
            seed: 1,
        }
    }
}

/// Pairs with exact truth and no images (file names are placeholders): the simulator's protocol
/// positions without rendering, for fast checks of everything downstream of the networks.
pub fn truth_only_pairs(calib: &Calibration, spec: &SceneSpec) -> Vec<PairEntry> {
    let mut rng = SplitMix64::new(spec.seed);
    let mut offset = |spread: f64| {
        Vector3::new(
            rng.range(-spread, spread),
            rng.range(-spread, spread) * 0.5,
            rng.range(-spread, spread) * 0.5,
        )
    };
    let mut pairs = Vec::new();
    let targets = calib.grid.target_count() as u8;
    for p in 0..spec.participants {
        for s in 0..spec.sessions {
            let session_offset = offset(spec.session_spread_mm);
            for target in 1..=targets {
                let Some(c) = calib.grid.target_centre(target) else {
                    continue;
                };
                let centre = calib.table.camera_from_table * Point3::new(c.x, c.y, 0.0);
                for n in 0..spec.pairs_per_target {
                    let head =
                        crate::sim::stage::head_position(calib, &(session_offset + offset(spec.jitter_mm)));
                    let dir = format!("p{:02}/s{}/{target}", p + 1, s + 1);
                    pairs.push(PairEntry {
                        participant: format!("p{:02}", p + 1),
                        session: format!("s{}", s + 1),
                        target,
                        glasses: target >= crate::sim::dataset::GLASSES_FROM_TARGET,
                        left: format!("{dir}/{n}_l.png").into(),
                        right: format!("{dir}/{n}_r.png").into(),
                        truth: Some(PairTruth {
                            head,
                            gaze: (centre - head).normalize(),
                            camera_from_table: calib.table.camera_from_table,
                        }),
                    });
                }
            }
        }
    }
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perturb_and_offset_are_inverse() {
        let d = YawPitch::new(0.3, -0.6).to_vector().into_inner();
        let e = perturb(&d, 0.05, -0.02);
        let (a, b) = tangent_offset(&e, &d);
        assert!((a - 0.05).abs() < 1e-9 && (b + 0.02).abs() < 1e-9, "{a} {b}");
        let angle = crate::geometry::metrics::angular_error_3d_deg(&e, &d).to_radians();
        assert!((angle - (0.05f64.hypot(0.02))).abs() < 1e-12);
        // Growing yaw along e_yaw, growing pitch along e_pitch.
        let yp = YawPitch::from_vector(&perturb(&d, 1e-4, 0.0));
        assert!(yp.yaw > 0.3 && (yp.pitch + 0.6).abs() < 1e-6);
        let yp = YawPitch::from_vector(&perturb(&d, 0.0, 1e-4));
        assert!(yp.pitch > -0.6 && (yp.yaw - 0.3).abs() < 1e-6);
    }
}
