//! One eye's perception: detect faces, or track the primary face from its last landmarks, and
//! fit the face mesh. Owns its networks so the two eyes can run on separate cores.

use crate::image::RgbImage;
use crate::infer::InferError;
use crate::vision::{
    crop::Roi,
    detector::Detector,
    face_mesh::{FaceMesh, Landmarks},
    Face, Faces,
};

pub struct ViewPerception {
    pub detector: Detector,
    pub mesh: FaceMesh,
    /// Where the primary face is expected this frame (from the last landmarks).
    pub tracking: Option<Roi>,
    pub landmarks: Landmarks,
    pub detections: Faces,
}

impl ViewPerception {
    pub fn new(detector: Detector, mesh: FaceMesh) -> Self {
        Self {
            detector,
            mesh,
            tracking: None,
            landmarks: Landmarks::default(),
            detections: Faces::new(),
        }
    }

    /// Runs the detector over the whole frame (letterboxed).
    pub fn detect(&mut self, image: &RgbImage) -> Result<&Faces, InferError> {
        self.detections = self.detector.detect_frame(image)?;
        Ok(&self.detections)
    }

    /// Fits the mesh on the tracking ROI. `false` when there is none or the face is lost.
    pub fn track(&mut self, image: &RgbImage) -> Result<bool, InferError> {
        let Some(roi) = self.tracking else {
            return Ok(false);
        };
        self.fit(image, &roi)
    }

    /// Fits the mesh on a detection and starts tracking it.
    pub fn start_tracking(&mut self, image: &RgbImage, face: &Face) -> Result<bool, InferError> {
        let roi = self.mesh.detection_roi(face);
        self.fit(image, &roi)
    }

    fn fit(&mut self, image: &RgbImage, roi: &Roi) -> Result<bool, InferError> {
        let present = self.mesh.landmarks(image, roi, &mut self.landmarks)?;
        self.tracking = present.then(|| self.landmarks.tracking_roi(self.mesh.roi_scale()));
        Ok(present)
    }
}
