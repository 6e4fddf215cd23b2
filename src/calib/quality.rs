//! What a solve says about its own result: the views it dropped, its parameter estimates, the
//! checks the solvers' `validate` share, and the warnings they attach.

use super::CalibSolveError;
use crate::geometry::Camera;

/// A view left out of the final solve, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct DroppedView {
    pub index: usize,
    pub rms_px: f64,
    pub median_rms_px: f64,
}

/// One intrinsic with its standard deviation (`None` when held fixed or undetermined).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamEstimate {
    pub name: &'static str,
    pub value: f64,
    pub std_dev: Option<f64>,
    pub fixed: bool,
}

/// Relative σ of a focal length above which it is reported as poorly determined.
const FOCAL_REL_STD_WARN: f64 = 0.01;
/// σ of ξ above which it is reported (ξ trades off against γ, k1, k2 on boards that fill little
/// of a wide field of view).
const XI_STD_WARN: f64 = 0.05;
/// σ of the principal point (px) above which it is reported.
const CENTRE_STD_WARN_PX: f64 = 5.0;

pub(crate) fn check_camera(camera: &Camera, what: &str) -> Result<(), CalibSolveError> {
    let params = super::intrinsics::params(camera);
    if let Some(i) = params.iter().position(|v| !v.is_finite()) {
        return Err(CalibSolveError::InvalidResult {
            reason: format!("{what} {} is not finite", super::intrinsics::names(camera)[i]),
        });
    }
    let size = camera.image_size();
    let (fx, fy, cx, cy) = match camera {
        Camera::Pinhole(c) => (c.fx, c.fy, c.cx, c.cy),
        Camera::Mei(c) => (c.fx, c.fy, c.cx, c.cy),
    };
    if fx <= 0.0 || fy <= 0.0 {
        return Err(CalibSolveError::InvalidResult {
            reason: format!("{what} focal lengths ({fx:.1}, {fy:.1}) must be positive"),
        });
    }
    if !(0.0..=size.width as f64).contains(&cx) || !(0.0..=size.height as f64).contains(&cy) {
        return Err(CalibSolveError::InvalidResult {
            reason: format!("{what} principal point ({cx:.1}, {cy:.1}) lies outside the image"),
        });
    }
    Ok(())
}

pub(crate) fn check_rms(what: &str, rms_px: f64, bound_px: f64) -> Result<(), CalibSolveError> {
    if rms_px.is_finite() && rms_px <= bound_px {
        Ok(())
    } else {
        Err(CalibSolveError::RmsTooHigh {
            what: what.into(),
            rms_px,
            bound_px,
        })
    }
}

pub(crate) fn dropped_warnings(dropped: &[DroppedView]) -> Vec<String> {
    dropped
        .iter()
        .map(|d| {
            format!(
                "view {} dropped: RMS {:.3} px vs median {:.3} px (a misdetected or blurred board?)",
                d.index, d.rms_px, d.median_rms_px
            )
        })
        .collect()
}

/// Warnings for intrinsics whose standard deviation is large.
pub(crate) fn uncertainty_warnings(camera: &Camera, params: &[ParamEstimate]) -> Vec<String> {
    let mut out = Vec::new();
    for p in params.iter().filter(|p| !p.fixed) {
        let Some(s) = p.std_dev else {
            out.push(format!(
                "{} is not determined by these views (singular normal equations); fix it or add views",
                p.name
            ));
            continue;
        };
        let large = match p.name {
            "fx" | "fy" => s > FOCAL_REL_STD_WARN * p.value.abs(),
            "xi" => s > XI_STD_WARN,
            "cx" | "cy" => s > CENTRE_STD_WARN_PX,
            _ => false,
        };
        if large {
            let hint = if matches!(camera, Camera::Mei(_)) && matches!(p.name, "fx" | "fy" | "xi") {
                " (fx and ξ trade off on a wide lens: the pixel→bearing mapping can still be good; add \
                 views with the board near the image edges, or fix ξ)"
            } else {
                ""
            };
            out.push(format!(
                "{} = {:.4} ± {:.4} is poorly determined{hint}",
                p.name, p.value, s
            ));
        }
    }
    out
}
