//! `nico-gaze calibrate stereo|plane|check|user` (docs/CALIBRATION.md).

use super::one_of;
use super::progress::Bar;
use anyhow::Result;
use nico_gaze::calib::flow::{self, BoardOptions, CalibrateCommand, Model};
use nico_gaze::calib::user::CorrectionKind;
use nico_gaze::eval::user_session::{record, UserInput};
use nico_gaze::pipeline::Profile;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct BoardArgs {
    /// Inner corners COLSxROWS (a board of 8×5 squares is 7x4).
    #[arg(long, default_value = "7x4")]
    board: String,
    /// Square side, mm.
    #[arg(long)]
    square: f64,
}

impl From<BoardArgs> for BoardOptions {
    fn from(args: BoardArgs) -> Self {
        Self {
            board: args.board,
            square: args.square,
        }
    }
}

#[derive(clap::Subcommand)]
enum Command {
    #[command(flatten)]
    Rig(RigCommand),
    /// Record fixations on known cells and fit the person's gaze correction (for `run --user-calib`).
    User(UserArgs),
}

#[derive(clap::Subcommand)]
enum RigCommand {
    /// Both eyes and their relative pose from pairs of calibration-board images.
    Stereo {
        /// Left images, a quoted glob pattern ('DIR/*_l.png'); paired with --right by sorted name.
        #[arg(long)]
        left: String,
        #[arg(long)]
        right: String,
        #[command(flatten)]
        board: BoardArgs,
        #[arg(long, value_parser = one_of::<Model>(Model::NAMES), default_value_t = Model::Mei)]
        model: Model,
        #[arg(short, long)]
        out: PathBuf,
        /// Copy the table plane from this calibration (valid only if the cameras did not move
        /// relative to the table); otherwise run `calibrate plane` next.
        #[arg(long)]
        table_from: Option<PathBuf>,
        /// Also write the detected corners as JSON (for scripts/fixtures/stereo_from_corners.py).
        #[arg(long)]
        corners_json: Option<PathBuf>,
        /// Write the file even when the fit's RMS is above its bound.
        #[arg(long)]
        force: bool,
    },
    /// The table plane from the display's checkerboard, seen by the calibrated rig.
    Plane {
        image_left: PathBuf,
        image_right: Option<PathBuf>,
        #[command(flatten)]
        board: BoardArgs,
        /// The calibration to complete (from `calibrate stereo`).
        #[arg(long)]
        calib: PathBuf,
        /// Where to write the result; default: update --calib in place.
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Draw the fit over the left image into this PNG; look at it before using the file.
        #[arg(long)]
        overlay: Option<PathBuf>,
        #[arg(long)]
        force: bool,
    },
    /// Reprojection report of a calibration on held-out stereo board pairs (DIR/*_l.*, DIR/*_r.*).
    Check {
        calib: PathBuf,
        dir: PathBuf,
        #[command(flatten)]
        board: BoardArgs,
        /// RMS (px) above which the check fails.
        #[arg(long, default_value_t = 1.0)]
        max_rms: f64,
    },
}

#[derive(clap::Args)]
struct UserArgs {
    #[arg(long, default_value = "calib/example-nico.toml")]
    calib: PathBuf,
    /// Where the person is seen, as for `run`.
    #[arg(long, default_value = "replay:data/replay")]
    source: String,
    #[arg(long, default_value = "models")]
    models: PathBuf,
    #[arg(long, value_parser = one_of::<Profile>(Profile::NAMES), default_value_t = Profile::Light)]
    profile: Profile,
    /// The cells the person looks at, in order (k = how many), e.g. 11,9,16.
    #[arg(long, value_delimiter = ',', required = true)]
    cells: Vec<u8>,
    /// Frames recorded per cell, after the settle frames.
    #[arg(long, default_value_t = 5)]
    frames_per_cell: usize,
    /// Frames skipped after each cell is announced, while the eyes move there.
    #[arg(long, default_value_t = 2)]
    settle_frames: usize,
    #[arg(long, default_value = "participant")]
    participant: String,
    #[arg(long, value_parser = one_of::<CorrectionKind>(CorrectionKind::NAMES), default_value_t = CorrectionKind::Offset)]
    kind: CorrectionKind,
    #[arg(short, long)]
    out: PathBuf,
}

impl From<RigCommand> for CalibrateCommand {
    fn from(command: RigCommand) -> Self {
        match command {
            RigCommand::Stereo {
                left,
                right,
                board,
                model,
                out,
                table_from,
                corners_json,
                force,
            } => CalibrateCommand::Stereo {
                left,
                right,
                board: board.into(),
                model,
                out,
                table_from,
                corners_json,
                force,
            },
            RigCommand::Plane {
                image_left,
                image_right,
                board,
                calib,
                out,
                overlay,
                force,
            } => CalibrateCommand::Plane {
                image_left,
                image_right,
                board: board.into(),
                calib,
                out,
                overlay,
                force,
            },
            RigCommand::Check {
                calib,
                dir,
                board,
                max_rms,
            } => CalibrateCommand::Check {
                calib,
                dir,
                board: board.into(),
                max_rms,
            },
        }
    }
}

impl From<UserArgs> for UserInput {
    fn from(user: UserArgs) -> Self {
        Self {
            calib: user.calib,
            source: user.source,
            models: user.models,
            profile: user.profile,
            cells: user.cells,
            frames_per_cell: user.frames_per_cell,
            settle_frames: user.settle_frames,
            participant: user.participant,
            kind: user.kind,
            out: user.out,
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Rig(rig) => {
            let bar = Bar::new("detecting boards {bar:40} {pos}/{len} {wide_msg}");
            flow::run(&rig.into(), &mut std::io::stdout().lock(), &bar)?;
        }
        Command::User(user) => {
            let input = UserInput::from(user);
            let session = record(&input)?;
            super::print(session.summary(&input.out))?;
        }
    }
    Ok(())
}
