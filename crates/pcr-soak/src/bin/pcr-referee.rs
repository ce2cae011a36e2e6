//! `pcr-referee`: judges a soak run from its files; prints the report; exit code 0 only
//! with no violation (1: violations, 2: the run could not be judged).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use pcr_soak::logs::RunFiles;
use pcr_soak::referee::judge;

/// Judge a soak run (the directory pcr-soak wrote) by its files alone.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    /// The run's directory.
    #[arg(long)]
    dir: PathBuf,
    /// The bench session the run used.
    #[arg(long, default_value = "config/gripper-pcr.toml")]
    config: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match judge(&RunFiles::new(&args.dir), &args.config) {
        Ok(report) => {
            print!("{report}");
            ExitCode::from(u8::from(report.violation_count() > 0))
        }
        Err(e) => {
            eprintln!("pcr-referee: {e}");
            ExitCode::from(2)
        }
    }
}
