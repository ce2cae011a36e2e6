//! `pcrd`: the teleoperation daemon. See `pcrd --help` for the command line and exit
//! codes.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = pcrd::cli::Args::parse();
    ExitCode::from(pcrd::app::main_with(&args))
}
