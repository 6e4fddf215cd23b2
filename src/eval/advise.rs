//! Layout advice: for an angular error distribution and the table geometry, the expected chance
//! that a look at each target lands in its square (Monte Carlo, seeded), and the smallest square
//! side of a square centred on each target for which a chosen hit rate is reached (from the
//! Chebyshev distances of the simulated hits, so no sweep over layouts is needed).

use super::results::EvalResults;
use super::synthetic::{gaussian_pair, perturb, tangent_offset};
use super::EvalError;
use crate::calib::Calibration;
use crate::geometry::table::Ray;
use crate::rng::SplitMix64;
use nalgebra::Point3;
use rayon::prelude::*;
use serde::Serialize;

/// How wrong gaze is.
#[derive(Debug, Clone, PartialEq)]
pub enum ErrorModel {
    /// Isotropic Gaussian on the sphere, σ per axis (degrees); bias in yaw/pitch tangent degrees.
    Gaussian { sigma_deg: f64, bias_deg: [f64; 2] },
    /// Tangent offsets (radians) measured on a dataset, resampled with replacement.
    Empirical { offsets: Vec<(f64, f64)> },
}

impl ErrorModel {
    /// One method's measured offsets of estimate from ground truth.
    pub fn from_results(results: &EvalResults, method: &str) -> Result<Self, EvalError> {
        let offsets: Vec<(f64, f64)> = results
            .of_method(method)
            .filter_map(|s| {
                let (e, g) = (s.est_direction?, s.gt_direction?);
                Some(tangent_offset(&e.into(), &g.into()))
            })
            .collect();
        if offsets.is_empty() {
            return Err(EvalError::Invalid(format!(
                "no estimates of method `{method}` in the results"
            )));
        }
        Ok(Self::Empirical { offsets })
    }

    fn draw(&self, rng: &mut SplitMix64) -> (f64, f64) {
        match self {
            ErrorModel::Gaussian { sigma_deg, bias_deg } => {
                let (a, b) = gaussian_pair(rng);
                let s = sigma_deg.to_radians();
                (a * s + bias_deg[0].to_radians(), b * s + bias_deg[1].to_radians())
            }
            ErrorModel::Empirical { offsets } => {
                let i = (rng.uniform() * offsets.len() as f64) as usize;
                offsets.get(i).copied().unwrap_or((0.0, 0.0))
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellRate {
    pub target: u8,
    pub centre_table_mm: [f64; 2],
    /// Share of rays that land in this target's square of the calibrated layout.
    pub hit_rate: f64,
    /// Side (mm) a square centred on this target needs for the wanted hit rate; `None` when
    /// too many rays miss the table altogether.
    pub square_for_wanted_mm: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Advice {
    pub square_mm: f64,
    pub wanted: f64,
    pub cells: Vec<CellRate>,
    pub mean_hit_rate: f64,
    pub worst_hit_rate: f64,
    /// Smallest square side (mm, centred on each target) whose hit rate averaged over the
    /// targets reaches `wanted`, and the one for which every target reaches it.
    pub smallest_square_for_mean_mm: Option<f64>,
    pub smallest_square_for_worst_mm: Option<f64>,
}

/// Per target: the hit rate in the calibrated layout and the Chebyshev distances (mm, table
/// axes; ∞ for no hit) of `draws` Monte Carlo hits from the target centre, sorted.
fn simulate(
    calib: &Calibration,
    head: &Point3<f64>,
    model: &ErrorModel,
    draws: usize,
    seed: u64,
) -> Vec<(u8, [f64; 2], f64, Vec<f64>)> {
    let grid = &calib.grid;
    (1..=grid.target_count() as u8)
        .into_par_iter()
        .filter_map(|target| {
            let c = grid.target_centre(target)?;
            let centre = calib.table.camera_from_table * Point3::new(c.x, c.y, 0.0);
            let truth = (centre - head).normalize();
            let mut rng = SplitMix64::new(seed ^ (target as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let mut hits = 0usize;
            let mut distances: Vec<f64> = (0..draws)
                .map(|_| {
                    let (a, b) = model.draw(&mut rng);
                    let ray = Ray {
                        origin: *head,
                        direction: perturb(&truth, a, b),
                    };
                    match calib.table.intersect(&ray) {
                        Ok(h) => {
                            hits +=
                                usize::from(grid.cell_at(&h.table).and_then(|s| s.number) == Some(target));
                            (h.table.x - c.x).abs().max((h.table.y - c.y).abs())
                        }
                        Err(_) => f64::INFINITY,
                    }
                })
                .collect();
            distances.sort_by(f64::total_cmp);
            Some((target, [c.x, c.y], hits as f64 / draws.max(1) as f64, distances))
        })
        .collect()
}

/// Share of distances strictly below `half`.
fn rate(distances: &[f64], half: f64) -> f64 {
    distances.partition_point(|d| *d < half) as f64 / distances.len().max(1) as f64
}

/// The side s with rate(s/2) ≥ wanted: twice the wanted quantile of the distances.
fn side_for(distances: &[f64], wanted: f64) -> Option<f64> {
    let n = distances.len();
    let k = ((wanted * n as f64).ceil() as usize).clamp(1, n.max(1));
    let d = *distances.get(k - 1)?;
    d.is_finite().then_some(2.0 * d + 1e-9)
}

/// Per-target hit rates for the calibrated layout from `head`, and the square sizes that reach
/// `wanted`. `draws` Monte Carlo rays per target, seeded.
pub fn advise(
    calib: &Calibration,
    head: &Point3<f64>,
    model: &ErrorModel,
    wanted: f64,
    draws: usize,
    seed: u64,
) -> Advice {
    let sims = simulate(calib, head, model, draws, seed);
    let cells: Vec<CellRate> = sims
        .iter()
        .map(|(target, centre, hit_rate, d)| CellRate {
            target: *target,
            centre_table_mm: *centre,
            hit_rate: *hit_rate,
            square_for_wanted_mm: side_for(d, wanted),
        })
        .collect();
    let n = cells.len().max(1) as f64;
    let mean_rate = |side: f64| sims.iter().map(|s| rate(&s.3, side / 2.0)).sum::<f64>() / n;
    // Bisection on the side: the mean rate grows with it.
    let hi = cells
        .iter()
        .filter_map(|c| c.square_for_wanted_mm)
        .fold(0.0, f64::max);
    let for_mean = (hi > 0.0 && mean_rate(hi) >= wanted).then(|| {
        let (mut lo, mut hi) = (0.0, hi);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if mean_rate(mid) >= wanted {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi
    });
    let for_worst = cells
        .iter()
        .map(|c| c.square_for_wanted_mm)
        .collect::<Option<Vec<f64>>>()
        .map(|v| v.into_iter().fold(0.0, f64::max));
    Advice {
        square_mm: calib.grid.square_mm,
        wanted,
        mean_hit_rate: cells.iter().map(|c| c.hit_rate).sum::<f64>() / n,
        worst_hit_rate: cells.iter().map(|c| c.hit_rate).fold(f64::INFINITY, f64::min),
        cells,
        smallest_square_for_mean_mm: for_mean,
        smallest_square_for_worst_mm: for_worst,
    }
}

impl Advice {
    pub fn text(&self) -> String {
        let size = |s: Option<f64>| {
            s.map_or("none (too many rays miss the table)".into(), |s| {
                format!("{s:.0} mm")
            })
        };
        let mut out = format!(
            "squares of {:.0} mm: mean hit rate {:.1} %, worst cell {:.1} %\n",
            self.square_mm,
            100.0 * self.mean_hit_rate,
            100.0 * self.worst_hit_rate
        );
        for c in &self.cells {
            let side = c
                .square_for_wanted_mm
                .map_or("–".into(), |s| format!("{s:.0} mm"));
            out.push_str(&format!(
                "  target {:>2}: {:5.1} %  (a square of {side} would reach {:.0} %)\n",
                c.target,
                100.0 * c.hit_rate,
                100.0 * self.wanted
            ));
        }
        out.push_str(&format!(
            "smallest square for {:.0} % on average: {}; for every cell: {}\n",
            100.0 * self.wanted,
            size(self.smallest_square_for_mean_mm),
            size(self.smallest_square_for_worst_mm)
        ));
        out
    }
}
