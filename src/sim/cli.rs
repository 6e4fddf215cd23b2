//! `nico-gaze sim …`: argument parsing for the writers; `main.rs` only forwards to [`run`].

use super::calibset::{write_calib_set, CalibSetSpec};
use super::dataset::{write_dataset, DatasetSpec};
use super::face::FacePhoto;
use super::image::{FileFormat, PixelFormat};
use super::output::OutputSettings;
use super::photometric::Photometric;
use super::scene::Supersampling;
use super::stage::{Form, Stage};
use super::stream::{write_stream, StreamSpec};
use super::SimError;
use crate::calib::Calibration;
use crate::geometry::{table::GridLayout, ImageSize};
use clap::{Args, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Stereo gaze dataset in the paper's layout: DIR/<participant>/<session>/<target>/<n>_l.png, _r.png, _truth.json.
    Dataset {
        #[command(flatten)]
        common: Common,
        /// Face photo eye files (TOML next to each photo); one participant each.
        #[arg(long, num_args = 1.., default_values = ["tests/data/obama.toml", "tests/data/astronaut.toml"])]
        photos: Vec<PathBuf>,
        #[arg(long, default_value_t = 2)]
        sessions: u32,
        #[arg(long, default_value_t = 1)]
        pairs_per_target: u32,
        /// How the people are rendered: `head` (3D heads, eyes on the target) or `card`.
        #[arg(long, default_value = "head")]
        form: Form,
    },
    /// Stereo calibration images of a checkerboard in random poses, with truth.json.
    CalibSet {
        #[command(flatten)]
        common: Common,
        #[arg(long, default_value_t = 20)]
        poses: u32,
        #[arg(long, default_value_t = 7)]
        inner_cols: u32,
        #[arg(long, default_value_t = 4)]
        inner_rows: u32,
        #[arg(long, default_value_t = 32.0)]
        square_mm: f64,
    },
    /// Replay stream: DIR/000000_l.png, DIR/000000_r.png, … and DIR/stream.json.
    Stream {
        #[command(flatten)]
        common: Common,
        #[arg(long, default_value = "tests/data/obama.toml")]
        photo: PathBuf,
        #[arg(long, default_value_t = 40)]
        frames: u32,
        #[arg(long, default_value_t = 10.0)]
        fps: f64,
        /// Frames between gaze target changes.
        #[arg(long, default_value_t = 8)]
        dwell_frames: u32,
        #[arg(long)]
        glasses: bool,
        /// How the person is rendered: `head` (3D head, eyes on the target) or `card` (flat photo).
        #[arg(long, default_value = "head")]
        form: Form,
    },
}

#[derive(Debug, Args)]
pub struct Common {
    #[arg(long, default_value = "calib/example-nico.toml")]
    pub calib: PathBuf,
    /// Output directory (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Resample both cameras to this width (with --height); default: the calibrated size.
    #[arg(long, requires = "height")]
    pub width: Option<u32>,
    #[arg(long, requires = "width")]
    pub height: Option<u32>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write JPEG at this quality instead of PNG.
    #[arg(long)]
    pub jpeg: Option<u8>,
    #[arg(long, value_enum, default_value_t = PixelFormat::Rgb)]
    pub pixels: PixelFormat,
    /// Samples per pixel side where edges need them (adaptive).
    #[arg(long, default_value_t = 4)]
    pub supersampling: u32,
    #[command(flatten)]
    pub photometric: Photometric,
}

impl Common {
    fn settings(&self) -> OutputSettings {
        OutputSettings {
            supersampling: Supersampling::Adaptive(self.supersampling.clamp(1, 16)),
            photometric: self.photometric,
            pixels: self.pixels,
            file: self
                .jpeg
                .map_or(FileFormat::Png, |quality| FileFormat::Jpeg { quality }),
            seed: self.seed,
        }
    }

    fn size(&self) -> Option<ImageSize> {
        Some(ImageSize::new(self.width?, self.height?))
    }
}

/// Runs one subcommand; returns a one-line report for the terminal.
pub fn run(command: &SimCommand) -> Result<String, SimError> {
    match command {
        SimCommand::Dataset {
            common,
            photos,
            sessions,
            pairs_per_target,
            form,
        } => {
            let stage = Stage::new(&Calibration::load(&common.calib)?, common.size())?;
            let photos = photos
                .iter()
                .map(|p| FacePhoto::load(p))
                .collect::<Result<Vec<_>, _>>()?;
            let spec = DatasetSpec {
                sessions: *sessions,
                pairs_per_target: *pairs_per_target,
                form: *form,
                ..Default::default()
            };
            let index = write_dataset(&stage, &photos, &spec, &common.settings(), &common.out)?;
            Ok(format!(
                "{} stereo pairs written to {}",
                index.pairs.len(),
                common.out.display()
            ))
        }
        SimCommand::CalibSet {
            common,
            poses,
            inner_cols,
            inner_rows,
            square_mm,
        } => {
            let stage_calib = Calibration::load(&common.calib)?;
            let mut rig = stage_calib.rig.clone();
            if let Some(size) = common.size() {
                rig.left = super::stage::resized(&rig.left, size);
                rig.right = super::stage::resized(&rig.right, size);
            }
            if *inner_cols < 2 || *inner_rows < 2 || square_mm.is_nan() || *square_mm <= 0.0 {
                return Err(SimError::Invalid(
                    "the board needs ≥ 2×2 inner corners and squares > 0 mm".into(),
                ));
            }
            let spec = CalibSetSpec {
                layout: GridLayout {
                    inner_cols: *inner_cols,
                    inner_rows: *inner_rows,
                    square_mm: *square_mm,
                },
                poses: *poses,
                ..Default::default()
            };
            let truth = write_calib_set(&rig, &spec, &common.settings(), &common.out)?;
            Ok(format!(
                "{} board views written to {}",
                truth.views.len(),
                common.out.display()
            ))
        }
        SimCommand::Stream {
            common,
            photo,
            frames,
            fps,
            dwell_frames,
            glasses,
            form,
        } => {
            let stage = Stage::new(&Calibration::load(&common.calib)?, common.size())?;
            let photo = FacePhoto::load(photo)?;
            let spec = StreamSpec {
                frames: *frames,
                fps: *fps,
                dwell_frames: *dwell_frames,
                glasses: *glasses,
                form: *form,
            };
            let manifest = write_stream(&stage, &photo, &spec, &common.settings(), &common.out)?;
            Ok(format!(
                "{} stream frames written to {}",
                manifest.frames.len(),
                common.out.display()
            ))
        }
    }
}
