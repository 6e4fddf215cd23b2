//! `nico-gaze listen`: the gaze stream on a serial port, decoded (the motor controller's view).

use anyhow::Result;
use std::sync::atomic::AtomicBool;

#[derive(clap::Args)]
pub struct Args {
    /// Serial device or pty slave path, e.g. /dev/ttyUSB0.
    port: String,
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
}

pub fn run(args: Args) -> Result<()> {
    // Runs until the port goes away or the process is interrupted.
    let stop = AtomicBool::new(false);
    let stats = nico_gaze::link::listen(&args.port, args.baud, &mut std::io::stdout().lock(), &stop)?;
    eprintln!("{} messages, {} bad frames", stats.messages, stats.errors);
    Ok(())
}
