//! The rest of a frame once its face is perceived ([`super::perceive`]): the right eye by
//! epipolar match beside the gaze network, the triangulated head point, the head pose, the
//! per-person correction, the ray's cut with the table and the temporal layer (smoothing,
//! fixation).

use super::{
    config::PipelineConfig,
    outcome::FrameOutcome,
    perceive::{micros, Perceived},
    temporal::{confidence, Evidence, FixationDetector, OneEuro2, Smoother, SmootherKind, WindowedMedian2},
};
use crate::calib::Calibration;
use crate::geometry::{pnp::PoseFit, stereo::Triangulation, table::Ray, GeometryError, Pose};
use crate::image::RgbImage;
use crate::infer::InferError;
use crate::vision::{
    epipolar_match::EpipolarMatcher,
    face_mesh::{Landmarks, LEFT_IMAGE_EYE, RIGHT_IMAGE_EYE},
    gaze::GazeEstimator,
    gaze_reuse::{ReuseFrame, ReusePolicy},
    head_pose,
    head_pose::FaceModel,
};
use nalgebra::{Point2, Point3, Vector3};
use std::time::Instant;

/// A frame's gaze direction and the right view's eye midpoint, each `None` when not found.
type GazeAndMatch = (Option<Vector3<f64>>, Option<Point2<f64>>);

pub struct Estimator {
    config: PipelineConfig,
    calib: Calibration,
    gaze: GazeEstimator,
    /// When the gaze network may be skipped; `None` with reuse off.
    gaze_reuse: Option<ReusePolicy>,
    face_model: FaceModel,
    smoother: Smoother,
    fixation: FixationDetector,
    last_head_pose: Option<Pose>,
    user_calibration: Option<crate::calib::UserCalibration>,
    /// Finds the left eye midpoint in the right view (`RightEye::EpipolarMatch`).
    matcher: EpipolarMatcher,
}

impl Estimator {
    pub fn new(
        config: PipelineConfig,
        calib: Calibration,
        gaze: GazeEstimator,
        face_model: FaceModel,
    ) -> Self {
        Self {
            smoother: match config.smoother {
                SmootherKind::OneEuro => Smoother::OneEuro(OneEuro2::new(
                    config.smoothing_min_cutoff_hz,
                    config.smoothing_beta,
                )),
                SmootherKind::Median => Smoother::Median(WindowedMedian2::new(config.median_window)),
            },
            fixation: FixationDetector::new(config.fixation_ms),
            gaze_reuse: config.gaze_reuse_policy(),
            matcher: EpipolarMatcher::new(config.min_match_correlation),
            config,
            calib,
            gaze,
            face_model,
            last_head_pose: None,
            user_calibration: None,
        }
    }

    pub fn calibration(&self) -> &Calibration {
        &self.calib
    }

    pub fn gaze(&self) -> &GazeEstimator {
        &self.gaze
    }

    pub fn head_pose(&self) -> Option<&Pose> {
        self.last_head_pose.as_ref()
    }

    pub fn face_model(&self) -> &FaceModel {
        &self.face_model
    }

    pub fn set_user_calibration(&mut self, calibration: Option<crate::calib::UserCalibration>) {
        self.user_calibration = calibration;
    }

    /// A frame without a face: the temporal state and the kept gaze run are forgotten.
    fn lose_face(&mut self, timestamp_us: u64) {
        self.smoother.reset();
        self.fixation.update(None, timestamp_us);
        self.last_head_pose = None;
        self.gaze.forget_kept_run();
    }

    /// Forgets the temporal state (e.g. after a camera reconnect).
    pub fn reset(&mut self) {
        self.smoother.reset();
        self.fixation.update(None, 0);
        self.last_head_pose = None;
        self.gaze.forget_kept_run();
    }

    /// The estimation of a frame whose perception saw `seen` (`None`: no face, the temporal
    /// state is forgotten). `Ok(false)`: the right view's match was refused, and the perception
    /// should detect afresh.
    pub fn conclude(
        &mut self,
        seen: Option<&Perceived>,
        left: &RgbImage,
        right: &RgbImage,
        out: &mut FrameOutcome,
    ) -> Result<bool, InferError> {
        match seen {
            None => {
                self.lose_face(out.timestamp_us);
                Ok(true)
            }
            Some(seen) => self.estimate(seen, left, right, out),
        }
    }

    /// Head point, head pose, gaze, the ray's cut with the table and the temporal layer for a
    /// frame whose face `seen` perceived. `Ok(false)`: the right view's match was refused, so
    /// the perception should detect afresh ([`super::perceive::Perceiver::lose_right_view`]).
    fn estimate(
        &mut self,
        seen: &Perceived,
        left: &RgbImage,
        right: &RgbImage,
        out: &mut FrameOutcome,
    ) -> Result<bool, InferError> {
        let _span = tracing::debug_span!("gaze_and_geometry").entered();
        if out.switched {
            self.gaze.forget_kept_run();
        }
        if out.detected || out.switched {
            self.matcher.forget_depth();
        }
        let start = Instant::now();
        let pose = self.fit_head_pose(&seen.landmarks);
        let pose = self.accept_pose(pose, &seen.landmarks, out);
        out.times.geometry_us = micros(start);
        let (direction, right_midpoint) = self.gaze_beside_match(seen, left, right, pose.as_ref(), out)?;
        let start = Instant::now();
        let Some(head) = self.head_point(&seen.landmarks, right_midpoint, out) else {
            return Ok(right_midpoint.is_some());
        };
        out.times.geometry_us += micros(start);
        let Some(direction) = direction else {
            return Ok(true);
        };
        let start = Instant::now();
        let direction = match &self.user_calibration {
            Some(user) => user.apply(&direction, &head.point),
            None => direction,
        };
        out.direction = Some(direction);
        // The person's own recorded glance when the calibration has one, else the ray's geometry.
        out.looking_at_robot = self
            .user_calibration
            .as_ref()
            .and_then(|user| user.looks_at_robot(&direction, &head.point))
            .unwrap_or_else(|| {
                passes_near(
                    &head.point,
                    &direction,
                    &self.calib.rig.right_centre(),
                    self.config.robot_radius_mm,
                )
            });
        self.table_hit(&head, direction, seen.presence, out);
        if out.looking_at_robot {
            // Looking at the robot is looking at no cell; the hit point stays for the record.
            out.cell = None;
            out.near_cell = false;
        }
        out.fixation = self.fixation.update(out.cell, out.timestamp_us);
        out.times.geometry_us += micros(start);
        Ok(true)
    }

    /// The paper's head point: the eye midpoint, triangulated; `None` (invalid geometry) when
    /// the two eyes' midpoints do not agree within the configured reprojection bound.
    fn head_point(
        &mut self,
        landmarks: &Landmarks,
        right_midpoint: Option<Point2<f64>>,
        out: &mut FrameOutcome,
    ) -> Option<Triangulation> {
        let left = landmarks.eye_midpoint();
        let head = right_midpoint
            .and_then(|right| self.calib.rig.triangulate_pixels(&left, &right).ok())
            .filter(|t| t.rms_error_px() <= self.config.max_triangulation_px);
        match &head {
            Some(head) => out.head = Some(head.point),
            None => {
                out.invalid_geometry = true;
                self.smoother.reset();
            }
        }
        head
    }

    /// Head pose from the left eye's landmarks, started from the last frame's pose.
    fn fit_head_pose(&self, landmarks: &Landmarks) -> Result<PoseFit, GeometryError> {
        head_pose::estimate(
            &self.calib.rig.left,
            &self.face_model,
            landmarks,
            self.last_head_pose.as_ref(),
        )
    }

    /// The head pose the gaze is normalised with, when it is a face's; `None` (invalid geometry)
    /// without one, and the kept gaze run is forgotten.
    fn accept_pose(
        &mut self,
        pose: Result<PoseFit, GeometryError>,
        landmarks: &Landmarks,
        out: &mut FrameOutcome,
    ) -> Option<PoseFit> {
        let why = match pose {
            Ok(pose) => match head_pose::implausibility(&pose, landmarks) {
                None => {
                    self.last_head_pose = Some(pose.camera_from_object);
                    return Some(pose);
                }
                Some(why) => Some(why),
            },
            Err(_) => None,
        };
        if let Some(why) = why {
            tracing::debug!(%why, "face mesh rejected");
            out.implausible_face = true;
        }
        out.invalid_geometry = true;
        self.last_head_pose = None;
        self.gaze.forget_kept_run();
        None
    }

    /// The gaze direction (left camera frame) for `pose`, with the right view's epipolar match
    /// run beside it on the other worker when this frame tracked by matching: both need only
    /// the left landmarks. A refused match leaves the frame without a head point, and the next
    /// frame detects.
    fn gaze_beside_match(
        &mut self,
        seen: &Perceived,
        left: &RgbImage,
        right: &RgbImage,
        pose: Option<&PoseFit>,
        out: &mut FrameOutcome,
    ) -> Result<GazeAndMatch, InferError> {
        let Self {
            gaze,
            gaze_reuse,
            face_model,
            calib,
            matcher,
            ..
        } = self;
        let reuse = gaze_reuse.as_ref().map(|policy| ReuseFrame {
            policy,
            timestamp_us: out.timestamp_us,
        });
        let camera = &calib.rig.left;
        let mut gaze_stage = |out: &mut FrameOutcome| match pose {
            Some(pose) => run_gaze(gaze, left, camera, face_model, pose, reuse.as_ref(), out),
            None => Ok(None),
        };
        if !seen.match_due {
            return Ok((gaze_stage(out)?, seen.right_midpoint));
        }
        let (found, direction) = rayon::join(
            || {
                let lm = &seen.landmarks;
                let corners = [
                    LEFT_IMAGE_EYE[0],
                    LEFT_IMAGE_EYE[1],
                    RIGHT_IMAGE_EYE[0],
                    RIGHT_IMAGE_EYE[1],
                ]
                .map(|i| lm.pixel(i));
                matcher.eye_midpoint(&calib.rig, left, right, &lm.eye_midpoint(), &corners)
            },
            || gaze_stage(out),
        );
        Ok((direction?, found))
    }

    /// The gaze ray from `head` cut with the table: the smoothed hit, its cell and the
    /// confidence; off the table (smoother reset) when the ray misses the plane.
    fn table_hit(
        &mut self,
        head: &Triangulation,
        direction: Vector3<f64>,
        presence: f32,
        out: &mut FrameOutcome,
    ) {
        let ray = Ray {
            origin: head.point,
            direction,
        };
        let Ok(hit) = self.calib.table.intersect(&ray) else {
            out.off_table = true;
            self.smoother.reset();
            return;
        };
        out.raw_hit = Some(hit.table);
        let (smoothed, speed) = self.smoother.filter(hit.table, out.timestamp_us);
        out.hit = Some(smoothed);
        let grid = &self.calib.grid;
        let named = grid.nearest_target(&smoothed, self.config.cell_reach_mm);
        out.cell = named.map(|t| t.number);
        out.near_cell = named.is_some_and(|t| !t.on_square());
        out.off_table = named.is_none();
        // A hit beside its cell is as close to flipping as one on an edge.
        let edge_margin = match named {
            Some(t) if t.on_square() => grid.distance_to_cell_edge(&smoothed).unwrap_or(0.0),
            _ => 0.0,
        } / (grid.square_mm / 2.0);
        out.confidence = confidence(&Evidence {
            presence: presence as f64,
            triangulation_px: head.rms_error_px(),
            edge_margin,
            speed_mm_s: speed,
        });
    }
}

/// The gaze network's direction (left camera frame) for a head pose, or the kept run's when
/// `reuse` allows; `None` (invalid geometry) when the face's crop cannot be normalised.
fn run_gaze(
    gaze: &mut GazeEstimator,
    left: &RgbImage,
    camera: &crate::geometry::camera::Camera,
    face_model: &FaceModel,
    pose: &PoseFit,
    reuse: Option<&ReuseFrame<'_>>,
    out: &mut FrameOutcome,
) -> Result<Option<Vector3<f64>>, InferError> {
    let start = Instant::now();
    let found = gaze.estimate_or_reuse(left, camera, face_model, &pose.camera_from_object, reuse)?;
    out.times.gaze_us = micros(start);
    out.gaze_change = gaze.last_change();
    match &found {
        Some(g) => out.gaze_reused = g.reused,
        None => out.invalid_geometry = true,
    }
    Ok(found.map(|g| g.direction.into_inner()))
}

/// Whether the ray from `origin` along `direction` passes within `radius` of either eye (the left
/// eye is the origin of the frame) in front of the head.
fn passes_near(origin: &Point3<f64>, direction: &Vector3<f64>, right_eye: &Point3<f64>, radius: f64) -> bool {
    let d = direction.normalize();
    [Point3::origin(), *right_eye].iter().any(|eye| {
        let to_eye = eye - origin;
        let along = to_eye.dot(&d);
        along > 0.0 && (to_eye - d * along).norm() <= radius
    })
}
