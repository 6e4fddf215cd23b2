//! Replay streams: N stereo frames of one person whose head drifts smoothly while the gaze jumps
//! between targets, written as `DIR/000000_l.png`, `DIR/000000_r.png`, … and `DIR/stream.json`
//! (frame rate, timestamps, per-frame truth). The demo and the benchmarks replay them.

use super::face::FacePhoto;
use super::image::load;
use super::output::{create_dir, read_json, write_json, OutputSettings};
use super::stage::{head_position, Person, Stage};
use super::truth::SceneTruth;
use super::SimError;
use crate::rng::SplitMix64;
use image::DynamicImage;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::path::Path;

pub const STREAM_SCHEMA: u32 = 1;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamSpec {
    pub frames: u32,
    pub fps: f64,
    /// Frames between target changes.
    pub dwell_frames: u32,
    pub glasses: bool,
}

impl Default for StreamSpec {
    fn default() -> Self {
        Self {
            frames: 40,
            fps: 10.0,
            dwell_frames: 8,
            glasses: false,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamFrame {
    pub index: u32,
    /// Nominal capture time from the first frame, seconds (index / fps).
    pub timestamp_s: f64,
    /// File names relative to the stream directory.
    pub left_image: String,
    pub right_image: String,
    pub truth: SceneTruth,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamManifest {
    pub schema: u32,
    pub fps: f64,
    pub image_size: [u32; 2],
    pub frames: Vec<StreamFrame>,
}

impl StreamManifest {
    /// Reads `DIR/stream.json`.
    pub fn load(dir: &Path) -> Result<Self, SimError> {
        let manifest: Self = read_json(&dir.join("stream.json"))?;
        if manifest.schema != STREAM_SCHEMA {
            return Err(SimError::Parse {
                path: dir.join("stream.json"),
                message: format!("schema {} (this build reads {STREAM_SCHEMA})", manifest.schema),
            });
        }
        Ok(manifest)
    }

    /// Decodes frame `index`'s (left, right) images.
    pub fn load_pair(&self, dir: &Path, index: usize) -> Result<(DynamicImage, DynamicImage), SimError> {
        let f = self
            .frames
            .get(index)
            .ok_or_else(|| SimError::Invalid(format!("frame {index} of {}", self.frames.len())))?;
        Ok((load(&dir.join(&f.left_image))?, load(&dir.join(&f.right_image))?))
    }
}

/// Head offset at time t (table axes, mm): slow incommensurate sways, ±60 mm sideways, ±40 mm
/// in depth, ±25 mm up and down.
fn sway(t: f64) -> Vector3<f64> {
    Vector3::new(
        60.0 * (TAU * 0.13 * t).sin(),
        40.0 * (TAU * 0.07 * t + 0.5).sin(),
        25.0 * (TAU * 0.21 * t + 1.0).sin(),
    )
}

/// Renders and writes the stream; returns its manifest (also written to `stream.json`).
pub fn write_stream(
    stage: &Stage,
    photo: &FacePhoto,
    spec: &StreamSpec,
    out: &OutputSettings,
    dir: &Path,
) -> Result<StreamManifest, SimError> {
    if spec.frames == 0 || spec.fps <= 0.0 || !spec.fps.is_finite() || spec.dwell_frames == 0 {
        return Err(SimError::Invalid(
            "a stream needs frames > 0, fps > 0 and dwell > 0".into(),
        ));
    }
    create_dir(dir)?;
    let mut rng = SplitMix64::new(out.seed);
    let targets = stage.calib.grid.target_count() as u64;
    let size = stage.image_size();
    let mut manifest = StreamManifest {
        schema: STREAM_SCHEMA,
        fps: spec.fps,
        image_size: [size.width, size.height],
        frames: Vec::with_capacity(spec.frames as usize),
    };
    let mut target = 1u8;
    for index in 0..spec.frames {
        if index % spec.dwell_frames == 0 {
            // A new target, never the same twice in a row.
            let next = 1 + (rng.next_u64() % (targets - 1)) as u8;
            target = if next >= target { next + 1 } else { next };
        }
        let t = index as f64 / spec.fps;
        let person = Person {
            photo,
            head: head_position(&stage.calib, &sway(t)),
            target,
            glasses: spec.glasses,
        };
        let (scene, truth) = stage.shot(&person)?;
        let images = stage.render_pair(&scene, out.supersampling);
        let (l, r) = out.pair_names(&format!("{index:06}"));
        out.write_pair(&images, index as u64, &dir.join(&l), &dir.join(&r))?;
        manifest.frames.push(StreamFrame {
            index,
            timestamp_s: t,
            left_image: l,
            right_image: r,
            truth,
        });
    }
    write_json(&dir.join("stream.json"), &manifest)?;
    Ok(manifest)
}
