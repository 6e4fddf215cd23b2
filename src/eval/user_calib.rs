//! Studies of the per-user calibration ([`crate::calib::user`]): which cells to fixate, and
//! leave-cells-out evaluation of the correction over a dataset's results.

use super::results::SampleResult;
use crate::calib::user::{CorrectionKind, Fixation, UserCalibration};
use nalgebra::{Point3, Vector3};
use std::collections::BTreeMap;

/// The calibration cells for k fixations: spread over the board (centre first, then corners).
pub fn calibration_cells(k: usize) -> &'static [u8] {
    const ORDER: [u8; 5] = [10, 20, 1, 17, 4];
    &ORDER[..k.min(ORDER.len())]
}

/// Leave-cells-out evaluation of per-user calibration: for each (method, participant), fit on
/// the samples of `cells` and return the corrected copies of every *other* sample (same rows,
/// direction and errors recomputed); also the matching uncorrected rows, for comparison.
pub fn leave_cells_out(
    samples: &[SampleResult],
    plane: &crate::geometry::table::TablePlane,
    grid: &crate::geometry::table::GridLayout,
    cells: &[u8],
    kind: CorrectionKind,
) -> (Vec<SampleResult>, Vec<SampleResult>) {
    let mut groups: BTreeMap<(&str, &str), Vec<&SampleResult>> = BTreeMap::new();
    for s in samples {
        groups.entry((&s.method, &s.participant)).or_default().push(s);
    }
    let (mut corrected, mut held_out) = (Vec::new(), Vec::new());
    for ((_, participant), rows) in groups {
        let fixations: Vec<Fixation> = rows
            .iter()
            .filter(|s| cells.contains(&s.target))
            .filter_map(|s| {
                Some(Fixation {
                    head: Point3::from(s.head_point?),
                    estimate: Vector3::from(s.est_direction?),
                    truth: Vector3::from(s.gt_direction?),
                })
            })
            .collect();
        let Ok(calib) = UserCalibration::fit(participant, &fixations, kind) else {
            continue;
        };
        for s in rows.into_iter().filter(|s| !cells.contains(&s.target)) {
            held_out.push(s.clone());
            corrected.push(correct(s, &calib, plane, grid));
        }
    }
    (corrected, held_out)
}

fn correct(
    s: &SampleResult,
    calib: &UserCalibration,
    plane: &crate::geometry::table::TablePlane,
    grid: &crate::geometry::table::GridLayout,
) -> SampleResult {
    let (Some(head), Some(est)) = (s.head_point, s.est_direction) else {
        return s.clone();
    };
    let head = Point3::from(head);
    let d = calib.apply(&Vector3::from(est), &head);
    let m = super::metrics::evaluate(plane, grid, &head, &Point3::from(s.view_point), &d);
    SampleResult {
        est_direction: Some(d.into()),
        intersection_point: m.intersection_point.map(|p| p.coords.into()),
        distance_error_3d: m.distance_error_3d,
        angular_error_3d: Some(m.angular_error_3d),
        angular_error_2d: Some(m.angular_error_2d),
        hit_table: m.hit.map(|h| [h.x, h.y]),
        cell: m.cell,
        ..s.clone()
    }
}
