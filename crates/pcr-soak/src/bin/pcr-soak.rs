//! `pcr-soak`: runs pcrd against the emulated board under a seeded random operator and
//! fault schedule, then the referee; exit code 0 only with no violation (1: violations,
//! 2: the run or the referee could not be carried out).

use std::path::PathBuf;
use std::process::{Command, ExitCode};

use clap::Parser;
use pcr_soak::driver::{run, SoakOptions};

/// Soak pcrd against the emulated board, then judge the run with pcr-referee.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    /// Length of the run, minutes.
    #[arg(long, default_value_t = 60.0)]
    minutes: f64,
    /// Seed of the operator, the fault schedule and the line's byte faults.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The bench session.
    #[arg(long, default_value = "config/gripper-pcr.toml")]
    config: PathBuf,
    /// The pcrd binary (default: next to this one).
    #[arg(long)]
    pcrd: Option<PathBuf>,
    /// Directory for the run's files (default: $TMPDIR/pcr-soak-SEED).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// A program next to this one.
fn sibling(name: &str) -> Option<PathBuf> {
    Some(std::env::current_exe().ok()?.parent()?.join(name))
}

fn main() -> ExitCode {
    let args = Args::parse();
    let (Some(pcrd), Some(referee)) = (
        args.pcrd.or_else(|| sibling("pcrd")),
        sibling("pcr-referee"),
    ) else {
        eprintln!("pcr-soak: cannot find my own directory for pcrd and pcr-referee");
        return ExitCode::from(2);
    };
    let out = args
        .out
        .unwrap_or_else(|| std::env::temp_dir().join(format!("pcr-soak-{}", args.seed)));
    let options = SoakOptions {
        duration_s: args.minutes * 60.0,
        seed: args.seed,
        config: args.config.clone(),
        pcrd,
        out: out.clone(),
    };
    eprintln!(
        "pcr-soak: {:.1} min, seed {}, files in {}",
        args.minutes,
        args.seed,
        out.display()
    );
    if let Err(e) = run(&options) {
        eprintln!("pcr-soak: {e}");
        return ExitCode::from(2);
    }
    match Command::new(&referee)
        .arg("--dir")
        .arg(&out)
        .arg("--config")
        .arg(&args.config)
        .status()
    {
        Ok(status) => ExitCode::from(status.code().map_or(2, |c| u8::try_from(c).unwrap_or(2))),
        Err(e) => {
            eprintln!("pcr-soak: cannot run {}: {e}", referee.display());
            ExitCode::from(2)
        }
    }
}
