//! The paper's protocol geometry that goes with a calibration: where the person sits. Here, below
//! the demo, the simulator and the evaluation, so all three import it downward.

use super::Calibration;
use nalgebra::Point3;

/// A head 700 mm beyond the board centre and 300 mm above the table, on the person's side.
pub fn default_head(calib: &Calibration) -> Point3<f64> {
    let g = &calib.grid;
    let centre = calib.table.camera_from_table
        * Point3::new(
            g.square_mm * (g.cols() as f64 - 2.0) / 2.0,
            g.square_mm * (g.rows() as f64 - 2.0) / 2.0,
            0.0,
        );
    let mut normal = calib.table.normal();
    if normal.dot(&(-centre.coords)) < 0.0 {
        normal = -normal;
    }
    let away = centre.coords - normal * centre.coords.dot(&normal);
    centre + away.normalize() * 700.0 + normal * 300.0
}
