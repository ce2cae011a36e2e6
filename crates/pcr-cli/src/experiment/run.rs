//! `pcr experiment run PLAYLIST --config S --port P --poses-out P.csv`: an experiment's
//! playlist played by a `pcrd` session (`--input experiment:PLAYLIST`), through its gate
//! at the jog speed, enabled by `[experiment]` (an operator's held input, or bench mode),
//! the tracker of `[tracker]` measured at each dwell into the poses file.
//!
//! The command becomes the `pcrd` installed beside `pcr` (or the first on `PATH`): the
//! same process, so its signals (Ctrl-C stops the session and brakes the board), its log
//! and its exit codes are the daemon's. `pcr` itself carries no daemon.

use std::ffi::OsString;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::Command;

use crate::{CliError, Outcome};

/// Arguments of `pcr experiment run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The playlist (TOML; docs/experiments.md).
    playlist: PathBuf,
    /// The session configuration, with `[tracker]` and `[experiment]`.
    #[arg(long)]
    config: PathBuf,
    /// Serial port of the actuator board (instead of the config's `[link] port`).
    #[arg(long)]
    port: Option<String>,
    /// The poses file to write (CSV, as `pcr calibrate tip-marker` and `pcr experiment
    /// report` read it).
    #[arg(long)]
    poses_out: PathBuf,
    /// Record the session to this MCAP file too.
    #[arg(long)]
    record: Option<PathBuf>,
}

impl RunArgs {
    /// `pcrd`'s command line for this experiment.
    fn daemon_args(&self) -> Vec<OsString> {
        let mut input = OsString::from("experiment:");
        input.push(&self.playlist);
        let mut args: Vec<OsString> = vec![
            "--config".into(),
            self.config.clone().into(),
            "--input".into(),
            input,
            "--poses-out".into(),
            self.poses_out.clone().into(),
        ];
        if let Some(port) = &self.port {
            args.extend(["--port".into(), port.into()]);
        }
        if let Some(record) = &self.record {
            args.extend(["--record".into(), record.clone().into()]);
        }
        args
    }
}

/// The `pcrd` beside this executable, else `pcrd` to be looked up on `PATH`.
fn daemon() -> PathBuf {
    std::env::current_exe()
        .ok()
        .map(|exe| exe.with_file_name("pcrd"))
        .filter(|pcrd| pcrd.is_file())
        .unwrap_or_else(|| PathBuf::from("pcrd"))
}

/// Becomes the experiment's `pcrd` session; returns only when it cannot be started.
pub fn run(args: &RunArgs) -> Result<Outcome, CliError> {
    let daemon = daemon();
    let error = Command::new(&daemon).args(args.daemon_args()).exec();
    Err(CliError::Usage(format!(
        "cannot start {}: {error} (pcr experiment run needs pcrd beside pcr or on PATH: \
         cargo build -p pcrd)",
        daemon.display()
    )))
}
