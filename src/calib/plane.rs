//! The table plane: the pose of the display's checkerboard in the left camera frame. IPPE gives both
//! planar solutions; each is refined (left view, then jointly with the right view through the rig
//! when it is given) and the better kept. With both views the corners are also triangulated by the
//! rig as a cross-check of the pose.

use super::board::{check_views, BoardSpec, ViewCorners};
use super::bundle::{Bundle, Observation};
use super::{lm, quality, CalibSolveError};
use crate::geometry::{
    stereo::StereoRig,
    table::{GridLayout, TablePlane},
    Pose,
};
use nalgebra::Point3;

#[derive(Debug, Clone, PartialEq)]
pub struct TablePlaneFit {
    pub table: TablePlane,
    pub rms_left_px: f64,
    pub rms_right_px: Option<f64>,
    /// RMS of the other IPPE solution after refinement: close to `rms_left_px` means the pose is
    /// ambiguous from the left view alone (a board seen nearly head-on).
    pub alternative_rms_px: f64,
    /// Triangulated corners vs the fitted board corners, mm (both views only).
    pub triangulation_rms_mm: Option<f64>,
    pub triangulation_max_mm: Option<f64>,
}

impl TablePlaneFit {
    pub fn validate(&self, max_rms_px: f64) -> Result<(), CalibSolveError> {
        quality::check_rms("table plane (left)", self.rms_left_px, max_rms_px)?;
        if let Some(r) = self.rms_right_px {
            quality::check_rms("table plane (right)", r, max_rms_px)?;
        }
        let p = &self.table.camera_from_table;
        if !(p
            .translation
            .vector
            .iter()
            .chain(p.rotation.coords.iter())
            .all(|v| v.is_finite()))
        {
            return Err(CalibSolveError::InvalidResult {
                reason: "camera_from_table is not finite".into(),
            });
        }
        Ok(())
    }
}

/// Fits the table plane from the display board's corners: `left` (and optionally `right`) list
/// inner corner (c, r) at index r·inner_cols + c, the table-frame point (s·c, s·r, 0).
pub fn fit_table_plane(
    rig: &StereoRig,
    grid: &GridLayout,
    left: &ViewCorners,
    right: Option<&ViewCorners>,
) -> Result<TablePlaneFit, CalibSolveError> {
    let board = BoardSpec::from_grid(grid);
    check_views(&board, std::slice::from_ref(left), 1)?;
    if let Some(r) = right {
        check_views(&board, std::slice::from_ref(r), 1)?;
    }
    let object = board.object_points();
    let candidates = crate::geometry::ippe::solve(&rig.left, &object, &left.corners).map_err(|e| {
        CalibSolveError::InitialisationFailed {
            reason: format!("IPPE found no pose for the display board ({e})"),
        }
    })?;
    let mut fits: Vec<(f64, Pose, f64, Option<f64>)> = Vec::new();
    for c in &candidates {
        let Ok(refined) =
            crate::geometry::pnp::refine_pose(&rig.left, &object, &left.corners, &c.camera_from_object)
        else {
            continue;
        };
        match right {
            None => fits.push((refined.rms_px, refined.camera_from_object, refined.rms_px, None)),
            Some(r) => {
                if let Some((pose, l, rr)) = joint_pose(
                    rig,
                    &object,
                    &left.corners,
                    &r.corners,
                    refined.camera_from_object,
                ) {
                    fits.push(((l * l + rr * rr).sqrt(), pose, l, Some(rr)));
                }
            }
        }
    }
    fits.sort_by(|a, b| a.0.total_cmp(&b.0));
    let Some(&(_, pose, rms_left_px, rms_right_px)) = fits.first() else {
        return Err(CalibSolveError::InitialisationFailed {
            reason: "no table pose could be refined; are the corners in the table's (c, r) order?".into(),
        });
    };
    let alternative_rms_px = fits.get(1).map_or(f64::INFINITY, |f| f.2);
    let (triangulation_rms_mm, triangulation_max_mm) = match right {
        Some(r) => {
            let errors: Vec<f64> = object
                .iter()
                .zip(&left.corners)
                .zip(&r.corners)
                .map(|((o, l), rr)| {
                    rig.triangulate_pixels(l, rr)
                        .map_or(f64::INFINITY, |t| (t.point - pose * o).norm())
                })
                .collect();
            let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
            (Some(rms), Some(errors.iter().copied().fold(0.0, f64::max)))
        }
        None => (None, None),
    };
    let fit = TablePlaneFit {
        table: TablePlane {
            camera_from_table: pose,
        },
        rms_left_px,
        rms_right_px,
        alternative_rms_px,
        triangulation_rms_mm,
        triangulation_max_mm,
    };
    if !rms_left_px.is_finite() {
        return Err(CalibSolveError::Diverged);
    }
    Ok(fit)
}

/// Board pose (left frame) refined on both views with the rig fixed; per-camera RMS.
pub(crate) fn joint_pose(
    rig: &StereoRig,
    object: &[Point3<f64>],
    left: &[nalgebra::Point2<f64>],
    right: &[nalgebra::Point2<f64>],
    initial: Pose,
) -> Option<(Pose, f64, f64)> {
    let observations = [
        Observation {
            camera: 0,
            view: 0,
            corners: left,
        },
        Observation {
            camera: 1,
            view: 0,
            corners: right,
        },
    ];
    let bundle = Bundle {
        cameras: vec![rig.left.clone(), rig.right.clone()],
        free: vec![Vec::new(), Vec::new()],
        camera_from_rig: vec![Pose::identity(), rig.right_from_left],
        free_extrinsics: false,
        rig_from_board: vec![initial],
        free_views: true,
        object,
        observations: &observations,
    };
    let solved = lm::minimise(bundle, 100)?.state;
    let rms = solved.observation_rms()?;
    Some((solved.rig_from_board[0], rms[0], rms[1]))
}
