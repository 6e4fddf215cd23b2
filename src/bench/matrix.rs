//! `nico-gaze bench pipeline`: the live loop over the replay stream, pre-decoded, for each
//! profile × configuration (the default, and one choice changed at a time), then the table, the
//! RSS traces and the machine's own jitter as a control.

use super::{bench_pipeline, jitter_control, pipeline_table, rss_traces};
use crate::calib::{CalibError, Calibration};
use crate::capture::{replay, CaptureError, FrameSource, StereoFrame};
use crate::infer::InferError;
use crate::pipeline::config::ConfigError;
use crate::pipeline::runner::RunError;
use crate::pipeline::{GazePipeline, ModelSet, PipelineConfig, Profile};
use std::path::{Path, PathBuf};

/// The inputs of `nico-gaze bench pipeline`.
#[derive(Debug, Clone)]
pub struct MatrixOptions {
    pub calib: PathBuf,
    pub replay: PathBuf,
    /// Pipeline settings every run starts from; each run then sets its own profile, workers and
    /// tracking.
    pub config: Option<PathBuf>,
    pub models: PathBuf,
    /// Frames per configuration (the replay loops).
    pub frames: u64,
    /// Only this profile (default: both).
    pub profile: Option<Profile>,
    /// Only the default configuration per profile.
    pub quick: bool,
    /// Deliver frames like a camera at this rate instead of as fast as the loop takes them.
    pub rate: Option<f64>,
}

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Calib(#[from] CalibError),
    #[error(transparent)]
    Capture(#[from] CaptureError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Infer(#[from] InferError),
    #[error("cannot start the pipeline's workers")]
    Workers(#[source] std::io::Error),
    #[error(transparent)]
    Run(#[from] RunError),
}

/// One configuration the matrix measures; each differs from the default in one choice.
struct Variant {
    workers: usize,
    tracking: bool,
    parallel_gaze: bool,
    background_scan: bool,
}

impl Variant {
    const DEFAULT: Self = Self {
        workers: 2,
        tracking: true,
        parallel_gaze: true,
        background_scan: true,
    };

    const ALL: [Self; 5] = [
        Self::DEFAULT,
        Self {
            parallel_gaze: false,
            ..Self::DEFAULT
        },
        Self {
            background_scan: false,
            ..Self::DEFAULT
        },
        Self {
            workers: 1,
            ..Self::DEFAULT
        },
        Self {
            tracking: false,
            ..Self::DEFAULT
        },
    ];

    fn label(pipeline: &GazePipeline) -> String {
        let config = pipeline.config();
        let tracking = match (config.tracking, config.scans_in_background()) {
            (false, _) => "detect every frame",
            (true, true) => "tracking, background scan",
            (true, false) => "tracking, inline scan",
        };
        let gaze = match (
            config.parallel_gaze && config.workers > 1,
            pipeline.gaze_threads(),
        ) {
            (false, _) => "gaze on 1 thread".to_owned(),
            (true, n) => format!("gaze threads probed → {n}"),
        };
        format!("{} worker(s), {tracking}, {gaze}", config.workers)
    }
}

/// Decodes a whole replay directory into memory, so benchmarks time the pipeline, not PNG/JPEG.
fn load_replay(dir: &Path) -> Result<Vec<StereoFrame>, CaptureError> {
    let config = replay::ReplayConfig {
        dir: dir.to_owned(),
        fps: None,
        looping: false,
    };
    let mut source = replay::ReplaySource::open(&config)?;
    let mut frames = Vec::new();
    loop {
        let mut frame = StereoFrame::for_source(&source);
        match source.next_pair(&mut frame) {
            Ok(()) => frames.push(frame),
            Err(CaptureError::EndOfStream) => break,
            Err(e) => return Err(e),
        }
    }
    Ok(frames)
}

/// Plain arithmetic per frame in the jitter control, ms.
const CONTROL_MS: f64 = 10.0;

/// Runs every configuration, calling `starting` with each one's label before it runs; returns the
/// report for the terminal.
pub fn bench_matrix(options: &MatrixOptions, starting: &mut dyn FnMut(&str)) -> Result<String, BenchError> {
    let calib = Calibration::load(&options.calib)?;
    let loaded = load_replay(&options.replay)?;
    let base = match &options.config {
        Some(path) => PipelineConfig::load(path)?,
        None => PipelineConfig::default(),
    };
    let profiles = options
        .profile
        .map_or(vec![Profile::Accurate, Profile::Light], |p| vec![p]);
    let variants: &[Variant] = if options.quick {
        &[Variant::DEFAULT]
    } else {
        &Variant::ALL
    };
    let mut runs = Vec::new();
    for profile in profiles {
        for variant in variants {
            let config = PipelineConfig {
                models_dir: options.models.clone(),
                profile,
                workers: variant.workers,
                tracking: variant.tracking,
                parallel_gaze: variant.parallel_gaze,
                background_scan: variant.background_scan,
                ..base.clone()
            };
            let set = ModelSet::load(&config)?;
            let mut pipeline = GazePipeline::new(config, calib.clone(), set).map_err(BenchError::Workers)?;
            let label = format!("{profile:?}, {}", Variant::label(&pipeline));
            starting(&label);
            runs.push(bench_pipeline(
                &label,
                &mut pipeline,
                loaded.clone(),
                options.frames,
                options.rate,
            )?);
        }
    }
    let (p50, p99, max) = jitter_control(CONTROL_MS, options.frames.min(1000), options.rate);
    Ok(format!(
        "{}{}\ncontrol (the machine's own jitter): {CONTROL_MS} ms of plain arithmetic per frame, paced alike: p50 {p50:.1} / p99 {p99:.1} / max {max:.1} ms\n",
        pipeline_table(&runs),
        rss_traces(&runs)
    ))
}
