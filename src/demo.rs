//! The geometry demo: a synthetic person opposite the robot looks at each target; their head is
//! projected into both eyes, triangulated back, and the gaze ray is cut with the table. It runs the
//! same geometry the live loop uses, so a wrong calibration file shows up here first.

use crate::calib::Calibration;
use crate::geometry::{metrics, table::Ray, GeometryError};
use nalgebra::{Point3, Rotation3, Vector3};
use std::fmt;

/// One demo line: target → hit cell.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoRow {
    pub target: u8,
    pub head_left_px: (f64, f64),
    pub head_right_px: (f64, f64),
    pub head_error_mm: f64,
    /// Hit cell number; `None` when the ray misses every target square.
    pub cell: Option<u8>,
    pub distance_mm: Option<f64>,
}

impl fmt::Display for DemoRow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let cell = self.cell.map_or("none".to_owned(), |c| c.to_string());
        let dist = self.distance_mm.map_or("-".to_owned(), |d| format!("{d:.1} mm"));
        write!(
            f,
            "target {:>2}  head L ({:7.1}, {:6.1}) px  R ({:7.1}, {:6.1}) px  triangulated ±{:.3} mm  -> cell {:>4}  ({} from target centre)",
            self.target, self.head_left_px.0, self.head_left_px.1, self.head_right_px.0, self.head_right_px.1, self.head_error_mm, cell, dist
        )
    }
}

/// Runs the demo for every target, with the gaze rotated by `gaze_error_deg` about the vertical.
pub fn run(
    calib: &Calibration,
    head: &Point3<f64>,
    gaze_error_deg: f64,
) -> Result<Vec<DemoRow>, GeometryError> {
    let rig = &calib.rig;
    let left_px = rig.left.project(head).ok_or(GeometryError::Unprojectable3d)?;
    let right_px = rig
        .right
        .project(&(rig.right_from_left * head))
        .ok_or(GeometryError::Unprojectable3d)?;
    let triangulated = rig.triangulate_pixels(&left_px, &right_px)?;
    let error = Rotation3::from_axis_angle(
        &nalgebra::Unit::new_normalize(calib.table.normal()),
        gaze_error_deg.to_radians(),
    );
    let mut rows = Vec::new();
    for target in (1..=calib.grid.target_count() as u8).rev() {
        let Some(centre) = calib.grid.target_centre(target) else {
            continue;
        };
        let centre_cam = calib.table.camera_from_table * Point3::new(centre.x, centre.y, 0.0);
        let direction: Vector3<f64> = error * (centre_cam - triangulated.point);
        let hit = calib.table.intersect(&Ray {
            origin: triangulated.point,
            direction,
        });
        let (cell, distance_mm) = match hit {
            Ok(h) => (
                calib.grid.cell_at(&h.table).and_then(|s| s.number),
                Some(metrics::plane_distance_mm(&h.table, &centre)),
            ),
            Err(_) => (None, None),
        };
        rows.push(DemoRow {
            target,
            head_left_px: (left_px.x, left_px.y),
            head_right_px: (right_px.x, right_px.y),
            head_error_mm: (triangulated.point - head).norm(),
            cell,
            distance_mm,
        });
    }
    Ok(rows)
}
