//! The intrinsics of either camera model as one flat parameter list, which terms a solve holds
//! fixed, and projection with the parameter Jacobian padded to one fixed width.

use super::options::CalibOptions;
use crate::geometry::{Camera, CameraModel};
use nalgebra::{Matrix2x3, Point2, Point3, SMatrix};

/// Which camera model to calibrate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraKind {
    /// Pinhole + Brown–Conrady, as `cv2.calibrateCamera`.
    Pinhole,
    /// Mei's unified model, as `cv2.omnidir.calibrate` (NICO's wide-angle eyes).
    Mei,
}

/// The most intrinsics either model has (Mei's ten).
pub(crate) const MAX_PARAMS: usize = 10;

pub(crate) const PINHOLE_NAMES: [&str; 9] = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"];
pub(crate) const MEI_NAMES: [&str; 10] = ["fx", "fy", "skew", "cx", "cy", "xi", "k1", "k2", "p1", "p2"];

pub(crate) fn names(camera: &Camera) -> &'static [&'static str] {
    match camera {
        Camera::Pinhole(_) => &PINHOLE_NAMES,
        Camera::Mei(_) => &MEI_NAMES,
    }
}

pub(crate) fn params(camera: &Camera) -> Vec<f64> {
    match camera {
        Camera::Pinhole(c) => c.params().iter().copied().collect(),
        Camera::Mei(c) => c.params().iter().copied().collect(),
    }
}

pub(crate) fn with_params(camera: &Camera, p: &[f64]) -> Camera {
    match camera {
        Camera::Pinhole(c) => Camera::Pinhole(c.with_params(&nalgebra::SVector::from_column_slice(p))),
        Camera::Mei(c) => Camera::Mei(c.with_params(&nalgebra::SVector::from_column_slice(p))),
    }
}

/// Indices (into [`params`]) of the intrinsics the solve adjusts.
pub(crate) fn free_indices(camera: &Camera, options: &CalibOptions) -> Vec<usize> {
    let fixed: Vec<usize> = match camera {
        Camera::Pinhole(_) => {
            let mut f = Vec::new();
            if options.fix_tangential {
                f.extend([6, 7]);
            }
            if options.fix_k3 {
                f.push(8);
            }
            f
        }
        Camera::Mei(_) => {
            let mut f = Vec::new();
            if options.fix_skew {
                f.push(2);
            }
            if options.fix_xi.is_some() {
                f.push(5);
            }
            if options.fix_tangential {
                f.extend([8, 9]);
            }
            f
        }
    };
    (0..names(camera).len()).filter(|i| !fixed.contains(i)).collect()
}

/// A projection with its Jacobians; `d_params` columns beyond the model's count are zero.
pub(crate) struct Projection {
    pub pixel: Point2<f64>,
    pub d_point: Matrix2x3<f64>,
    pub d_params: SMatrix<f64, 2, MAX_PARAMS>,
}

pub(crate) fn project(camera: &Camera, p: &Point3<f64>) -> Option<Projection> {
    let mut d_params = SMatrix::<f64, 2, MAX_PARAMS>::zeros();
    let (pixel, d_point) = match camera {
        Camera::Pinhole(c) => {
            let j = c.project_with_jacobians(p)?;
            d_params.fixed_view_mut::<2, 9>(0, 0).copy_from(&j.d_params);
            (j.pixel, j.d_point)
        }
        Camera::Mei(c) => {
            let j = c.project_with_jacobians(p)?;
            d_params.copy_from(&j.d_params);
            (j.pixel, j.d_point)
        }
    };
    Some(Projection {
        pixel,
        d_point,
        d_params,
    })
}
