//! The front of a frame: the face in both views, by tracking from the last landmarks (the
//! background scan's people reviewed) or by detection, and the left view's face mesh. What it
//! hands on ([`Perceived`]) is all the rest of the frame ([`super::estimate`]) needs from the
//! views, so the two halves can work on consecutive frames at once
//! (`PipelineConfig::overlap_frames`).

use super::{
    config::{PipelineConfig, RightEye},
    outcome::FrameOutcome,
    perception::ViewPerception,
    scout::{review, Scan, Scout},
    stereo_faces::{match_faces, primary},
};
use crate::geometry::stereo::StereoRig;
use crate::image::RgbImage;
use crate::infer::InferError;
use crate::vision::{face_mesh::Landmarks, Face};
use nalgebra::Point2;
use std::time::Instant;

/// What a frame's perception found for the primary face.
#[derive(Debug, Clone)]
pub struct Perceived {
    /// The left view's face mesh: head pose, gaze crop and eye midpoint come from it.
    pub landmarks: Landmarks,
    /// The right view's eye midpoint from its own mesh; `None` when it is to be found by
    /// epipolar match (`match_due`).
    pub right_midpoint: Option<Point2<f64>>,
    /// The right eye's midpoint is the estimation's to find along the epipolar curve.
    pub match_due: bool,
    /// The lower face-presence of the two views' meshes.
    pub presence: f32,
}

pub struct Perceiver {
    config: PipelineConfig,
    rig: StereoRig,
    views: [ViewPerception; 2],
    /// The periodic full-frame scan, when it runs in the background.
    scout: Option<Scout>,
    frames_since_detection: u32,
    others: u8,
}

pub(crate) fn micros(since: Instant) -> u32 {
    since.elapsed().as_micros().min(u32::MAX as u128) as u32
}

impl Perceiver {
    pub fn new(
        config: PipelineConfig,
        rig: StereoRig,
        views: [ViewPerception; 2],
        scout: Option<Scout>,
    ) -> Self {
        Self {
            config,
            rig,
            views,
            scout,
            frames_since_detection: 0,
            others: 0,
        }
    }

    /// The primary face in both views, or `None` (tracking dropped) when there is none. Sets
    /// the perception's fields of `out` (scan, switch, detection, dropped and refused faces,
    /// other people, the detect and landmarks times).
    pub fn perceive(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        out: &mut FrameOutcome,
    ) -> Result<Option<Perceived>, InferError> {
        let scan = self.scout.as_mut().and_then(Scout::poll).transpose()?;
        out.scanned = scan.is_some();
        let tracked = match self.config.tracking {
            true => self.by_tracking(left, right, scan.as_ref(), out)?,
            false => None,
        };
        let found = match tracked {
            Some(found) => Some(found),
            None => self.by_detection(left, right, out)?,
        };
        out.others = self.others;
        match found {
            Some(right_midpoint) => {
                out.face = true;
                let [vl, vr] = &self.views;
                Ok(Some(Perceived {
                    landmarks: vl.landmarks.clone(),
                    match_due: right_midpoint.is_none(),
                    right_midpoint,
                    presence: vl.landmarks.presence.min(vr.landmarks.presence),
                }))
            }
            None => {
                out.implausible_face = self.views.iter().any(|v| v.landmarks.implausible.is_some());
                self.forget_face();
                Ok(None)
            }
        }
    }

    /// Stops tracking: the next frame detects.
    pub fn forget_face(&mut self) {
        for v in &mut self.views {
            v.tracking = None;
        }
    }

    /// The epipolar match found no trustworthy right eye: the frame after the next one
    /// perceived detects afresh.
    pub fn lose_right_view(&mut self) {
        self.views[1].tracking = None;
    }

    /// `Some(right midpoint)` when the face was tracked in both views: the right mesh's
    /// midpoint, or `None` inside for the epipolar match to find.
    fn by_tracking(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        scan: Option<&Scan>,
        out: &mut FrameOutcome,
    ) -> Result<Option<Option<Point2<f64>>>, InferError> {
        let _span = tracing::debug_span!("track").entered();
        if self.views.iter().any(|v| v.tracking.is_none()) {
            return Ok(None);
        }
        let due = self.config.redetect_every > 0 && self.frames_since_detection >= self.config.redetect_every;
        if due {
            match &mut self.scout {
                None => return Ok(None),
                // A busy scout is offered the next frame again.
                Some(scout) => {
                    if scout.offer(left, right, out.timestamp_us) {
                        self.frames_since_detection = 0;
                    }
                }
            }
        }
        let switch_to = scan.and_then(|scan| self.primary_elsewhere(scan));
        out.switched = switch_to.is_some();
        let start = Instant::now();
        let [vl, vr] = &mut self.views;
        let matching = switch_to.is_none() && self.config.right_eye == RightEye::EpipolarMatch;
        let (l, r) = match switch_to {
            Some((fl, fr)) => rayon::join(|| vl.start_tracking(left, &fl), || vr.start_tracking(right, &fr)),
            None if matching => (vl.track(left), Ok(true)),
            None => rayon::join(|| vl.track(left), || vr.track(right)),
        };
        let tracked = l? && r?;
        out.times.landmarks_us = micros(start);
        self.frames_since_detection += 1;
        // The match needs only the left landmarks, as the gaze does: it runs beside the gaze
        // stage, not here.
        Ok(tracked.then(|| (!matching).then(|| vr.landmarks.eye_midpoint())))
    }

    /// Counts the people a background scan found and returns the primary person's detections
    /// when that is no longer the face being tracked.
    fn primary_elsewhere(&mut self, scan: &Scan) -> Option<(Face, Face)> {
        let tracked = self.views[0].tracking?;
        let review = review(
            scan,
            &self.rig,
            &tracked,
            self.config.primary,
            self.config.max_epipolar_deg,
        );
        self.others = review.others;
        review.switch_to
    }

    /// `Some(right midpoint)` when the detector found the primary person in both views and
    /// both meshes took it.
    fn by_detection(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        out: &mut FrameOutcome,
    ) -> Result<Option<Option<Point2<f64>>>, InferError> {
        let _span = tracing::debug_span!("detect").entered();
        out.detected = true;
        self.frames_since_detection = 0;
        let start = Instant::now();
        let [vl, vr] = &mut self.views;
        let (l, r) = rayon::join(|| vl.detect(left).map(|_| ()), || vr.detect(right).map(|_| ()));
        l?;
        r?;
        out.times.detect_us = micros(start);
        let dropped = self
            .views
            .iter()
            .map(|v| v.detections.dropped())
            .max()
            .unwrap_or(0);
        out.faces_dropped = dropped.min(usize::from(u8::MAX)) as u8;
        let pairs = match_faces(
            &self.rig,
            &self.views[0].detections,
            &self.views[1].detections,
            self.config.max_epipolar_deg,
        );
        self.others = pairs.len().saturating_sub(1).min(u8::MAX as usize) as u8;
        let Some(best) = primary(&pairs, self.config.primary) else {
            return Ok(None);
        };
        let (face_l, face_r) = (
            self.views[0].detections[best.left],
            self.views[1].detections[best.right],
        );
        let start = Instant::now();
        let [vl, vr] = &mut self.views;
        let (l, r) = rayon::join(
            || vl.start_tracking(left, &face_l),
            || vr.start_tracking(right, &face_r),
        );
        out.times.landmarks_us = micros(start);
        let tracked = l? && r?;
        Ok(tracked.then(|| Some(vr.landmarks.eye_midpoint())))
    }
}
