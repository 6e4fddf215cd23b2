//! Helpers for reading the OpenCV fixtures in tests/fixtures (written by scripts/fixtures/).
#![allow(dead_code)]

use nalgebra::{Matrix3, Point2, Point3, Vector3};
use serde_json::Value;

pub fn fixture(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("fixture {path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("fixture {path}: {e}"))
}

pub fn cases(v: &Value) -> &Vec<Value> {
    v["cases"].as_array().expect("fixture has a cases list")
}

pub fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

pub fn vec_f(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not a list: {v}"))
        .iter()
        .map(f)
        .collect()
}

pub fn v3(v: &Value) -> Vector3<f64> {
    Vector3::from_column_slice(&vec_f(v))
}

pub fn m3(v: &Value) -> Matrix3<f64> {
    let rows: Vec<Vec<f64>> = v.as_array().unwrap().iter().map(vec_f).collect();
    Matrix3::from_fn(|i, j| rows[i][j])
}

pub fn points3(v: &Value) -> Vec<Point3<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| Point3::from(v3(p)))
        .collect()
}

pub fn points2(v: &Value) -> Vec<Point2<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let c = vec_f(p);
            Point2::new(c[0], c[1])
        })
        .collect()
}

// ---- link fixtures ----

use nico_gaze::link::{
    encode_frame, Cell, GazeFlags, GazeRepr, HealthFlags, Message, StatusRepr, TablePoint, MAX_FRAME_LEN,
};

/// A gaze message with every field away from zero.
pub fn gaze(seq: u32) -> Message {
    Message::Gaze(GazeRepr {
        seq,
        timestamp_us: 1_234_567_890 + u64::from(seq) * 33_333,
        cell: Cell::new((seq % 21) as u8).unwrap(),
        hit: Some(TablePoint {
            x_mm: -120 + seq as i16,
            y_mm: 455,
        }),
        confidence: 200,
        flags: GazeFlags::FIXATION | GazeFlags::LOOKING_AT_ROBOT,
    })
}

pub fn status(seq: u32) -> Message {
    Message::Status(StatusRepr {
        seq,
        timestamp_us: 9_876_543_210 + u64::from(seq),
        fps_x100: 2997,
        latency_p99_us: 41_250,
        drops: seq * 3,
        health: HealthFlags::CAMERA_OK | HealthFlags::SERIAL_OK | HealthFlags::MODEL_OK,
    })
}

pub fn frame(msg: &Message) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(msg, &mut out).unwrap();
    out[..n].to_vec()
}

/// Deterministic Gaussian noise for synthetic corners (splitmix64 + Box–Muller), so tests need no
/// random-number crate and give the same numbers everywhere.
pub struct Noise(u64);

impl Noise {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn gaussian(&mut self, sigma: f64) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

// ---- pipeline fixtures: the bundled replay stream and a loaded pipeline ----

use nico_gaze::calib::Calibration;
use nico_gaze::capture::replay::{ReplayConfig, ReplaySource};
use nico_gaze::capture::{FrameSource, StereoFrame};
use nico_gaze::pipeline::{GazePipeline, ModelSet, PipelineConfig, Profile};
use std::path::PathBuf;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The first `n` pairs of the bundled replay stream (data/replay), decoded.
pub fn replay_frames(n: usize) -> Vec<StereoFrame> {
    let config = ReplayConfig {
        dir: repo().join("data/replay"),
        fps: None,
        looping: false,
    };
    let mut source = ReplaySource::open(&config).expect("data/replay is bundled");
    (0..n)
        .map(|_| {
            let mut f = StereoFrame::for_source(&source);
            source.next_pair(&mut f).expect("a bundled pair");
            f
        })
        .collect()
}

/// Per-frame truth of the bundled stream.
pub fn replay_truth() -> Value {
    serde_json::from_str(&std::fs::read_to_string(repo().join("data/replay/stream.json")).unwrap()).unwrap()
}

pub fn pipeline(profile: Profile) -> GazePipeline {
    pipeline_with(PipelineConfig {
        models_dir: repo().join("models"),
        profile,
        ..PipelineConfig::default()
    })
}

pub fn pipeline_with(config: PipelineConfig) -> GazePipeline {
    let calib = Calibration::load(&repo().join("calib/example-nico.toml")).unwrap();
    let models = ModelSet::load(&config).unwrap();
    GazePipeline::new(config, calib, models).unwrap()
}

// ---- sources that pose as a kind of camera ----

use nico_gaze::capture::memory::MemorySource;
use nico_gaze::capture::{CaptureError, SourceHealth};

/// Frames from memory, answering the loop's questions about the source as the kind of source it
/// stands for (a bare `MemorySource` is a live camera faster than the loop).
pub struct Posing {
    pub inner: MemorySource,
    pub live: bool,
    pub never_waits: bool,
    pub pair_ready: bool,
}

impl Posing {
    /// An unpaced replay: virtual timestamps, the next pair always there.
    pub fn unpaced(inner: MemorySource) -> Self {
        Self {
            inner,
            live: false,
            never_waits: true,
            pair_ready: true,
        }
    }

    /// A camera slower than the loop: live, and no pair waiting whenever the loop looks.
    pub fn slow_camera(inner: MemorySource) -> Self {
        Self {
            inner,
            live: true,
            never_waits: false,
            pair_ready: false,
        }
    }

    /// A live source that always has its next pair (the bench's unpaced camera): read ahead.
    pub fn always_ready(inner: MemorySource) -> Self {
        Self {
            inner,
            live: true,
            never_waits: true,
            pair_ready: true,
        }
    }
}

impl FrameSource for Posing {
    fn next_pair(&mut self, out: &mut StereoFrame) -> Result<(), CaptureError> {
        self.inner.next_pair(out)
    }
    fn health(&self) -> SourceHealth {
        self.inner.health()
    }
    fn dimensions(&self) -> (u32, u32) {
        self.inner.dimensions()
    }
    fn is_live(&self) -> bool {
        self.live
    }
    fn never_waits(&self) -> bool {
        self.never_waits
    }
    fn pair_ready(&self) -> bool {
        self.pair_ready
    }
}
