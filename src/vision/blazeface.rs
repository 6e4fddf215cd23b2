//! MediaPipe BlazeFace: SSD anchors, box/keypoint decoding and weighted NMS, exactly as the
//! model's spec (`[decoder]`, from MediaPipe's calculator options) describes them.

use super::{
    crop::{fill_from_roi, PixelNormalisation, Roi},
    BoundingBox, Face, Faces,
};
use crate::image::RgbImage;
use crate::infer::{InferError, Network, Task};
use nalgebra::Point2;
use serde::Deserialize;

/// Most anchors any BlazeFace variant has (full range: 48×48).
pub const MAX_ANCHORS: usize = 2304;
/// Candidates above the score threshold kept for NMS, highest first.
const MAX_CANDIDATES: usize = 64;

/// The decoder options of the spec that decoding needs.
#[derive(Debug, Clone, Deserialize)]
pub struct SsdOptions {
    pub strides: Vec<u32>,
    pub aspect_ratios: Vec<f32>,
    pub interpolated_scale_aspect_ratio: f32,
    pub anchor_offset_x: f32,
    pub anchor_offset_y: f32,
    pub input_size_width: u32,
    pub input_size_height: u32,
    pub num_boxes: usize,
    pub num_coords: usize,
    pub x_scale: f32,
    pub y_scale: f32,
    pub w_scale: f32,
    pub h_scale: f32,
    pub score_clipping_thresh: f32,
    pub min_score_thresh: f32,
    pub nms_min_suppression_threshold: f32,
    pub fixed_anchor_size: bool,
}

/// Anchor centres (normalised to the input tensor) in MediaPipe's order: layer group, row,
/// column, anchor. With `fixed_anchor_size` only the centres matter.
/// Refuses options no anchor grid can be built from (a stride of 0 divided by zero), naming the
/// `[decoder]` field and its range.
fn check_options(o: &SsdOptions) -> Result<(), String> {
    for (name, size) in [
        ("input_size_width", o.input_size_width),
        ("input_size_height", o.input_size_height),
    ] {
        if !(1..=MAX_INPUT_SIZE).contains(&size) {
            return Err(format!(
                "[decoder] {name} must lie in 1..={MAX_INPUT_SIZE} px, got {size}"
            ));
        }
    }
    let max_stride = o.input_size_width.min(o.input_size_height);
    if o.strides.is_empty() || o.strides.iter().any(|s| !(1..=max_stride).contains(s)) {
        return Err(format!(
            "[decoder] strides must be non-empty, each in 1..={max_stride} (the input size), got {:?}",
            o.strides
        ));
    }
    Ok(())
}

/// Largest input side (px) a BlazeFace spec may declare.
const MAX_INPUT_SIZE: u32 = 4096;

pub fn anchors(o: &SsdOptions) -> Result<heapless::Vec<Point2<f32>, MAX_ANCHORS>, String> {
    check_options(o)?;
    let mut out = heapless::Vec::new();
    let mut layer = 0;
    while layer < o.strides.len() {
        let stride = o.strides[layer];
        let mut per_cell = 0;
        while layer < o.strides.len() && o.strides[layer] == stride {
            per_cell += o.aspect_ratios.len() + usize::from(o.interpolated_scale_aspect_ratio > 0.0);
            layer += 1;
        }
        let fh = o.input_size_height.div_ceil(stride);
        let fw = o.input_size_width.div_ceil(stride);
        for y in 0..fh {
            for x in 0..fw {
                let centre = Point2::new(
                    (x as f32 + o.anchor_offset_x) / fw as f32,
                    (y as f32 + o.anchor_offset_y) / fh as f32,
                );
                for _ in 0..per_cell {
                    out.push(centre)
                        .map_err(|_| format!("more than {MAX_ANCHORS} anchors"))?;
                }
            }
        }
    }
    Ok(out)
}

/// A BlazeFace network with its anchors, ready to detect faces in any square region of a frame.
pub struct BlazeFace {
    net: Network,
    options: SsdOptions,
    anchors: heapless::Vec<Point2<f32>, MAX_ANCHORS>,
    norm: PixelNormalisation,
    size: usize,
    /// Faces reported per call; more are counted in [`Faces::dropped`].
    max_faces: usize,
}

impl BlazeFace {
    pub fn new(net: Network) -> Result<Self, InferError> {
        let spec = net.spec();
        spec.expect_task(Task::FaceDetection)?;
        let options: SsdOptions = spec.decoder_as()?;
        if !options.fixed_anchor_size || options.num_coords < 16 {
            return Err(spec.error("only fixed-size anchors with box + 6 keypoints are supported"));
        }
        let anchors = anchors(&options).map_err(|m| spec.error(m))?;
        if anchors.len() != options.num_boxes
            || spec.outputs[0].len() != options.num_boxes * options.num_coords
        {
            return Err(spec.error(format!(
                "{} anchors for {} boxes",
                anchors.len(),
                options.num_boxes
            )));
        }
        let norm = PixelNormalisation::from_spec(&spec.input);
        let size = options.input_size_width as usize;
        Ok(Self {
            net,
            options,
            anchors,
            norm,
            size,
            max_faces: super::DEFAULT_MAX_FACES,
        })
    }

    /// Faces reported per call (clamped to 1..=[`super::MAX_FACES`]).
    pub fn set_max_faces(&mut self, n: usize) {
        self.max_faces = n.clamp(1, super::MAX_FACES);
    }

    /// Detects faces inside `region` (a square ROI of the frame; it may extend past the image,
    /// which reads as black like MediaPipe's letterbox). Results are in frame pixels.
    pub fn detect(&mut self, image: &RgbImage, region: &Roi) -> Result<Faces, InferError> {
        let mut raw = Candidates::new();
        self.detect_into(image, region, &mut raw)?;
        Ok(self.merge(&mut raw))
    }

    /// Faces anywhere in the frame, from one square tile per frame height ([`frame_tiles`]): a
    /// letterbox of a 16:9 frame spends 44 % of the 192 px input on black border and shrinks a
    /// face 1.2 m away to 12 px, below what the full-range model finds reliably; two tiles give
    /// it 21 px, for twice the detector's time. Calls `before_run` before each tile's run (the scout waits there for a gap between the
    /// loop's frames; [`crate::vision::detector::Detector::detect_frame`] passes nothing).
    pub fn detect_frame_between(
        &mut self,
        image: &RgbImage,
        before_run: &mut dyn FnMut(),
    ) -> Result<Faces, InferError> {
        let mut raw = Candidates::new();
        for region in frame_tiles(image) {
            before_run();
            self.detect_into(image, &region, &mut raw)?;
        }
        Ok(self.merge(&mut raw))
    }

    fn detect_into(
        &mut self,
        image: &RgbImage,
        region: &Roi,
        raw: &mut Candidates,
    ) -> Result<(), InferError> {
        // Up to 3×3 samples per tensor pixel: close to an area filter at a ninth of its cost.
        let supersample = ((region.width / self.size as f64).ceil() as u32).clamp(1, 3);
        fill_from_roi(
            image,
            region,
            self.size,
            self.size,
            supersample,
            &self.norm,
            self.net.input_mut(0),
        );
        self.net.run()?;
        self.decode(region, raw);
        Ok(())
    }

    /// The candidates of every region, strongest first, merged by weighted NMS.
    fn merge(&self, raw: &mut Candidates) -> Faces {
        raw.sort_unstable_by(|a, b| b.score.total_cmp(&a.score));
        weighted_nms(raw, self.options.nms_min_suppression_threshold, self.max_faces)
    }

    /// Adds the faces above the score threshold in the last run over `region` to `raw`, keeping
    /// the strongest [`MAX_CANDIDATES`] of all regions.
    fn decode(&self, region: &Roi, raw: &mut Candidates) {
        let o = &self.options;
        let (boxes, scores) = (self.net.output(0), self.net.output(1));
        for (i, logit) in scores.iter().enumerate().take(o.num_boxes) {
            let score = sigmoid(logit.clamp(-o.score_clipping_thresh, o.score_clipping_thresh));
            if score < o.min_score_thresh {
                continue;
            }
            let weakest = raw
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.score.total_cmp(&b.1.score))
                .map(|(k, f)| (k, f.score));
            let slot = match weakest {
                _ if !raw.is_full() => None,
                Some((k, weakest)) if weakest < score => Some(k),
                _ => continue,
            };
            let r = &boxes[i * o.num_coords..(i + 1) * o.num_coords];
            let a = self.anchors[i];
            let cx = r[0] / o.x_scale + a.x;
            let cy = r[1] / o.y_scale + a.y;
            let (w, h) = (r[2] / o.w_scale, r[3] / o.h_scale);
            let to_frame = |s: f32, t: f32| {
                let p = region.to_image(s as f64, t as f64);
                Point2::new(p.x as f32, p.y as f32)
            };
            let top_left = to_frame(cx - w / 2.0, cy - h / 2.0);
            let bottom_right = to_frame(cx + w / 2.0, cy + h / 2.0);
            let keypoints = std::array::from_fn(|k| {
                to_frame(r[4 + 2 * k] / o.x_scale + a.x, r[5 + 2 * k] / o.y_scale + a.y)
            });
            let face = Face {
                bbox: BoundingBox {
                    x_min: top_left.x.min(bottom_right.x),
                    y_min: top_left.y.min(bottom_right.y),
                    width: (bottom_right.x - top_left.x).abs(),
                    height: (bottom_right.y - top_left.y).abs(),
                },
                keypoints,
                score,
            };
            match slot {
                Some(k) => raw[k] = face,
                None => {
                    let _ = raw.push(face);
                }
            }
        }
    }
}

/// Faces above the score threshold before NMS, over every region of one frame.
type Candidates = heapless::Vec<Face, MAX_CANDIDATES>;

/// Most square tiles a frame is cut into; a wider frame is letterboxed instead.
const MAX_TILES: usize = 4;

/// Square tiles of the frame's short side covering its long side, evenly spaced and overlapping
/// (two for 16:9, overlapping by 160 px at 1280×720, more than a face at the robot's distances);
/// one letterbox for a frame within 4:3 of square or wider than [`MAX_TILES`] squares.
pub fn frame_tiles(image: &RgbImage) -> heapless::Vec<Roi, MAX_TILES> {
    let mut tiles = heapless::Vec::new();
    let (w, h) = (image.width() as f64, image.height() as f64);
    let (long, short) = (w.max(h), w.min(h));
    let n = (long / short).ceil() as usize;
    if long * 3.0 <= short * 4.0 || n > MAX_TILES || short < 1.0 {
        let _ = tiles.push(letterbox(image));
        return tiles;
    }
    for k in 0..n {
        let along = short / 2.0 + (long - short) * k as f64 / (n - 1) as f64 - 0.5;
        let across = short / 2.0 - 0.5;
        let centre = if w >= h {
            Point2::new(along, across)
        } else {
            Point2::new(across, along)
        };
        let _ = tiles.push(Roi {
            centre,
            width: short,
            height: short,
            rotation: 0.0,
        });
    }
    tiles
}

impl super::FaceDetector for BlazeFace {
    fn detect(&mut self, image: &RgbImage, region: &Roi) -> Result<Faces, InferError> {
        BlazeFace::detect(self, image, region)
    }

    fn letterbox(&self, image: &RgbImage) -> Roi {
        letterbox(image)
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// MediaPipe's weighted NMS: each kept face is the score-weighted mean of the candidates that
/// overlap the strongest remaining one; it keeps the strongest's score. `faces` sorted by score;
/// the first `max_faces` merged faces are kept, the rest counted.
pub fn weighted_nms(faces: &[Face], iou_threshold: f32, max_faces: usize) -> Faces {
    let mut used = [false; MAX_CANDIDATES];
    let mut out = Faces::with_limit(max_faces);
    for i in 0..faces.len().min(MAX_CANDIDATES) {
        if used[i] {
            continue;
        }
        let lead = faces[i];
        let mut total = 0.0;
        let mut bbox = [0.0f32; 4];
        let mut keypoints = [Point2::new(0.0f32, 0.0); 6];
        for (j, other) in faces.iter().enumerate().skip(i).take(MAX_CANDIDATES - i) {
            if used[j] || lead.bbox.iou(&other.bbox) <= iou_threshold {
                continue;
            }
            used[j] = true;
            let w = other.score;
            total += w;
            for (acc, v) in bbox.iter_mut().zip([
                other.bbox.x_min,
                other.bbox.y_min,
                other.bbox.width,
                other.bbox.height,
            ]) {
                *acc += w * v;
            }
            for (acc, k) in keypoints.iter_mut().zip(other.keypoints) {
                acc.x += w * k.x;
                acc.y += w * k.y;
            }
        }
        let merged = Face {
            bbox: BoundingBox {
                x_min: bbox[0] / total,
                y_min: bbox[1] / total,
                width: bbox[2] / total,
                height: bbox[3] / total,
            },
            keypoints: keypoints.map(|k| Point2::new(k.x / total, k.y / total)),
            score: lead.score,
        };
        out.push(merged);
    }
    out
}

/// The square region that letterboxes a whole frame (MediaPipe's keep-aspect, centred, zero border).
pub fn letterbox(image: &RgbImage) -> Roi {
    let side = image.width().max(image.height()) as f64;
    Roi {
        centre: Point2::new(
            image.width() as f64 / 2.0 - 0.5,
            image.height() as f64 / 2.0 - 0.5,
        ),
        width: side,
        height: side,
        rotation: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::infer::ModelSpec;
    use std::path::Path;

    #[test]
    fn a_wide_frame_is_cut_into_overlapping_squares_and_a_squarish_one_letterboxed() {
        let tiles = frame_tiles(&RgbImage::new(1280, 720));
        assert_eq!(tiles.len(), 2);
        assert_eq!((tiles[0].width, tiles[0].height), (720.0, 720.0));
        // Left edge at x = −0.5 (pixel centres are integers), right edge at 1279.5.
        assert_eq!(tiles[0].centre, Point2::new(359.5, 359.5));
        assert_eq!(tiles[1].centre, Point2::new(919.5, 359.5));
        let tall = frame_tiles(&RgbImage::new(480, 1280));
        assert_eq!(tall.len(), 3);
        assert_eq!(tall[2].centre, Point2::new(239.5, 1039.5));
        for squarish in [
            RgbImage::new(640, 480),
            RgbImage::new(720, 720),
            RgbImage::new(5000, 1000),
        ] {
            let tiles = frame_tiles(&squarish);
            assert_eq!(tiles.len(), 1);
            assert_eq!(tiles[0], letterbox(&squarish));
        }
    }

    fn options(model: &str) -> SsdOptions {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("models/{model}.toml"));
        ModelSpec::load(&path).unwrap().decoder_as().unwrap()
    }

    #[test]
    fn the_shipped_specs_give_their_anchor_counts() {
        for model in ["blazeface_short_128", "blazeface_full_192"] {
            let o = options(model);
            assert_eq!(anchors(&o).unwrap().len(), o.num_boxes, "{model}");
        }
    }

    /// Issue #14: `strides = [0]` divided by zero building the anchors; it is refused, naming the
    /// field and its range, as are empty strides, strides past the input and a zero input size.
    #[test]
    fn zero_or_oversized_strides_are_refused_naming_the_field() {
        for strides in [vec![0], vec![], vec![8, 0], vec![129]] {
            let mut o = options("blazeface_short_128");
            o.strides = strides.clone();
            let err = anchors(&o).unwrap_err();
            assert!(
                err.contains("strides") && err.contains("1..=128"),
                "{strides:?}: {err}"
            );
        }
        let mut o = options("blazeface_short_128");
        o.input_size_height = 0;
        let err = anchors(&o).unwrap_err();
        assert!(
            err.contains("input_size_height") && err.contains("1..=4096"),
            "{err}"
        );
    }
}
