//! `nico-gaze calib show`: a readable summary of a calibration file.

use anyhow::Result;
use nico_gaze::calib::{Calibration, Summary};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Print a readable summary: models, fields of view, baseline, table distance and tilt.
    Show { file: PathBuf },
}

pub fn run(args: Args) -> Result<()> {
    let Command::Show { file } = args.command;
    let calib = Calibration::load(&file)?;
    if !calib.description.is_empty() {
        super::println(&calib.description)?;
    }
    super::println(Summary::of(&calib))?;
    Ok(())
}
