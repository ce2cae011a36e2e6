//! `pcr record`: look into and repair the MCAP recordings that `pcrd` writes.
//!
//! - `summarize FILE` prints per-channel message counts, the time range, sequence gaps
//!   and missing ticks, and whether the file is complete.
//! - `recover FILE OUT` rewrites a recording that was cut off (no summary or footer,
//!   e.g. after a power loss) into a valid file with every complete message.

use std::io::Write;
use std::path::PathBuf;

use crate::{CliError, Outcome};

/// Arguments of `pcr record`.
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    #[command(subcommand)]
    action: RecordAction,
}

#[derive(Debug, clap::Subcommand)]
enum RecordAction {
    /// Counts, time range, gaps and completeness of a recording.
    Summarize {
        /// The recording.
        file: PathBuf,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Rewrite a truncated recording into a valid one.
    Recover {
        /// The damaged recording (left untouched).
        file: PathBuf,
        /// Where to write the recovered recording.
        out: PathBuf,
    },
}

/// Runs `pcr record`. A recording that is incomplete or has missing ticks exits 1 after
/// its summary, so scripts can tell.
pub fn run(args: &RecordArgs) -> Result<Outcome, CliError> {
    let mut out = std::io::stdout().lock();
    match &args.action {
        RecordAction::Summarize { file, json } => {
            let summary =
                pcr_record::summarize(file).map_err(|e| CliError::Usage(e.to_string()))?;
            match json {
                true => writeln!(
                    out,
                    "{}",
                    serde_json::to_string(&summary).unwrap_or_default()
                )?,
                false => write!(out, "{summary}")?,
            }
            let missing_ticks = summary.ticks.as_ref().map_or(0, |t| t.missing_count());
            Ok(
                match summary.complete && summary.damage.is_none() && missing_ticks == 0 {
                    true => Outcome::Success,
                    false => Outcome::Unsuccessful,
                },
            )
        }
        RecordAction::Recover { file, out: target } => {
            let report =
                pcr_record::recover(file, target).map_err(|e| CliError::Usage(e.to_string()))?;
            writeln!(
                out,
                "recovered {} messages into {} ({} orphans dropped){}",
                report.messages,
                target.display(),
                report.orphan_messages,
                report
                    .damage
                    .map(|d| format!("; the input stopped: {d}"))
                    .unwrap_or_default()
            )?;
            Ok(Outcome::Success)
        }
    }
}
