//! `nico-gaze infer`: one image through detect → face mesh → head pose → gaze.

use super::pipeline_args::PipelineArgs;
use anyhow::{Context, Result};
use nico_gaze::calib::Calibration;
use nico_gaze::infer::{ModelSpec, Network};
use nico_gaze::pipeline::{single, ModelSet, Profile};
use nico_gaze::vision::{annotate, iris::IrisLandmarker};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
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
}

pub fn run(args: Args) -> Result<()> {
    let mut img = annotate::load(&args.image)?;
    let camera = match &args.calib {
        Some(path) => Calibration::load(path)?.rig.left,
        None => single::default_camera(img.width(), img.height()),
    };
    let config = args.pipeline.config(Profile::Accurate)?;
    let mut set = ModelSet::load(&config).context("a model is missing or does not match its spec")?;
    let mut iris = if args.no_iris {
        None
    } else {
        let spec = ModelSpec::load(&config.models_dir.join("iris_64.toml"))?;
        Some(IrisLandmarker::new(Network::load(spec)?)?)
    };
    let results = single::infer_image(&mut set, iris.as_mut(), &img, &camera)?;
    super::println(format_args!(
        "{}: {} face(s), {}×{} px",
        args.image.display(),
        results.len(),
        img.width(),
        img.height()
    ))?;
    for r in &results {
        super::println(r)?;
    }
    if let Some(out) = args.out {
        single::annotate(&mut img, &camera, &results);
        annotate::save_png(&img, &out)?;
        super::println(format_args!("wrote {}", out.display()))?;
    }
    Ok(())
}
