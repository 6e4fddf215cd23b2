//! `calib/*.toml`: both cameras, the stereo extrinsics, the table plane and its grid. Versioned,
//! units in the key names, validated on load with errors that name the offending field.

use crate::geometry::{
    pose,
    stereo::StereoRig,
    table::{GridLayout, TablePlane},
    Camera, ImageSize, Mei, Pinhole, RadialTangential,
};
use crate::link::MAX_CELL;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const SCHEMA_VERSION: u32 = 1;

/// Rotations whose RᵀR deviates from I by more than this are rejected (a typo, not rounding).
const ORTHONORMAL_TOLERANCE: f64 = 1e-6;

#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    #[error("cannot read calibration file {path}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("cannot write calibration file {path}")]
    Write { path: PathBuf, source: std::io::Error },
    #[error("calibration file {path} is not valid: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("calibration field `{field}` is invalid: {reason}")]
    Invalid { field: String, reason: String },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> CalibError {
    CalibError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// One camera's intrinsics as written in the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum CameraFile {
    /// OpenCV `projectPoints`: pinhole + Brown–Conrady (k1, k2, p1, p2, k3).
    Pinhole {
        image_size_px: [u32; 2],
        fx_px: f64,
        fy_px: f64,
        cx_px: f64,
        cy_px: f64,
        #[serde(default)]
        k1: f64,
        #[serde(default)]
        k2: f64,
        #[serde(default)]
        p1: f64,
        #[serde(default)]
        p2: f64,
        #[serde(default)]
        k3: f64,
    },
    /// OpenCV `omnidir`: Mei unified model (ξ, k1, k2, p1, p2, skew).
    Mei {
        image_size_px: [u32; 2],
        fx_px: f64,
        fy_px: f64,
        #[serde(default)]
        skew_px: f64,
        cx_px: f64,
        cy_px: f64,
        xi: f64,
        #[serde(default)]
        k1: f64,
        #[serde(default)]
        k2: f64,
        #[serde(default)]
        p1: f64,
        #[serde(default)]
        p2: f64,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cameras {
    pub left: CameraFile,
    pub right: CameraFile,
}

/// A rigid transform as a row-major rotation matrix and a translation in mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseFile {
    pub rotation: [[f64; 3]; 3],
    pub translation_mm: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableFile {
    /// Table (display checkerboard) frame → left camera frame, as `solvePnP` returns it.
    pub camera_from_table: PoseFile,
    pub grid: GridLayout,
}

/// The file as written. `Calibration::load` turns it into validated geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    pub schema: u32,
    #[serde(default)]
    pub description: String,
    pub cameras: Cameras,
    /// Left camera frame → right camera frame (X_right = R·X_left + t).
    pub right_from_left: PoseFile,
    /// Absent only in a rig-only file (`calibrate stereo` before `calibrate plane`), which the
    /// runtime refuses to load.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<TableFile>,
}

/// A validated calibration, ready for the pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub description: String,
    pub rig: StereoRig,
    pub table: TablePlane,
    pub grid: GridLayout,
}

impl Calibration {
    pub fn load(path: &Path) -> Result<Self, CalibError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml(&text).map_err(|e| match e {
            CalibError::Parse { message, .. } => CalibError::Parse {
                path: path.to_owned(),
                message,
            },
            other => other,
        })
    }

    pub fn from_toml(text: &str) -> Result<Self, CalibError> {
        let file: CalibrationFile = toml::from_str(text).map_err(|e| CalibError::Parse {
            path: PathBuf::new(),
            message: e.to_string(),
        })?;
        Self::from_file(&file)
    }

    pub fn from_file(file: &CalibrationFile) -> Result<Self, CalibError> {
        let rig = RigCalibration::from_file(file)?;
        let Some((table, grid)) = rig.table else {
            return Err(invalid(
                "table",
                "missing: this file holds only the stereo rig; add the table plane with \
                 `nico-gaze calibrate plane IMAGE_L [IMAGE_R] --calib FILE`",
            ));
        };
        Ok(Self {
            description: rig.description,
            rig: rig.rig,
            table,
            grid,
        })
    }

    /// The file form of this calibration (what calibration solvers write).
    pub fn to_file(&self) -> CalibrationFile {
        RigCalibration::from(self.clone()).to_file()
    }

    pub fn save(&self, path: &Path) -> Result<(), CalibError> {
        RigCalibration::from(self.clone()).save(path)
    }
}

/// A calibration whose table plane may still be missing: what `calibrate stereo` writes and
/// `calibrate plane` completes. Everything present is validated as in [`Calibration`].
#[derive(Debug, Clone, PartialEq)]
pub struct RigCalibration {
    pub description: String,
    pub rig: StereoRig,
    pub table: Option<(TablePlane, GridLayout)>,
}

impl From<Calibration> for RigCalibration {
    fn from(c: Calibration) -> Self {
        Self {
            description: c.description,
            rig: c.rig,
            table: Some((c.table, c.grid)),
        }
    }
}

impl RigCalibration {
    pub fn load(path: &Path) -> Result<Self, CalibError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibError::Read {
            path: path.to_owned(),
            source,
        })?;
        let file: CalibrationFile = toml::from_str(&text).map_err(|e| CalibError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        Self::from_file(&file)
    }

    pub fn from_file(file: &CalibrationFile) -> Result<Self, CalibError> {
        if file.schema != SCHEMA_VERSION {
            return Err(invalid(
                "schema",
                format!(
                    "version {} is not supported (this build reads {SCHEMA_VERSION})",
                    file.schema
                ),
            ));
        }
        let left = camera_from_file(&file.cameras.left, "cameras.left")?;
        let right = camera_from_file(&file.cameras.right, "cameras.right")?;
        let right_from_left = pose_from_file(&file.right_from_left, "right_from_left")?;
        if right_from_left.translation.vector.norm() < 1.0 {
            return Err(invalid(
                "right_from_left.translation_mm",
                "the baseline is below 1 mm: not a stereo rig",
            ));
        }
        let table = file.table.as_ref().map(table_from_file).transpose()?;
        Ok(Self {
            description: file.description.clone(),
            rig: StereoRig {
                left,
                right,
                right_from_left,
            },
            table,
        })
    }

    pub fn to_file(&self) -> CalibrationFile {
        CalibrationFile {
            schema: SCHEMA_VERSION,
            description: self.description.clone(),
            cameras: Cameras {
                left: camera_to_file(&self.rig.left),
                right: camera_to_file(&self.rig.right),
            },
            right_from_left: pose_to_file(&self.rig.right_from_left),
            table: self.table.map(|(table, grid)| TableFile {
                camera_from_table: pose_to_file(&table.camera_from_table),
                grid,
            }),
        }
    }

    /// Writes through a temporary file and a rename, so an interrupted write never leaves a
    /// truncated calibration behind.
    pub fn save(&self, path: &Path) -> Result<(), CalibError> {
        let text = toml::to_string_pretty(&self.to_file()).map_err(|e| CalibError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let write_error = |source| CalibError::Write {
            path: path.to_owned(),
            source,
        };
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        std::fs::write(&tmp, text).map_err(write_error)?;
        std::fs::rename(&tmp, path).map_err(write_error)
    }
}

fn table_from_file(file: &TableFile) -> Result<(TablePlane, GridLayout), CalibError> {
    let camera_from_table = pose_from_file(&file.camera_from_table, "table.camera_from_table")?;
    let grid = file.grid;
    check_grid(&grid)?;
    let table = TablePlane { camera_from_table };
    if table.distance_mm() < 1.0 {
        return Err(invalid(
            "table.camera_from_table",
            "the table plane passes through the left camera",
        ));
    }
    Ok((table, grid))
}

/// Inner corners per side a table grid may have: a checkerboard needs 2, and no display the
/// runtime numbers has more than this many.
pub const GRID_INNER_CORNERS: std::ops::RangeInclusive<u32> = 2..=64;
/// Squares larger than this (mm) are not a table display.
pub const MAX_SQUARE_MM: f64 = 1000.0;

/// The grid's numbers are checked before anything multiplies them: corner counts in
/// [`GRID_INNER_CORNERS`], targets numbered within the wire's cells 1..=[`MAX_CELL`], squares in
/// (0, [`MAX_SQUARE_MM`]] mm.
fn check_grid(grid: &GridLayout) -> Result<(), CalibError> {
    for (name, value) in [("inner_cols", grid.inner_cols), ("inner_rows", grid.inner_rows)] {
        if !GRID_INNER_CORNERS.contains(&value) {
            return Err(invalid(
                format!("table.grid.{name}"),
                format!(
                    "must lie in {}..={} inner corners, got {value}",
                    GRID_INNER_CORNERS.start(),
                    GRID_INNER_CORNERS.end()
                ),
            ));
        }
    }
    if !(grid.square_mm.is_finite() && grid.square_mm > 0.0 && grid.square_mm <= MAX_SQUARE_MM) {
        return Err(invalid(
            "table.grid.square_mm",
            format!(
                "must be a length in (0, {MAX_SQUARE_MM}] mm, got {}",
                grid.square_mm
            ),
        ));
    }
    let targets = grid.target_count();
    if targets > usize::from(MAX_CELL) {
        return Err(invalid(
            "table.grid",
            format!(
                "{}×{} inner corners make {targets} target squares; the wire numbers cells \
                 1..={MAX_CELL}",
                grid.inner_cols, grid.inner_rows
            ),
        ));
    }
    Ok(())
}

fn check_finite(field: &str, name: &str, value: f64) -> Result<(), CalibError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(invalid(format!("{field}.{name}"), "must be a finite number"))
    }
}

fn check_positive(field: &str, name: &str, value: f64) -> Result<(), CalibError> {
    check_finite(field, name, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            format!("{field}.{name}"),
            format!("must be > 0, got {value}"),
        ))
    }
}

fn check_size(field: &str, size: [u32; 2]) -> Result<ImageSize, CalibError> {
    if size[0] == 0 || size[1] == 0 || size[0] > 16384 || size[1] > 16384 {
        return Err(invalid(
            format!("{field}.image_size_px"),
            format!("{}×{} is not a camera image size", size[0], size[1]),
        ));
    }
    Ok(ImageSize::new(size[0], size[1]))
}

fn check_principal_point(field: &str, size: ImageSize, cx: f64, cy: f64) -> Result<(), CalibError> {
    check_finite(field, "cx_px", cx)?;
    check_finite(field, "cy_px", cy)?;
    if cx < 0.0 || cx > size.width as f64 {
        return Err(invalid(
            format!("{field}.cx_px"),
            format!("{cx} lies outside the {}-pixel-wide image", size.width),
        ));
    }
    if cy < 0.0 || cy > size.height as f64 {
        return Err(invalid(
            format!("{field}.cy_px"),
            format!("{cy} lies outside the {}-pixel-high image", size.height),
        ));
    }
    Ok(())
}

fn camera_from_file(c: &CameraFile, field: &str) -> Result<Camera, CalibError> {
    match *c {
        CameraFile::Pinhole {
            image_size_px,
            fx_px,
            fy_px,
            cx_px,
            cy_px,
            k1,
            k2,
            p1,
            p2,
            k3,
        } => {
            let size = check_size(field, image_size_px)?;
            check_positive(field, "fx_px", fx_px)?;
            check_positive(field, "fy_px", fy_px)?;
            check_principal_point(field, size, cx_px, cy_px)?;
            for (name, v) in [("k1", k1), ("k2", k2), ("p1", p1), ("p2", p2), ("k3", k3)] {
                check_finite(field, name, v)?;
            }
            Ok(Camera::Pinhole(Pinhole::new(
                size,
                fx_px,
                fy_px,
                cx_px,
                cy_px,
                RadialTangential { k1, k2, p1, p2, k3 },
            )))
        }
        CameraFile::Mei {
            image_size_px,
            fx_px,
            fy_px,
            skew_px,
            cx_px,
            cy_px,
            xi,
            k1,
            k2,
            p1,
            p2,
        } => {
            let size = check_size(field, image_size_px)?;
            check_positive(field, "fx_px", fx_px)?;
            check_positive(field, "fy_px", fy_px)?;
            check_principal_point(field, size, cx_px, cy_px)?;
            check_finite(field, "xi", xi)?;
            if !(0.0..=10.0).contains(&xi) {
                return Err(invalid(
                    format!("{field}.xi"),
                    format!("must lie in [0, 10], got {xi}"),
                ));
            }
            for (name, v) in [
                ("skew_px", skew_px),
                ("k1", k1),
                ("k2", k2),
                ("p1", p1),
                ("p2", p2),
            ] {
                check_finite(field, name, v)?;
            }
            Ok(Camera::Mei(Mei::new(
                size,
                fx_px,
                fy_px,
                skew_px,
                cx_px,
                cy_px,
                xi,
                RadialTangential {
                    k1,
                    k2,
                    p1,
                    p2,
                    k3: 0.0,
                },
            )))
        }
    }
}

fn camera_to_file(c: &Camera) -> CameraFile {
    match c {
        Camera::Pinhole(p) => CameraFile::Pinhole {
            image_size_px: [p.size.width, p.size.height],
            fx_px: p.fx,
            fy_px: p.fy,
            cx_px: p.cx,
            cy_px: p.cy,
            k1: p.distortion.k1,
            k2: p.distortion.k2,
            p1: p.distortion.p1,
            p2: p.distortion.p2,
            k3: p.distortion.k3,
        },
        Camera::Mei(m) => CameraFile::Mei {
            image_size_px: [m.size.width, m.size.height],
            fx_px: m.fx,
            fy_px: m.fy,
            skew_px: m.skew,
            cx_px: m.cx,
            cy_px: m.cy,
            xi: m.xi,
            k1: m.distortion.k1,
            k2: m.distortion.k2,
            p1: m.distortion.p1,
            p2: m.distortion.p2,
        },
    }
}

fn pose_from_file(p: &PoseFile, field: &str) -> Result<crate::geometry::Pose, CalibError> {
    let r = Matrix3::from_fn(|i, j| p.rotation[i][j]);
    if !r.iter().all(|v| v.is_finite()) {
        return Err(invalid(format!("{field}.rotation"), "must hold finite numbers"));
    }
    let deviation = (r.transpose() * r - Matrix3::identity()).abs().max();
    if deviation > ORTHONORMAL_TOLERANCE {
        return Err(invalid(
            format!("{field}.rotation"),
            format!("is not orthonormal (|RᵀR − I| = {deviation:.2e})"),
        ));
    }
    if r.determinant() < 0.0 {
        return Err(invalid(
            format!("{field}.rotation"),
            "is a reflection (determinant −1), not a rotation",
        ));
    }
    let t = Vector3::from(p.translation_mm);
    if !t.iter().all(|v| v.is_finite()) {
        return Err(invalid(
            format!("{field}.translation_mm"),
            "must hold finite numbers",
        ));
    }
    Ok(pose::from_matrix(&r, &t))
}

fn pose_to_file(p: &crate::geometry::Pose) -> PoseFile {
    let r = p.rotation.to_rotation_matrix();
    PoseFile {
        rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
        translation_mm: p.translation.vector.into(),
    }
}
