//! Initial Mei camera as `cv2.omnidir.calibrate` builds it (after Mei & Rives, ICRA 2007): assume
//! ξ = 1, no distortion and the principal point at the image centre. With ξ = 1 the pixel (u, v)
//! (centred) is the ray (u, v, γ/2 − ρ²/(2γ)), ρ² = u² + v², for the generalised focal γ. Per view,
//! the third row of "ray × (R·X + t) = 0" is linear in (r11, r12, r21, r22, t1, t2) and free of γ;
//! orthonormality gives r31, r32 and the scale; the other two rows are then linear in (γ, 1/γ, t3).
//! The median γ over the views starts the refinement (fx = fy = γ).

use super::CalibSolveError;
use crate::geometry::{ImageSize, Mei, RadialTangential};
use nalgebra::{DMatrix, DVector, Point2, Point3, SMatrix, SVector};

/// Generalised focal γ of one view, or `None` where the view gives no consistent solution.
fn view_gamma(object: &[Point3<f64>], centred: &[(f64, f64)]) -> Option<f64> {
    let mut mtm = SMatrix::<f64, 6, 6>::zeros();
    for (o, &(u, v)) in object.iter().zip(centred) {
        let row = SVector::<f64, 6>::from_column_slice(&[v * o.x, v * o.y, -u * o.x, -u * o.y, v, -u]);
        mtm += row * row.transpose();
    }
    let eig = mtm.symmetric_eigen();
    let smallest = (0..6).min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))?;
    let a = eig.eigenvectors.column(smallest);
    let (r11, r12, r21, r22, t1, t2) = (a[0], a[1], a[2], a[3], a[4], a[5]);
    // r31·r32 = −(r11 r12 + r21 r22), r31² − r32² = |r2,xy|² − |r1,xy|².
    let p = -(r11 * r12 + r21 * r22);
    let q = (r12 * r12 + r22 * r22) - (r11 * r11 + r21 * r21);
    let r31_sq = (q + (q * q + 4.0 * p * p).sqrt()) / 2.0;
    let (r31, r32) = if r31_sq > 1e-12 * (q.abs() + p.abs()).max(1e-300) {
        (r31_sq.sqrt(), p / r31_sq.sqrt())
    } else {
        (0.0, (-q).max(0.0).sqrt())
    };
    let mut best: Option<(f64, f64)> = None;
    for sign3 in [1.0, -1.0] {
        for sign in [1.0, -1.0] {
            let scale = sign / (r11 * r11 + r21 * r21 + r31 * r31).sqrt();
            let (r31, r32) = (sign3 * r31 * scale, sign3 * r32 * scale);
            let n = object.len();
            let mut m = DMatrix::zeros(2 * n, 3);
            let mut rhs = DVector::zeros(2 * n);
            for (k, (o, &(u, v))) in object.iter().zip(centred).enumerate() {
                let p1 = scale * (r11 * o.x + r12 * o.y + t1);
                let p2 = scale * (r21 * o.x + r22 * o.y + t2);
                let z = r31 * o.x + r32 * o.y;
                let rho2 = u * u + v * v;
                // Unknowns (γ, 1/γ, t3); rows v·P3 − w·P2 = 0 and w·P1 − u·P3 = 0.
                m.set_row(2 * k, &nalgebra::RowVector3::new(-p2 / 2.0, rho2 * p2 / 2.0, v));
                rhs[2 * k] = -v * z;
                m.set_row(
                    2 * k + 1,
                    &nalgebra::RowVector3::new(p1 / 2.0, -rho2 * p1 / 2.0, -u),
                );
                rhs[2 * k + 1] = u * z;
            }
            // Column scaling keeps the solve conditioned (γ ~ 10³, 1/γ ~ 10⁻³).
            let scales: Vec<f64> = (0..3).map(|j| m.column(j).norm().max(1e-300)).collect();
            for (j, scale) in scales.iter().enumerate() {
                m.column_mut(j).unscale_mut(*scale);
            }
            let Ok(x) = m.clone().svd(true, true).solve(&rhs, 1e-12) else {
                continue;
            };
            let (gamma, inv_gamma, t3) = (x[0] / scales[0], x[1] / scales[1], x[2] / scales[2]);
            let in_front = object.iter().all(|o| r31 * o.x + r32 * o.y + t3 > 0.0);
            if !(gamma > 0.0 && inv_gamma > 0.0 && in_front) {
                continue;
            }
            let residual = (&m * &x - &rhs).norm();
            if best.is_none_or(|(r, _)| residual < r) {
                best = Some((residual, (gamma / inv_gamma).sqrt()));
            }
        }
    }
    best.map(|(_, g)| g).filter(|g| g.is_finite())
}

/// The initial camera; `xi` other than 1 (a fixed ξ) rescales γ so the centre keeps its focal.
pub(crate) fn initial_mei(
    size: ImageSize,
    object: &[Point3<f64>],
    views: &[&[Point2<f64>]],
    xi: f64,
) -> Result<Mei, CalibSolveError> {
    let (cx, cy) = ((size.width as f64 - 1.0) / 2.0, (size.height as f64 - 1.0) / 2.0);
    let mut gammas: Vec<f64> = views
        .iter()
        .filter_map(|corners| {
            let centred: Vec<(f64, f64)> = corners.iter().map(|c| (c.x - cx, c.y - cy)).collect();
            view_gamma(object, &centred)
        })
        .collect();
    if gammas.is_empty() {
        return Err(CalibSolveError::InitialisationFailed {
            reason: "no view gave a generalised focal length (γ); the boards may be too small or all \
                     centred on the optical axis"
                .into(),
        });
    }
    gammas.sort_by(f64::total_cmp);
    let gamma = gammas[gammas.len() / 2];
    let f = gamma * (1.0 + xi) / 2.0;
    Ok(Mei::new(size, f, f, 0.0, cx, cy, xi, RadialTangential::default()))
}
