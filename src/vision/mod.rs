//! Pre- and post-processing around the networks: crops warped from the raw camera image, BlazeFace
//! decoding, face-mesh landmarks, head pose, gaze normalisation. Fixed-capacity outputs throughout.

pub mod annotate;
pub mod binned;
pub mod blazeface;
pub mod crop;
pub mod detector;
pub mod epipolar_match;
pub mod face_mesh;
pub mod gaze;
pub mod gaze_reuse;
pub mod head_pose;
pub mod iris;
pub mod normalise;
pub mod retinaface;

use crate::image::RgbImage;
use crate::infer::InferError;
use crop::Roi;
use nalgebra::Point2;

/// Most faces one frame can report: the capacity every face list is built with.
pub const MAX_FACES: usize = 16;
/// Faces a detector reports by default (`max_faces` in the pipeline configuration sets it,
/// 1..=[`MAX_FACES`]); more are dropped, weakest first, and counted.
pub const DEFAULT_MAX_FACES: usize = 8;

/// An axis-aligned box in image pixels (pixel-centre coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundingBox {
    pub x_min: f32,
    pub y_min: f32,
    pub width: f32,
    pub height: f32,
}

impl BoundingBox {
    pub fn centre(&self) -> Point2<f32> {
        Point2::new(self.x_min + self.width / 2.0, self.y_min + self.height / 2.0)
    }

    pub fn area(&self) -> f32 {
        self.width.max(0.0) * self.height.max(0.0)
    }

    pub fn iou(&self, other: &BoundingBox) -> f32 {
        let x0 = self.x_min.max(other.x_min);
        let y0 = self.y_min.max(other.y_min);
        let x1 = (self.x_min + self.width).min(other.x_min + other.width);
        let y1 = (self.y_min + self.height).min(other.y_min + other.height);
        let inter = (x1 - x0).max(0.0) * (y1 - y0).max(0.0);
        let union = self.area() + other.area() - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
    }
}

/// A face detector the pipeline can swap: BlazeFace or RetinaFace.
pub trait FaceDetector {
    /// Faces inside `region` (the ROI the network's input covers), in frame pixels.
    fn detect(&mut self, image: &RgbImage, region: &Roi) -> Result<Faces, InferError>;
    /// The region that shows a whole frame to this detector.
    fn letterbox(&self, image: &RgbImage) -> Roi;
}

/// A detected face: box, the detector's six keypoints (eyes, nose, mouth, ears), score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Face {
    pub bbox: BoundingBox,
    /// MediaPipe order: eye on the image left, eye on the image right, nose tip, mouth centre,
    /// ear on the image left, ear on the image right. RetinaFace has no ears: its 4/5 repeat the
    /// eyes, and its mouth centre is the mean of the mouth corners.
    pub keypoints: [Point2<f32>; 6],
    pub score: f32,
}

/// One frame's faces, strongest first, up to a limit; the faces past it are counted, not kept,
/// so that a crowd is reported as such instead of silently losing people.
#[derive(Debug, Clone, PartialEq)]
pub struct Faces {
    kept: heapless::Vec<Face, MAX_FACES>,
    limit: usize,
    dropped: usize,
}

impl Default for Faces {
    fn default() -> Self {
        Self::with_limit(DEFAULT_MAX_FACES)
    }
}

impl Faces {
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty list that keeps at most `limit` faces (clamped to 1..=[`MAX_FACES`]).
    pub fn with_limit(limit: usize) -> Self {
        Self {
            kept: heapless::Vec::new(),
            limit: limit.clamp(1, MAX_FACES),
            dropped: 0,
        }
    }

    /// Keeps `face` if there is room, else counts it as dropped. Push strongest first.
    pub fn push(&mut self, face: Face) {
        if self.kept.len() < self.limit {
            let _ = self.kept.push(face);
        } else {
            self.dropped += 1;
        }
    }

    /// Empties the list, keeping its limit (buffers reused frame after frame).
    pub fn clear(&mut self) {
        self.kept.clear();
        self.dropped = 0;
    }

    /// Faces found beyond the limit.
    pub fn dropped(&self) -> usize {
        self.dropped
    }

    pub fn limit(&self) -> usize {
        self.limit
    }
}

impl std::ops::Deref for Faces {
    type Target = [Face];

    fn deref(&self) -> &[Face] {
        &self.kept
    }
}
