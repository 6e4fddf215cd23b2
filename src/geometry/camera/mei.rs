//! Mei's unified omnidirectional model, exactly as OpenCV's `cv2.omnidir`: the point is put on the
//! unit sphere, projected from a centre shifted by ξ along the axis, distorted (k1, k2, p1, p2),
//! then mapped to pixels with a skewed camera matrix. NICO's See3CAM CU135 wide-angle eyes need it.

use super::{CameraModel, ImageSize, ProjectionJacobians, RadialTangential};
use nalgebra::{
    Matrix2, Matrix2x3, OMatrix, Point2, Point3, RowVector3, SVector, UnitVector3, Vector2, Vector3, U10, U2,
};

/// Parameters in [`CameraModel::params`] order: `[fx, fy, s, cx, cy, xi, k1, k2, p1, p2]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mei {
    pub size: ImageSize,
    pub fx: f64,
    pub fy: f64,
    /// Skew: u = fx·xd + s·yd + cx.
    pub skew: f64,
    pub cx: f64,
    pub cy: f64,
    /// Offset of the projection centre from the sphere centre (0 = pinhole, 1 = parabolic).
    pub xi: f64,
    /// Radial–tangential coefficients; `k3` is always zero in this model.
    pub distortion: RadialTangential,
}

/// Smallest admissible denominator Zs + ξ: below it the point is outside the model's valid region.
const MIN_DENOMINATOR: f64 = 1e-9;

impl Mei {
    /// The intrinsics in OpenCV `omnidir`'s order; the model has no k3, so the distortion's is
    /// held at zero.
    #[allow(clippy::too_many_arguments)] // the model's own seven intrinsics, as `omnidir` names them
    pub fn new(
        size: ImageSize,
        fx: f64,
        fy: f64,
        skew: f64,
        cx: f64,
        cy: f64,
        xi: f64,
        distortion: RadialTangential,
    ) -> Self {
        Self {
            size,
            fx,
            fy,
            skew,
            cx,
            cy,
            xi,
            distortion: RadialTangential {
                k3: 0.0,
                ..distortion
            },
        }
    }

    pub fn project_with_point_jacobian(&self, p: &Point3<f64>) -> Option<(Point2<f64>, Matrix2x3<f64>)> {
        self.project_with_jacobians(p).map(|j| (j.pixel, j.d_point))
    }

    /// ‖P‖ and w = Z + ξ‖P‖, or `None` outside the valid region: w must be positive, and for
    /// ξ > 1 the point must lie in front of the horizon Zs = −1/ξ, beyond which the projection
    /// folds back onto pixels that already belong to visible points.
    fn sphere_denominator(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        let norm = p.coords.norm();
        let w = p.z + self.xi * norm;
        let folded = self.xi > 1.0 && p.z * self.xi < -norm;
        (norm > 0.0 && w > MIN_DENOMINATOR * norm && !folded).then_some((norm, w))
    }

    fn camera_matrix(&self) -> Matrix2<f64> {
        Matrix2::new(self.fx, self.skew, 0.0, self.fy)
    }

    fn to_pixel(&self, d: &Vector2<f64>) -> Point2<f64> {
        Point2::new(self.fx * d.x + self.skew * d.y + self.cx, self.fy * d.y + self.cy)
    }
}

impl CameraModel for Mei {
    type ParamCount = U10;

    fn image_size(&self) -> ImageSize {
        self.size
    }

    fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        let (_, w) = self.sphere_denominator(p)?;
        let d = self.distortion.distort(&Vector2::new(p.x / w, p.y / w));
        Some(self.to_pixel(&d))
    }

    fn project_with_jacobians(&self, p: &Point3<f64>) -> Option<ProjectionJacobians<U10>> {
        let (norm, w) = self.sphere_denominator(p)?;
        let undistorted = Vector2::new(p.x / w, p.y / w);
        let d = self.distortion.distort_with_jacobians(&undistorted);
        // w = Z + ξ‖P‖, so ∂w/∂P = ξ P/‖P‖ + e_z.
        let dw = RowVector3::new(
            self.xi * p.x / norm,
            self.xi * p.y / norm,
            1.0 + self.xi * p.z / norm,
        );
        let mut d_undistorted = Matrix2x3::zeros();
        d_undistorted.set_row(0, &(RowVector3::new(1.0 / w, 0.0, 0.0) - dw * (p.x / (w * w))));
        d_undistorted.set_row(1, &(RowVector3::new(0.0, 1.0 / w, 0.0) - dw * (p.y / (w * w))));
        let k = self.camera_matrix();
        let d_point = k * d.d_point * d_undistorted;

        let mut d_params = OMatrix::<f64, U2, U10>::zeros();
        d_params[(0, 0)] = d.point.x;
        d_params[(1, 1)] = d.point.y;
        d_params[(0, 2)] = d.point.y;
        d_params[(0, 3)] = 1.0;
        d_params[(1, 4)] = 1.0;
        // ∂(x, y)/∂ξ = −(x, y)·‖P‖/w.
        let d_undistorted_d_xi = -undistorted * (norm / w);
        d_params.set_column(5, &(k * d.d_point * d_undistorted_d_xi));
        d_params
            .fixed_view_mut::<2, 4>(0, 6)
            .copy_from(&(k * d.d_coeffs.fixed_view::<2, 4>(0, 0)));
        Some(ProjectionJacobians {
            pixel: self.to_pixel(&d.point),
            d_point,
            d_params,
        })
    }

    fn unproject(&self, px: &Point2<f64>) -> Option<UnitVector3<f64>> {
        let yd = (px.y - self.cy) / self.fy;
        let xd = (px.x - self.cx - self.skew * yd) / self.fx;
        let u = self.distortion.undistort(&Vector2::new(xd, yd))?;
        let r2 = u.norm_squared();
        let discriminant = 1.0 + (1.0 - self.xi * self.xi) * r2;
        if discriminant < 0.0 {
            return None;
        }
        let eta = (self.xi + discriminant.sqrt()) / (1.0 + r2);
        // The + root is the visible branch: Zs ≥ −1/ξ, the horizon `project` enforces.
        Some(UnitVector3::new_normalize(Vector3::new(
            eta * u.x,
            eta * u.y,
            eta - self.xi,
        )))
    }

    fn params(&self) -> SVector<f64, 10> {
        let d = &self.distortion;
        SVector::<f64, 10>::from_column_slice(&[
            self.fx, self.fy, self.skew, self.cx, self.cy, self.xi, d.k1, d.k2, d.p1, d.p2,
        ])
    }

    fn with_params(&self, p: &SVector<f64, 10>) -> Self {
        let distortion = RadialTangential {
            k1: p[6],
            k2: p[7],
            p1: p[8],
            p2: p[9],
            k3: 0.0,
        };
        Self::new(self.size, p[0], p[1], p[2], p[3], p[4], p[5], distortion)
    }
}
