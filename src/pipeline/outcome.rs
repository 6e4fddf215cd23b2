//! What one frame produced, and the time each stage took: filled by the perception half, then
//! the estimation half ([`super::perceive`], [`super::estimate`]), read by the loop and the
//! evaluation.

use nalgebra::{Point2, Point3, Vector3};

/// Microseconds spent in each stage of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StageTimes {
    pub detect_us: u32,
    pub landmarks_us: u32,
    pub gaze_us: u32,
    pub geometry_us: u32,
}

/// What one frame produced.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameOutcome {
    pub timestamp_us: u64,
    /// Target number hit (after smoothing), or the nearest one within `cell_reach_mm`
    /// (`near_cell`); `None` for no face or beyond every cell's reach.
    pub cell: Option<u8>,
    /// `cell` is the nearest target, not the square the hit lies on.
    pub near_cell: bool,
    /// Smoothed hit point in table mm.
    pub hit: Option<Point2<f64>>,
    /// Raw (unsmoothed) hit point in table mm.
    pub raw_hit: Option<Point2<f64>>,
    pub head: Option<Point3<f64>>,
    /// Gaze direction, left camera frame.
    pub direction: Option<Vector3<f64>>,
    pub confidence: f64,
    pub face: bool,
    pub others: u8,
    pub fixation: bool,
    pub looking_at_robot: bool,
    pub off_table: bool,
    pub invalid_geometry: bool,
    /// Faces the detector found beyond `max_faces` this frame (either eye, the larger count);
    /// 0 on frames that only tracked.
    pub faces_dropped: u8,
    /// A face mesh was fitted but not taken for a face ([`crate::vision::face_mesh::Implausible`]):
    /// its eye line, span or head-pose residual is not a face's.
    pub implausible_face: bool,
    /// Whether this frame ran the detector (vs tracking from the last landmarks).
    pub detected: bool,
    /// Whether a background scan came back this frame and moved tracking to another person.
    pub switched: bool,
    /// Whether a background scan's result came back this frame (the scout keeps up).
    pub scanned: bool,
    /// Whether the gaze network was skipped and its last answer reused (`PipelineConfig::gaze_reuse`).
    pub gaze_reused: bool,
    /// How far the normalised eyes changed since the last gaze run, grey levels (what
    /// `gaze_reuse_max_change` bounds); `None` when there was none to compare with.
    pub gaze_change: Option<f32>,
    pub times: StageTimes,
}
