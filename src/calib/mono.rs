//! Intrinsic calibration of one camera from board views: closed-form start (Zhang for pinhole,
//! omnidir's ξ = 1 start for Mei), per-view poses by IPPE, then Levenberg–Marquardt over the
//! intrinsics and all board poses; views far worse than the median are dropped and the solve rerun.

use super::board::{check_corner_order, check_views, BoardSpec, ViewCorners};
use super::bundle::{Bundle, Observation};
use super::intrinsics::{self, CameraKind};
use super::options::CalibOptions;
use super::quality::{self, DroppedView, ParamEstimate};
use super::stats::median;
use super::{lm, mei_init, zhang, CalibSolveError};
use crate::geometry::{ippe, pnp, Camera, Pose};
use nalgebra::{Point2, Point3, Vector3};

/// One kept view after the solve.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewFit {
    /// Index into the caller's view list.
    pub index: usize,
    pub camera_from_board: Pose,
    pub rms_px: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MonoCalibration {
    pub camera: Camera,
    /// Per-point RMS over all kept views, px.
    pub rms_px: f64,
    pub views: Vec<ViewFit>,
    pub dropped: Vec<DroppedView>,
    pub params: Vec<ParamEstimate>,
    /// Poorly determined parameters and dropped views, in words.
    pub warnings: Vec<String>,
    pub iterations: usize,
}

impl MonoCalibration {
    /// Passes when every value is finite and the RMS is within `max_rms_px`.
    pub fn validate(&self, max_rms_px: f64) -> Result<(), CalibSolveError> {
        quality::check_camera(&self.camera, "camera")?;
        quality::check_rms("overall", self.rms_px, max_rms_px)
    }
}

/// Views that survived `check_views`, as corner slices.
pub(crate) fn corner_slices(views: &[ViewCorners]) -> Vec<&[Point2<f64>]> {
    views.iter().map(|v| v.corners.as_slice()).collect()
}

/// The camera a solve starts from.
pub(crate) fn initial_camera(
    kind: CameraKind,
    size: crate::geometry::ImageSize,
    object: &[Point3<f64>],
    views: &[&[Point2<f64>]],
    options: &CalibOptions,
) -> Result<Camera, CalibSolveError> {
    Ok(match kind {
        CameraKind::Pinhole => Camera::Pinhole(zhang::initial_pinhole(size, object, views)?),
        CameraKind::Mei => Camera::Mei(mei_init::initial_mei(
            size,
            object,
            views,
            options.fix_xi.unwrap_or(1.0),
        )?),
    })
}

/// Best refined IPPE pose of one board view.
pub(crate) fn board_pose(
    camera: &Camera,
    object: &[Point3<f64>],
    corners: &[Point2<f64>],
) -> Result<pnp::PoseFit, CalibSolveError> {
    let fail = |e: crate::geometry::GeometryError| CalibSolveError::InitialisationFailed {
        reason: format!("no board pose from the initial camera ({e})"),
    };
    let candidates = ippe::solve(camera, object, corners).map_err(fail)?;
    candidates
        .iter()
        .filter_map(|c| pnp::refine_pose(camera, object, corners, &c.camera_from_object).ok())
        .min_by(|a, b| a.rms_px.total_cmp(&b.rms_px))
        .ok_or(CalibSolveError::InitialisationFailed {
            reason: "no board pose could be refined from the initial camera".into(),
        })
}

/// Rejects view sets whose boards are all nearly parallel: the focal length is then not determined
/// (Zhang's degenerate case), whatever the model.
pub(crate) fn check_board_tilts(poses: &[Pose]) -> Result<(), CalibSolveError> {
    let normals: Vec<Vector3<f64>> = poses.iter().map(|p| p.rotation * Vector3::z()).collect();
    let spread = normals
        .iter()
        .flat_map(|a| normals.iter().map(move |b| a.angle(b)))
        .fold(0.0, f64::max)
        .to_degrees();
    if spread < MIN_TILT_SPREAD_DEG {
        return Err(CalibSolveError::Degenerate {
            reason: format!(
                "all boards are within {spread:.1}° of parallel; tilt the board by 20–40° in different \
                 directions between views"
            ),
        });
    }
    Ok(())
}

/// Board normals must differ by at least this much somewhere in the set.
const MIN_TILT_SPREAD_DEG: f64 = 5.0;

/// Indices (into `rms`) of outlier views under the options' rule.
pub(crate) fn outliers(rms: &[f64], options: &CalibOptions) -> (Vec<usize>, f64) {
    let m = median(rms);
    let bound = (options.outlier_factor * m).max(options.outlier_floor_px);
    ((0..rms.len()).filter(|&i| rms[i] > bound).collect(), m)
}

/// Intrinsic estimates of camera `k` of a solved bundle, with standard deviations.
pub(crate) fn estimates(
    bundle: &Bundle,
    k: usize,
    stds: &[Option<f64>],
    offset: usize,
) -> Vec<ParamEstimate> {
    let camera = &bundle.cameras[k];
    let values = intrinsics::params(camera);
    intrinsics::names(camera)
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let free_at = bundle.free[k].iter().position(|&f| f == i);
            ParamEstimate {
                name,
                value: values[i],
                std_dev: free_at.and_then(|j| stds[offset + j]),
                fixed: free_at.is_none(),
            }
        })
        .collect()
}

/// Calibrates one camera. Needs ≥ 3 views of the whole board, in the board's corner order.
pub fn calibrate_camera(
    kind: CameraKind,
    board: &BoardSpec,
    views: &[ViewCorners],
    options: &CalibOptions,
) -> Result<MonoCalibration, CalibSolveError> {
    let size = check_views(board, views, MIN_VIEWS)?;
    check_corner_order(board, views)?;
    let object = board.object_points();
    let all = corner_slices(views);
    let mut camera = initial_camera(kind, size, &object, &all, options)?;
    let poses = all
        .iter()
        .map(|c| board_pose(&camera, &object, c).map(|f| f.camera_from_object))
        .collect::<Result<Vec<_>, _>>()?;
    check_board_tilts(&poses)?;

    let mut kept: Vec<usize> = (0..views.len()).collect();
    let mut dropped = Vec::new();
    let mut poses = poses;
    loop {
        let observations: Vec<Observation> = kept
            .iter()
            .enumerate()
            .map(|(j, &i)| Observation {
                camera: 0,
                view: j,
                corners: all[i],
            })
            .collect();
        let bundle = Bundle {
            free: vec![intrinsics::free_indices(&camera, options)],
            cameras: vec![camera.clone()],
            camera_from_rig: vec![Pose::identity()],
            free_extrinsics: false,
            rig_from_board: kept.iter().map(|&i| poses[i]).collect(),
            free_views: true,
            object: &object,
            observations: &observations,
        };
        let solution = lm::minimise(bundle, options.max_iterations).ok_or(CalibSolveError::Diverged)?;
        let solved = solution.state;
        let rms = solved.observation_rms().ok_or(CalibSolveError::Diverged)?;
        let (bad, median_rms) = outliers(&rms, options);
        if !bad.is_empty() && dropped.is_empty() && kept.len() - bad.len() >= MIN_VIEWS {
            // One pass of outlier removal, then re-solve from the current estimate.
            for &j in &bad {
                dropped.push(DroppedView {
                    index: kept[j],
                    rms_px: rms[j],
                    median_rms_px: median_rms,
                });
            }
            for (j, &i) in kept.iter().enumerate() {
                poses[i] = solved.rig_from_board[j];
            }
            camera = solved.cameras[0].clone();
            kept = kept
                .iter()
                .enumerate()
                .filter(|(j, _)| !bad.contains(j))
                .map(|(_, &i)| i)
                .collect();
            continue;
        }
        let lin = &solution.at_solution;
        let stds = lm::standard_deviations(lin);
        let params = estimates(&solved, 0, &stds, 0);
        let total_points: usize = observations.iter().map(|o| o.corners.len()).sum();
        let rms_px = (lin.rss / total_points.max(1) as f64).sqrt();
        if !rms_px.is_finite() {
            return Err(CalibSolveError::Diverged);
        }
        let mut warnings = quality::dropped_warnings(&dropped);
        warnings.extend(quality::uncertainty_warnings(&solved.cameras[0], &params));
        return Ok(MonoCalibration {
            camera: solved.cameras[0].clone(),
            rms_px,
            views: kept
                .iter()
                .enumerate()
                .map(|(j, &i)| ViewFit {
                    index: i,
                    camera_from_board: solved.rig_from_board[j],
                    rms_px: rms[j],
                })
                .collect(),
            dropped,
            params,
            warnings,
            iterations: solution.iterations,
        });
    }
}

/// Fewest views a calibration accepts (Zhang needs three for five unknowns with zero skew).
pub const MIN_VIEWS: usize = 3;
