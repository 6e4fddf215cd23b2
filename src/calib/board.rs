//! The calibration board and the detected corners of one image, with the input checks every solver
//! runs first (so bad input is an error that names the view, never a panic or a NaN).

use super::CalibSolveError;
use crate::geometry::{homography, table::GridLayout, ImageSize};
use nalgebra::{Point2, Point3, Vector2};

/// A view whose board→pixel homography fits this much worse than the median view (and worse than
/// [`SCRAMBLED_FLOOR_PX`]) has mislabelled corners: lens distortion alone bends a grid far less.
const SCRAMBLED_FACTOR: f64 = 10.0;
const SCRAMBLED_FLOOR_PX: f64 = 15.0;

/// A checkerboard: inner corner (c, r) lies at (s·c, s·r, 0) in the board frame; corners are
/// listed row-major (c fastest), the order `cv2.findChessboardCorners` and [`GridLayout`] use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardSpec {
    pub inner_cols: u32,
    pub inner_rows: u32,
    pub square_mm: f64,
}

impl BoardSpec {
    /// The paper's intrinsic calibration board: 7×4 inner corners, 32 mm squares.
    pub const NICO_CALIBRATION: BoardSpec = BoardSpec {
        inner_cols: 7,
        inner_rows: 4,
        square_mm: 32.0,
    };

    /// The board drawn on the table display (same corner convention as the table frame).
    pub fn from_grid(grid: &GridLayout) -> Self {
        Self {
            inner_cols: grid.inner_cols,
            inner_rows: grid.inner_rows,
            square_mm: grid.square_mm,
        }
    }

    pub fn corner_count(&self) -> usize {
        (self.inner_cols * self.inner_rows) as usize
    }

    pub fn object_points(&self) -> Vec<Point3<f64>> {
        (0..self.inner_rows)
            .flat_map(|r| {
                (0..self.inner_cols)
                    .map(move |c| Point3::new(self.square_mm * c as f64, self.square_mm * r as f64, 0.0))
            })
            .collect()
    }

    pub(crate) fn check(&self) -> Result<(), CalibSolveError> {
        if self.inner_cols < 3 || self.inner_rows < 2 {
            return Err(CalibSolveError::InvalidBoard {
                reason: format!(
                    "{}×{} inner corners; need at least 3×2",
                    self.inner_cols, self.inner_rows
                ),
            });
        }
        if !(self.square_mm.is_finite() && self.square_mm > 0.0) {
            return Err(CalibSolveError::InvalidBoard {
                reason: format!("square size {} mm must be a positive length", self.square_mm),
            });
        }
        Ok(())
    }
}

/// The corners found in one image, in the board's row-major order.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewCorners {
    pub image_size: ImageSize,
    pub corners: Vec<Point2<f64>>,
}

/// Checks the board and every view (corner count, finiteness, one image size) and returns the size.
pub(crate) fn check_views(
    board: &BoardSpec,
    views: &[ViewCorners],
    needed: usize,
) -> Result<ImageSize, CalibSolveError> {
    board.check()?;
    if views.len() < needed {
        return Err(CalibSolveError::TooFewViews {
            needed,
            got: views.len(),
        });
    }
    let size = views[0].image_size;
    for (i, v) in views.iter().enumerate() {
        if v.corners.len() != board.corner_count() {
            return Err(CalibSolveError::CornerCount {
                view: i,
                expected: board.corner_count(),
                got: v.corners.len(),
            });
        }
        if let Some(c) = v
            .corners
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite()))
        {
            return Err(CalibSolveError::NonFiniteCorner { view: i, corner: c });
        }
        if v.image_size != size {
            return Err(CalibSolveError::ImageSizeMismatch {
                view: i,
                expected_w: size.width,
                expected_h: size.height,
                got_w: v.image_size.width,
                got_h: v.image_size.height,
            });
        }
    }
    Ok(size)
}

/// RMS (px) of the best board→pixel homography of one view; infinite if none exists.
fn homography_rms(object: &[Point3<f64>], corners: &[Point2<f64>]) -> f64 {
    let from: Vec<Vector2<f64>> = object.iter().map(|p| p.xy().coords).collect();
    let to: Vec<Vector2<f64>> = corners.iter().map(|c| c.coords).collect();
    let Ok(h) = homography::estimate(&from, &to) else {
        return f64::INFINITY;
    };
    let sum: f64 = from
        .iter()
        .zip(&to)
        .map(|(a, b)| {
            let p = h * a.push(1.0);
            (p.xy() / p.z - b).norm_squared()
        })
        .sum();
    (sum / from.len() as f64).sqrt()
}

/// Refuses views whose corners are not in grid order (a detector labelling bug), before they
/// poison the closed-form initialisation.
pub(crate) fn check_corner_order(board: &BoardSpec, views: &[ViewCorners]) -> Result<(), CalibSolveError> {
    let object = board.object_points();
    let rms: Vec<f64> = views
        .iter()
        .map(|v| homography_rms(&object, &v.corners))
        .collect();
    let median = super::stats::median(&rms);
    for (view, &r) in rms.iter().enumerate() {
        // Infinite (no homography at all) counts as scrambled too.
        if r > SCRAMBLED_FLOOR_PX && (r.is_nan() || r > SCRAMBLED_FACTOR * median) {
            return Err(CalibSolveError::ScrambledCorners {
                view,
                rms_px: r,
                median_px: median,
            });
        }
    }
    Ok(())
}
