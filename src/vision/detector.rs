//! The face detector a configuration names: BlazeFace or RetinaFace, chosen by the spec's
//! `[decoder] kind`. An enum rather than a trait object, so the loop holds it by value.

use super::{blazeface::BlazeFace, retinaface::RetinaFace, FaceDetector, Faces};
use crate::image::RgbImage;
use crate::infer::{InferError, Network};
use crate::vision::crop::Roi;

// BlazeFace keeps its anchors inline (18 KiB); a detector is built once and never moved per frame.
#[allow(clippy::large_enum_variant)]
pub enum Detector {
    BlazeFace(BlazeFace),
    RetinaFace(RetinaFace),
}

impl Detector {
    /// Wraps `net` in the decoder its spec names (`mediapipe_ssd` or `retinaface`).
    pub fn new(net: Network) -> Result<Self, InferError> {
        net.spec().expect_task(crate::infer::Task::FaceDetection)?;
        let kind = net
            .spec()
            .decoder
            .get("kind")
            .and_then(|k| k.as_str())
            .map(str::to_owned);
        match kind.as_deref() {
            Some("mediapipe_ssd") => Ok(Self::BlazeFace(BlazeFace::new(net)?)),
            Some("retinaface") => Ok(Self::RetinaFace(RetinaFace::new(net)?)),
            Some(other) => Err(net.spec().error(format!(
                "[decoder] kind \"{other}\" is not a detector decoder (mediapipe_ssd or retinaface)"
            ))),
            None => Err(net.spec().error("[decoder] has no kind")),
        }
    }

    /// Faces reported per call; more are counted in [`Faces::dropped`].
    pub fn set_max_faces(&mut self, n: usize) {
        match self {
            Self::BlazeFace(d) => d.set_max_faces(n),
            Self::RetinaFace(d) => d.set_max_faces(n),
        }
    }

    /// Faces anywhere in the frame (BlazeFace on square tiles, RetinaFace on its letterbox).
    pub fn detect_frame(&mut self, image: &RgbImage) -> Result<Faces, InferError> {
        self.detect_frame_between(image, &mut || {})
    }

    /// [`Self::detect_frame`], calling `before_run` before each network run over the frame.
    pub fn detect_frame_between(
        &mut self,
        image: &RgbImage,
        before_run: &mut dyn FnMut(),
    ) -> Result<Faces, InferError> {
        match self {
            Self::BlazeFace(d) => d.detect_frame_between(image, before_run),
            Self::RetinaFace(d) => {
                before_run();
                let region = d.letterbox(image);
                d.detect(image, &region)
            }
        }
    }
}

impl FaceDetector for Detector {
    fn detect(&mut self, image: &RgbImage, region: &Roi) -> Result<Faces, InferError> {
        match self {
            Self::BlazeFace(d) => FaceDetector::detect(d, image, region),
            Self::RetinaFace(d) => d.detect(image, region),
        }
    }

    fn letterbox(&self, image: &RgbImage) -> Roi {
        match self {
            Self::BlazeFace(d) => FaceDetector::letterbox(d, image),
            Self::RetinaFace(d) => d.letterbox(image),
        }
    }
}
