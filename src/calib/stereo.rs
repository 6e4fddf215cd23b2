//! Stereo calibration as `cv2.omnidir.stereoCalibrate`: each eye calibrated alone, the relative
//! pose started from the per-view board poses (right_from_left = P_r · P_l⁻¹, robust average), then
//! one joint refinement of both cameras' intrinsics, the relative pose and the left board poses.

use super::board::{check_views, BoardSpec, ViewCorners};
use super::bundle::{Bundle, Observation};
use super::intrinsics::{self, CameraKind};
use super::mono::{self, calibrate_camera, MIN_VIEWS};
use super::options::CalibOptions;
use super::quality::{self, DroppedView, ParamEstimate};
use super::stats::median;
use super::{lm, CalibSolveError, Calibration};
use crate::geometry::{
    stereo::StereoRig,
    table::{GridLayout, TablePlane},
    Camera, Pose,
};
use nalgebra::{Translation3, UnitQuaternion, Vector3};

/// One pair kept by the joint solve.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoViewFit {
    pub index: usize,
    pub left_from_board: Pose,
    pub rms_left_px: f64,
    pub rms_right_px: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StereoCalibration {
    pub left: Camera,
    pub right: Camera,
    /// X_right = R·X_left + t.
    pub right_from_left: Pose,
    pub rms_left_px: f64,
    pub rms_right_px: f64,
    pub views: Vec<StereoViewFit>,
    /// Pairs left out (dropped by either eye's calibration or by the joint solve).
    pub dropped: Vec<DroppedView>,
    pub left_params: Vec<ParamEstimate>,
    pub right_params: Vec<ParamEstimate>,
    pub translation_std_mm: [f64; 3],
    /// Standard deviation of the relative rotation (norm of the three axis σ), degrees.
    pub rotation_std_deg: f64,
    pub warnings: Vec<String>,
    pub iterations: usize,
}

impl StereoCalibration {
    pub fn baseline_mm(&self) -> f64 {
        self.right_from_left.translation.vector.norm()
    }

    pub fn rotation_deg(&self) -> f64 {
        self.right_from_left.rotation.angle().to_degrees()
    }

    pub fn rig(&self) -> StereoRig {
        StereoRig {
            left: self.left.clone(),
            right: self.right.clone(),
            right_from_left: self.right_from_left,
        }
    }

    /// Passes when both cameras are finite and plausible and both RMS are within `max_rms_px`.
    pub fn validate(&self, max_rms_px: f64) -> Result<(), CalibSolveError> {
        quality::check_camera(&self.left, "left camera")?;
        quality::check_camera(&self.right, "right camera")?;
        quality::check_rms("left", self.rms_left_px, max_rms_px)?;
        quality::check_rms("right", self.rms_right_px, max_rms_px)?;
        let t = self.right_from_left.translation.vector;
        if !(t.iter().all(|v| v.is_finite())
            && self.right_from_left.rotation.coords.iter().all(|v| v.is_finite()))
        {
            return Err(CalibSolveError::InvalidResult {
                reason: "right_from_left is not finite".into(),
            });
        }
        Ok(())
    }

    /// The calibration file content for this rig and a fitted table plane. Validates first (the
    /// rig, then every check `Calibration::load` applies), so a bad solve is never saved.
    pub fn to_calibration(
        &self,
        table: &TablePlane,
        grid: GridLayout,
        description: &str,
        max_rms_px: f64,
    ) -> Result<Calibration, CalibSolveError> {
        self.validate(max_rms_px)?;
        let calibration = Calibration {
            description: description.to_owned(),
            rig: self.rig(),
            table: *table,
            grid,
        };
        Calibration::from_file(&calibration.to_file()).map_err(|e| CalibSolveError::InvalidResult {
            reason: e.to_string(),
        })
    }
}

/// Robust average of relative poses: the rotation closest (sum of angles) to all others, and the
/// component-wise median translation. Good enough to start the joint refinement.
pub(crate) fn robust_mean_pose(poses: &[Pose]) -> Pose {
    let rotation: UnitQuaternion<f64> = poses
        .iter()
        .map(|a| {
            let cost: f64 = poses.iter().map(|b| a.rotation.angle_to(&b.rotation)).sum();
            (cost, a.rotation)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(UnitQuaternion::identity(), |(_, r)| r);
    let component = |k: usize| median(&poses.iter().map(|p| p.translation.vector[k]).collect::<Vec<_>>());
    Pose::from_parts(
        Translation3::from(Vector3::new(component(0), component(1), component(2))),
        rotation,
    )
}

/// Calibrates both eyes and their relative pose from matched pairs of board views.
pub fn calibrate_stereo(
    kind: CameraKind,
    board: &BoardSpec,
    left: &[ViewCorners],
    right: &[ViewCorners],
    options: &CalibOptions,
) -> Result<StereoCalibration, CalibSolveError> {
    if left.len() != right.len() {
        return Err(CalibSolveError::MismatchedViewCounts {
            left: left.len(),
            right: right.len(),
        });
    }
    check_views(board, left, MIN_VIEWS)?;
    check_views(board, right, MIN_VIEWS)?;
    let mono_left = calibrate_camera(kind, board, left, options)?;
    let mono_right = calibrate_camera(kind, board, right, options)?;
    let mut dropped: Vec<DroppedView> = mono_left.dropped.clone();
    for d in &mono_right.dropped {
        if !dropped.iter().any(|e| e.index == d.index) {
            dropped.push(d.clone());
        }
    }
    let mut pairs: Vec<(usize, Pose, Pose)> = mono_left
        .views
        .iter()
        .filter_map(|l| {
            let r = mono_right.views.iter().find(|r| r.index == l.index)?;
            Some((l.index, l.camera_from_board, r.camera_from_board))
        })
        .collect();
    if pairs.len() < MIN_VIEWS {
        return Err(CalibSolveError::TooFewViews {
            needed: MIN_VIEWS,
            got: pairs.len(),
        });
    }
    let relative: Vec<Pose> = pairs.iter().map(|(_, l, r)| r * l.inverse()).collect();
    let mut right_from_left = robust_mean_pose(&relative);
    let object = board.object_points();
    let mut cameras = vec![mono_left.camera.clone(), mono_right.camera.clone()];
    let mut joint_dropped = false;
    loop {
        let observations: Vec<Observation> = pairs
            .iter()
            .enumerate()
            .flat_map(|(j, (i, _, _))| {
                [
                    Observation {
                        camera: 0,
                        view: j,
                        corners: &left[*i].corners,
                    },
                    Observation {
                        camera: 1,
                        view: j,
                        corners: &right[*i].corners,
                    },
                ]
            })
            .collect();
        let bundle = Bundle {
            free: cameras
                .iter()
                .map(|c| intrinsics::free_indices(c, options))
                .collect(),
            cameras: cameras.clone(),
            camera_from_rig: vec![Pose::identity(), right_from_left],
            free_extrinsics: true,
            rig_from_board: pairs.iter().map(|p| p.1).collect(),
            free_views: true,
            object: &object,
            observations: &observations,
        };
        let solution = lm::minimise(bundle, options.max_iterations).ok_or(CalibSolveError::Diverged)?;
        let solved = &solution.state;
        let rms = solved.observation_rms().ok_or(CalibSolveError::Diverged)?;
        let pair_rms: Vec<f64> = rms
            .chunks(2)
            .map(|c| ((c[0] * c[0] + c[1] * c[1]) / 2.0).sqrt())
            .collect();
        let (bad, median_rms) = mono::outliers(&pair_rms, options);
        if !bad.is_empty() && !joint_dropped && pairs.len() - bad.len() >= MIN_VIEWS {
            joint_dropped = true;
            for &j in &bad {
                dropped.push(DroppedView {
                    index: pairs[j].0,
                    rms_px: pair_rms[j],
                    median_rms_px: median_rms,
                });
            }
            cameras = solved.cameras.clone();
            right_from_left = solved.camera_from_rig[1];
            for (j, p) in pairs.iter_mut().enumerate() {
                p.1 = solved.rig_from_board[j];
            }
            pairs = pairs
                .into_iter()
                .enumerate()
                .filter(|(j, _)| !bad.contains(j))
                .map(|(_, p)| p)
                .collect();
            continue;
        }
        let stds = lm::standard_deviations(&solution.at_solution);
        let n_left = solved.free[0].len();
        let extrinsic_at = n_left + solved.free[1].len();
        let left_params = mono::estimates(solved, 0, &stds, 0);
        let right_params = mono::estimates(solved, 1, &stds, n_left);
        let std = |k: usize| stds[extrinsic_at + k].unwrap_or(f64::INFINITY);
        let rotation_std_deg = (std(0).powi(2) + std(1).powi(2) + std(2).powi(2))
            .sqrt()
            .to_degrees();
        let per_camera = |k: usize| {
            let sum: f64 = rms.iter().skip(k).step_by(2).map(|r| r * r).sum();
            (sum / pairs.len() as f64).sqrt()
        };
        let (rms_left_px, rms_right_px) = (per_camera(0), per_camera(1));
        if !(rms_left_px.is_finite() && rms_right_px.is_finite()) {
            return Err(CalibSolveError::Diverged);
        }
        let mut warnings = quality::dropped_warnings(&dropped);
        for (side, camera, params) in [
            ("left", &solved.cameras[0], &left_params),
            ("right", &solved.cameras[1], &right_params),
        ] {
            warnings.extend(
                quality::uncertainty_warnings(camera, params)
                    .into_iter()
                    .map(|w| format!("{side}: {w}")),
            );
        }
        return Ok(StereoCalibration {
            left: solved.cameras[0].clone(),
            right: solved.cameras[1].clone(),
            right_from_left: solved.camera_from_rig[1],
            rms_left_px,
            rms_right_px,
            views: pairs
                .iter()
                .enumerate()
                .map(|(j, p)| StereoViewFit {
                    index: p.0,
                    left_from_board: solved.rig_from_board[j],
                    rms_left_px: rms[2 * j],
                    rms_right_px: rms[2 * j + 1],
                })
                .collect(),
            dropped,
            left_params,
            right_params,
            translation_std_mm: [std(3), std(4), std(5)],
            rotation_std_deg,
            warnings,
            iterations: solution.iterations,
        });
    }
}
