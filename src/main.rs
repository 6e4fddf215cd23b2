//! The `nico-gaze` command line: a thin layer over the library.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use nico_gaze::calib::{Calibration, Summary};
use nico_gaze::pipeline::{runner, GazePipeline, ModelSet, PipelineConfig, Profile};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Counts allocations so `bench` can report them; negligible cost otherwise.
#[global_allocator]
static ALLOCATOR: nico_gaze::alloc_count::CountingAllocator = nico_gaze::alloc_count::CountingAllocator;

#[derive(Parser)]
#[command(
    name = "nico-gaze",
    version,
    about = "Where on the shared table a person is looking, for the NICO robot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum LogFormat {
    Text,
    Json,
}

#[derive(Subcommand)]
enum Command {
    /// The live loop: stereo frames → gaze → table cell → sink.
    Run {
        #[arg(long, default_value = "calib/example-nico.toml")]
        calib: PathBuf,
        /// `replay:DIR[@FPS][:loop]` or `v4l:/dev/videoL,/dev/videoR[@WxH:FPS:mjpeg|yuyv]`.
        #[arg(long, default_value = "replay:data/replay")]
        source: String,
        /// `stdout`, `pty`, or `serial:/dev/ttyACM0[@115200]`.
        #[arg(long, default_value = "stdout")]
        sink: String,
        #[command(flatten)]
        pipeline: PipelineArgs,
        /// Stop after this many frames.
        #[arg(long)]
        max_frames: Option<u64>,
        /// Detect faces in every frame instead of tracking them from the last landmarks.
        #[arg(long)]
        no_tracking: bool,
        #[arg(long, value_enum, default_value_t = LogFormat::Text)]
        log_format: LogFormat,
        /// A per-person gaze correction (TOML from `nico-gaze report --save-user-calib`).
        #[arg(long)]
        user_calib: Option<PathBuf>,
    },
    /// One image: detect → face mesh → head pose → gaze; prints each face, optionally draws them.
    Infer {
        image: PathBuf,
        /// Use this calibration's left camera (default: fx = fy = width, principal point at the centre).
        #[arg(long)]
        calib: Option<PathBuf>,
        /// Write the image annotated with boxes, landmarks and gaze arrows here (PNG).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Skip the iris landmarks (models/iris_64).
        #[arg(long)]
        no_iris: bool,
        #[command(flatten)]
        pipeline: PipelineArgs,
    },
    /// Decode and print the gaze stream arriving on a serial port (the motor controller's view).
    Listen {
        /// Serial device or pty slave path, e.g. /dev/ttyUSB0.
        port: String,
        #[arg(long, default_value_t = 115_200)]
        baud: u32,
    },
    /// Benchmarks (see docs/PERFORMANCE.md).
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
    /// Inspect calibration files.
    Calib {
        #[command(subcommand)]
        command: CalibCommand,
    },
    /// Geometry demo: a synthetic head looks at every target through the calibration; prints the hit cells.
    Demo {
        #[arg(long, default_value = "calib/example-nico.toml")]
        calib: PathBuf,
        /// Horizontal gaze error added to every ray, degrees.
        #[arg(long, default_value_t = 0.0)]
        gaze_error_deg: f64,
    },
    /// Calibrate the rig and the table plane from images (see docs/CALIBRATION.md).
    Calibrate {
        #[command(subcommand)]
        command: CalibrateTop,
    },
    /// Evaluate gaze methods on a stereo dataset with the paper's metrics (docs/EVALUATION.md).
    Eval(nico_gaze::eval::cli::EvalArgs),
    /// Tables per subset, figures, temporal aggregation and user calibration from a results.json.
    Report(nico_gaze::eval::cli::ReportArgs),
    /// Expected hit rate per table cell for a gaze error model; smallest cell size for a hit rate.
    Advise(nico_gaze::eval::cli::AdviseArgs),
    /// Scene simulator: render stereo datasets, calibration sets and replay streams with exact truth.
    Sim {
        #[command(subcommand)]
        command: nico_gaze::sim::cli::SimCommand,
    },
}

#[derive(Subcommand)]
enum CalibrateTop {
    #[command(flatten)]
    Rig(nico_gaze::calib::cli::CalibrateCommand),
    /// Record fixations on known cells and fit the person's gaze correction (for `run --user-calib`).
    User(nico_gaze::eval::user_session::UserArgs),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// The live loop over the replay stream, pre-decoded: both profiles, 1 and 2 workers, tracking on/off.
    Pipeline {
        #[arg(long, default_value = "calib/example-nico.toml")]
        calib: PathBuf,
        #[arg(long, default_value = "data/replay")]
        replay: PathBuf,
        /// Pipeline settings (TOML) every run starts from; each run then sets its own profile,
        /// workers and tracking.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value = "models")]
        models: PathBuf,
        /// Frames per configuration (the replay loops); 100000 checks that RSS stays flat.
        #[arg(long, default_value_t = 200)]
        frames: u64,
        /// Only this profile (default: both).
        #[arg(long, value_enum)]
        profile: Option<Profile>,
        /// Only the default configuration (2 workers, tracking) per profile.
        #[arg(long)]
        quick: bool,
        /// Deliver frames like a camera at this rate (latest-frame-wins, stamped at their tick)
        /// instead of as fast as the loop takes them.
        #[arg(long)]
        rate: Option<f64>,
    },
    /// Time every network in tract (compare: scripts/models/bench_onnxruntime.py).
    Models {
        #[arg(long, default_value = "models")]
        models: PathBuf,
        /// Only models whose name contains this.
        #[arg(long, default_value = "")]
        filter: String,
        #[arg(long, default_value_t = 50)]
        runs: usize,
        /// Thread counts to time each model with (tract's `multithread-mm`), e.g. `1,2`.
        #[arg(long, value_delimiter = ',', default_value = "1")]
        threads: Vec<usize>,
    },
}

/// The pipeline settings shared by `run` and `infer`: a settings file, then the flags given.
#[derive(clap::Args)]
struct PipelineArgs {
    /// Pipeline settings (TOML, fields of `PipelineConfig`; missing fields keep their defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// `light` (the default of `run`) meets the 100 ms freshness bound on a 2-core board;
    /// `accurate` (the default of `infer`) is slower (docs/PERFORMANCE.md). Overrides --config.
    #[arg(long, value_enum)]
    profile: Option<Profile>,
    /// Directory of model specs and ONNX files.
    #[arg(long)]
    models: Option<PathBuf>,
    /// Face detector spec name, e.g. `retinaface_mnet025_640x360` (default: BlazeFace full-range).
    #[arg(long)]
    detector: Option<String>,
}

impl PipelineArgs {
    /// The settings file, or the defaults with `default_profile`; then the flags given.
    fn config(&self, default_profile: Profile) -> Result<PipelineConfig> {
        let mut config = match &self.config {
            Some(path) => PipelineConfig::load(path)?,
            None => PipelineConfig {
                profile: default_profile,
                ..PipelineConfig::default()
            },
        };
        if let Some(profile) = self.profile {
            config.profile = profile;
        }
        if let Some(models) = &self.models {
            config.models_dir = models.clone();
        }
        if let Some(detector) = &self.detector {
            config.detector = detector.clone();
        }
        Ok(config)
    }
}

#[derive(Subcommand)]
enum CalibCommand {
    /// Print a readable summary: models, fields of view, baseline, table distance and tilt.
    Show { file: PathBuf },
}

/// One configuration `bench pipeline` measures; each differs from the default in one choice.
struct BenchVariant {
    workers: usize,
    tracking: bool,
    parallel_gaze: bool,
    background_scan: bool,
}

impl BenchVariant {
    const DEFAULT: Self = Self {
        workers: 2,
        tracking: true,
        parallel_gaze: true,
        background_scan: true,
    };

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
fn load_replay(dir: &std::path::Path) -> Result<Vec<nico_gaze::capture::StereoFrame>> {
    use nico_gaze::capture::{replay, FrameSource, StereoFrame};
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
            Err(nico_gaze::capture::CaptureError::EndOfStream) => break,
            Err(e) => return Err(e.into()),
        }
    }
    Ok(frames)
}

fn init_logging(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Text => builder.init(),
        LogFormat::Json => builder.json().init(),
    }
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            calib,
            source,
            sink,
            pipeline,
            max_frames,
            no_tracking,
            log_format,
            user_calib,
        } => {
            init_logging(log_format);
            let calib = Calibration::load(&calib).context("refusing to start without a valid calibration")?;
            let mut config = pipeline.config(Profile::Light)?;
            config.tracking &= !no_tracking;
            let models = ModelSet::load(&config)
                .context("refusing to start: a model is missing or does not match its spec")?;
            let mut pipeline = GazePipeline::new(config, calib, models)?;
            if let Some(path) = user_calib {
                let user = nico_gaze::calib::UserCalibration::load(&path)?;
                tracing::info!(participant = %user.participant, "applying a user calibration");
                pipeline.set_user_calibration(Some(user));
            }
            let spec = nico_gaze::capture::spec::parse_source(&source)?;
            // Live sources go through a capture thread that keeps only the newest pair
            // (latest-frame-wins); an unpaced replay feeds every frame in turn.
            let mut source: Box<dyn nico_gaze::capture::FrameSource + Send> = if spec.is_live() {
                Box::new(nico_gaze::capture::latest::LatestFrame::spawn(spec.open()?)?)
            } else {
                spec.open()?
            };
            let mut sink = nico_gaze::link::spec::parse_sink(&sink)?.open()?;
            let stop = Arc::new(AtomicBool::new(false));
            for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
                signal_hook::flag::register(signal, Arc::clone(&stop))?;
            }
            tracing::info!(gaze = pipeline.gaze_model(), "running");
            let options = runner::RunOptions {
                max_frames,
                ..runner::RunOptions::default()
            };
            let mut stats = runner::run(&mut pipeline, source.as_mut(), sink.as_mut(), &stop, options)?;
            eprintln!("final: {}", stats.line());
        }
        Command::Bench {
            command:
                BenchCommand::Pipeline {
                    calib,
                    replay,
                    config,
                    models,
                    frames,
                    profile,
                    quick,
                    rate,
                },
        } => {
            let calib = Calibration::load(&calib)?;
            let loaded = load_replay(&replay)?;
            let base = match config {
                Some(path) => PipelineConfig::load(&path)?,
                None => PipelineConfig::default(),
            };
            let profiles = profile.map_or(vec![Profile::Accurate, Profile::Light], |p| vec![p]);
            let variants: &[BenchVariant] = if quick {
                &[BenchVariant::DEFAULT]
            } else {
                &[
                    BenchVariant::DEFAULT,
                    BenchVariant {
                        parallel_gaze: false,
                        ..BenchVariant::DEFAULT
                    },
                    BenchVariant {
                        background_scan: false,
                        ..BenchVariant::DEFAULT
                    },
                    BenchVariant {
                        workers: 1,
                        ..BenchVariant::DEFAULT
                    },
                    BenchVariant {
                        tracking: false,
                        ..BenchVariant::DEFAULT
                    },
                ]
            };
            let mut runs = Vec::new();
            for profile in profiles {
                for variant in variants {
                    let config = PipelineConfig {
                        models_dir: models.clone(),
                        profile,
                        workers: variant.workers,
                        tracking: variant.tracking,
                        parallel_gaze: variant.parallel_gaze,
                        background_scan: variant.background_scan,
                        ..base.clone()
                    };
                    let set = ModelSet::load(&config)?;
                    let mut pipeline = GazePipeline::new(config, calib.clone(), set)?;
                    let label = format!("{profile:?}, {}", BenchVariant::label(&pipeline));
                    eprintln!("bench: {label}");
                    runs.push(nico_gaze::bench::bench_pipeline(
                        &label,
                        &mut pipeline,
                        loaded.clone(),
                        frames,
                        rate,
                    )?);
                }
            }
            print!("{}", nico_gaze::bench::pipeline_table(&runs));
            print!("{}", nico_gaze::bench::rss_traces(&runs));
            let control_ms = 10.0;
            let (p50, p99, max) = nico_gaze::bench::jitter_control(control_ms, frames.min(1000), rate);
            println!(
                "\ncontrol (the machine's own jitter): {control_ms} ms of plain arithmetic per frame, paced alike: p50 {p50:.1} / p99 {p99:.1} / max {max:.1} ms"
            );
        }
        Command::Bench {
            command:
                BenchCommand::Models {
                    models,
                    filter,
                    runs,
                    threads,
                },
        } => {
            let timings = nico_gaze::bench::bench_models(&models, &filter, 5, runs, &threads)?;
            print!("{}", nico_gaze::bench::table(&timings));
        }
        Command::Calib {
            command: CalibCommand::Show { file },
        } => {
            let calib = Calibration::load(&file)?;
            if !calib.description.is_empty() {
                println!("{}", calib.description);
            }
            println!("{}", Summary::of(&calib));
        }
        Command::Infer {
            image,
            calib,
            out,
            no_iris,
            pipeline,
        } => {
            use nico_gaze::pipeline::single;
            let mut img = nico_gaze::vision::annotate::load(&image)?;
            let camera = match calib {
                Some(path) => Calibration::load(&path)?.rig.left,
                None => single::default_camera(img.width(), img.height()),
            };
            let config = pipeline.config(Profile::Accurate)?;
            let mut set = ModelSet::load(&config).context("a model is missing or does not match its spec")?;
            let mut iris = if no_iris {
                None
            } else {
                let spec = nico_gaze::infer::ModelSpec::load(&config.models_dir.join("iris_64.toml"))?;
                Some(nico_gaze::vision::iris::IrisLandmarker::new(
                    nico_gaze::infer::Network::load(spec)?,
                )?)
            };
            let results = single::infer_image(&mut set, iris.as_mut(), &img, &camera)?;
            println!(
                "{}: {} face(s), {}×{} px",
                image.display(),
                results.len(),
                img.width(),
                img.height()
            );
            for r in &results {
                println!("{r}");
            }
            if let Some(out) = out {
                single::annotate(&mut img, &camera, &results);
                nico_gaze::vision::annotate::save_png(&img, &out)?;
                println!("wrote {}", out.display());
            }
        }
        Command::Listen { port, baud } => {
            // Runs until the port goes away or the process is interrupted.
            let stop = std::sync::atomic::AtomicBool::new(false);
            let stats = nico_gaze::link::listen(&port, baud, &mut std::io::stdout().lock(), &stop)?;
            eprintln!("{} messages, {} bad frames", stats.messages, stats.errors);
        }
        Command::Demo {
            calib,
            gaze_error_deg,
        } => {
            let calib = Calibration::load(&calib)?;
            let head = nico_gaze::calib::default_head(&calib);
            println!(
                "head at ({:.0}, {:.0}, {:.0}) mm in the left camera frame",
                head.x, head.y, head.z
            );
            let rows = nico_gaze::demo::run(&calib, &head, gaze_error_deg)
                .context("the demo head is not visible to both cameras")?;
            let hits = rows.iter().filter(|r| r.cell == Some(r.target)).count();
            for row in &rows {
                println!("{row}");
            }
            println!("{hits}/{} targets hit", rows.len());
        }
        Command::Calibrate {
            command: CalibrateTop::Rig(command),
        } => nico_gaze::calib::cli::run(&command, &mut std::io::stdout().lock())?,
        Command::Calibrate {
            command: CalibrateTop::User(args),
        } => {
            let session = nico_gaze::eval::user_session::record(&args)?;
            print!("{}", session.summary(&args.out));
        }
        Command::Sim { command } => println!("{}", nico_gaze::sim::cli::run(&command)?),
        Command::Eval(args) => print!("{}", nico_gaze::eval::cli::run_eval(&args)?),
        Command::Report(args) => print!("{}", nico_gaze::eval::cli::run_report(&args)?),
        Command::Advise(args) => print!("{}", nico_gaze::eval::cli::run_advise(&args)?),
    }
    Ok(())
}
