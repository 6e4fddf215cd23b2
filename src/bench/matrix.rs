//! `nico-gaze bench pipeline`: the live loop over the replay stream, pre-decoded, for each
//! profile × configuration (the default, and one choice changed at a time) × camera rate, then
//! the table, the latency-at-rate curve, the RSS traces and the machine's own jitter as a control.

use super::{bench_pipeline, jitter_control, pipeline_table, rss_traces, PipelineBench};
use crate::calib::{CalibError, Calibration};
use crate::capture::{replay, CaptureError, FrameSource, Recovery, StereoFrame};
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
    /// Only the default configuration per profile, and it with gaze reuse off.
    pub quick: bool,
    /// Deliver frames like a camera at each of these rates, one run per rate (a latency-at-rate
    /// curve); empty: as fast as the loop takes them.
    pub rates: Vec<f64>,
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
    gaze_reuse: bool,
}

impl Variant {
    const DEFAULT: Self = Self {
        workers: 2,
        tracking: true,
        parallel_gaze: true,
        background_scan: true,
        gaze_reuse: true,
    };

    /// The default with gaze reuse off: `--quick` runs it too, for the on/off ratio in one run.
    const NO_REUSE: Self = Self {
        gaze_reuse: false,
        ..Self::DEFAULT
    };

    const ALL: [Self; 6] = [
        Self::DEFAULT,
        Self::NO_REUSE,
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
        let reuse = if config.gaze_reuse {
            "gaze reuse"
        } else {
            "no gaze reuse"
        };
        let overlap = if pipeline.overlaps_frames() {
            "frames overlapped, "
        } else {
            ""
        };
        format!(
            "{} worker(s), {tracking}, {gaze}, {overlap}{reuse}",
            config.workers
        )
    }
}

/// A replay directory decoded into memory, and how many of its pairs were damaged.
struct LoadedReplay {
    frames: Vec<StereoFrame>,
    skipped: u64,
}

/// Decodes a whole replay directory into memory, so benchmarks time the pipeline, not PNG/JPEG.
/// A damaged pair is skipped and counted, as the live loop does; only a folder with no pair that
/// decodes is an error.
fn load_replay(dir: &Path) -> Result<LoadedReplay, CaptureError> {
    let config = replay::ReplayConfig {
        dir: dir.to_owned(),
        fps: None,
        looping: false,
    };
    let mut source = replay::ReplaySource::open(&config)?;
    let mut loaded = LoadedReplay {
        frames: Vec::new(),
        skipped: 0,
    };
    loop {
        let mut frame = StereoFrame::for_source(&source);
        match source.next_pair(&mut frame) {
            Ok(()) => loaded.frames.push(frame),
            Err(CaptureError::EndOfStream) => break,
            Err(e) if e.recovery() == Recovery::Skip => {
                tracing::warn!(error = %crate::error_chain::Chain(&e), "damaged replay pair skipped");
                loaded.skipped += 1;
            }
            Err(e) => return Err(e),
        }
    }
    if loaded.frames.is_empty() {
        return Err(CaptureError::Unreadable {
            dir: dir.to_owned(),
            pairs: source.pairs().len(),
        });
    }
    Ok(loaded)
}

/// Plain arithmetic per frame in the jitter control, ms.
const CONTROL_MS: f64 = 10.0;

/// One run of the matrix: which profile, configuration and camera rate, and what it measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MatrixRun {
    pub profile: String,
    pub configuration: String,
    /// The gaze network's file stem (which precision, when comparing with the peer).
    pub gaze_model: String,
    /// The camera's rate it was paced at; `None`: as fast as the loop takes frames.
    pub rate_hz: Option<f64>,
    #[serde(flatten)]
    pub bench: PipelineBench,
}

/// The jitter control at one camera rate (`None`: back to back), ms.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct JitterControl {
    pub rate_hz: Option<f64>,
    pub work_ms: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

/// Everything `bench pipeline` measured: [`MatrixReport::text`] for the terminal, the struct
/// itself (`--json`) for scripts that compare it with the Python peer.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MatrixReport {
    pub replay_pairs: usize,
    pub damaged_pairs_skipped: u64,
    pub runs: Vec<MatrixRun>,
    pub controls: Vec<JitterControl>,
}

/// The rates one matrix runs at: each given one, or once unpaced.
fn paced_at(rates: &[f64]) -> Vec<Option<f64>> {
    if rates.is_empty() {
        vec![None]
    } else {
        rates.iter().copied().map(Some).collect()
    }
}

fn rate_label(rate_hz: Option<f64>) -> String {
    rate_hz.map_or_else(|| "unpaced".to_owned(), |hz| format!("{hz} Hz"))
}

impl MatrixReport {
    /// The run table, the latency-at-rate curve (when paced), the RSS traces and the controls.
    pub fn text(&self) -> String {
        let benches: Vec<PipelineBench> = self.runs.iter().map(|r| r.bench.clone()).collect();
        let mut s = format!(
            "replay: {} pairs decoded, {} damaged pairs skipped\n{}",
            self.replay_pairs,
            self.damaged_pairs_skipped,
            pipeline_table(&benches)
        );
        if self.runs.iter().any(|r| r.rate_hz.is_some()) {
            s += &format!("\n{}", self.curve_table());
        }
        s += &rss_traces(&benches);
        for c in &self.controls {
            s += &format!(
                "\ncontrol (the machine's own jitter): {} ms of plain arithmetic per frame, paced alike ({}): p50 {:.1} / p99 {:.1} / max {:.1} ms",
                c.work_ms,
                rate_label(c.rate_hz),
                c.p50_ms,
                c.p99_ms,
                c.max_ms
            );
        }
        s + "\n"
    }

    /// Latency at the camera's rate: one row per paced run, next to the control at that rate.
    fn curve_table(&self) -> String {
        let mut s = String::from(
            "| profile | configuration | camera Hz | delivered fps | latency p50 / p99 ms | control p99 ms |\n|---|---|---|---|---|---|\n",
        );
        for r in self.runs.iter().filter(|r| r.rate_hz.is_some()) {
            let control = self.controls.iter().find(|c| c.rate_hz == r.rate_hz);
            s += &format!(
                "| {} | {} | {} | {:.1} | {:.1} / {:.1} | {} |\n",
                r.profile,
                r.configuration,
                rate_label(r.rate_hz),
                r.bench.fps,
                r.bench.latency_p50_ms,
                r.bench.latency_p99_ms,
                control.map_or_else(|| "—".to_owned(), |c| format!("{:.1}", c.p99_ms))
            );
        }
        s
    }
}

/// Runs every configuration at every rate (a configuration's networks load once for all its
/// rates), calling `starting` with each run's label before it runs.
pub fn bench_matrix(
    options: &MatrixOptions,
    starting: &mut dyn FnMut(&str),
) -> Result<MatrixReport, BenchError> {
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
        &[Variant::DEFAULT, Variant::NO_REUSE]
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
                gaze_reuse: variant.gaze_reuse && base.gaze_reuse,
                ..base.clone()
            };
            let gaze_model = match profile {
                Profile::Accurate => config.accurate_gaze.clone(),
                Profile::Light => config.light_gaze.clone(),
            };
            let set = ModelSet::load(&config)?;
            let mut pipeline = GazePipeline::new(config, calib.clone(), set).map_err(BenchError::Workers)?;
            let configuration = Variant::label(&pipeline);
            for rate_hz in paced_at(&options.rates) {
                let label = match rate_hz {
                    Some(hz) => format!("{profile:?}, {configuration}, paced at {hz} Hz"),
                    None => format!("{profile:?}, {configuration}"),
                };
                starting(&label);
                let bench = bench_pipeline(
                    &label,
                    &mut pipeline,
                    loaded.frames.clone(),
                    options.frames,
                    rate_hz,
                )?;
                runs.push(MatrixRun {
                    profile: profile.to_string(),
                    configuration: configuration.clone(),
                    gaze_model: gaze_model.clone(),
                    rate_hz,
                    bench,
                });
            }
        }
    }
    let controls = paced_at(&options.rates)
        .into_iter()
        .map(|rate_hz| {
            let (p50_ms, p99_ms, max_ms) = jitter_control(CONTROL_MS, options.frames.min(1000), rate_hz);
            JitterControl {
                rate_hz,
                work_ms: CONTROL_MS,
                p50_ms,
                p99_ms,
                max_ms,
            }
        })
        .collect();
    Ok(MatrixReport {
        replay_pairs: loaded.frames.len(),
        damaged_pairs_skipped: loaded.skipped,
        runs,
        controls,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue #14: one corrupt pair aborted `bench pipeline --replay`.
    #[test]
    fn damaged_pairs_are_skipped_and_counted() {
        let dir = std::env::temp_dir().join(format!("nico-gaze-bench-replay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let recorded = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/replay");
        for (name, from) in [("1", "000000"), ("3", "000001")] {
            for eye in ["l", "r"] {
                std::fs::copy(
                    recorded.join(format!("{from}_{eye}.jpg")),
                    dir.join(format!("{name}_{eye}.jpg")),
                )
                .unwrap();
            }
        }
        // the first pair is text, a later one has an empty left file
        std::fs::write(dir.join("0_l.jpg"), "not an image").unwrap();
        std::fs::write(dir.join("0_r.jpg"), "not an image").unwrap();
        std::fs::write(dir.join("2_l.jpg"), "").unwrap();
        std::fs::copy(recorded.join("000002_r.jpg"), dir.join("2_r.jpg")).unwrap();
        let loaded = load_replay(&dir).unwrap();
        assert_eq!((loaded.frames.len(), loaded.skipped), (2, 2));
        for name in ["1", "3"] {
            std::fs::write(dir.join(format!("{name}_l.jpg")), "").unwrap();
        }
        let e = load_replay(&dir).err().unwrap();
        assert!(matches!(e, CaptureError::Unreadable { pairs: 4, .. }), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
