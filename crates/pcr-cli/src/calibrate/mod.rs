//! `pcr calibrate WHAT`: the lab's calibrations, each fitting what the config holds from
//! measurements and optionally writing it back (`--write`: comments and layout kept, the
//! new file validated before it replaces the old one, [`crate::config_edit`]).
//!
//! - `jaws`: each jaw's effective pulley diameter from measured jaw angles (Sec. 3.8.2);
//! - `pots`: each potentiometer's counts at both end stops, on the board
//!   (`pcr calibrate pots`, [`crate::board`]);
//! - `stiffness`: the rods' Young's modulus from a cantilever test (Sec. 5.1.5);
//! - `tip-marker`: the tip marker's transform to the end-effector frame from tracked poses
//!   (Sec. 3.8.4, Table 3.5), with the pose errors of Tables 3.6-3.8.

pub mod jaws;
mod stiffness;
pub(crate) mod tip_marker;

use crate::{CliError, Outcome};

/// Arguments of `pcr calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    #[command(subcommand)]
    what: Calibration,
}

#[derive(Debug, clap::Subcommand)]
enum Calibration {
    /// Fit the jaws' pulley diameters from measured jaw angles (seed Sec. 3.8.2).
    Jaws(jaws::CalibrateJawsArgs),
    /// Measure each pot at both end stops on the board, driven while a key is held.
    Pots(crate::board::CalibratePotsArgs),
    /// Fit the rods' Young's modulus to cantilever tip deflections (seed Sec. 5.1.5).
    Stiffness(stiffness::StiffnessArgs),
    /// Fit the tip marker's transform to the end-effector frame from tracked poses (seed
    /// Sec. 3.8.4, Table 3.5).
    TipMarker(tip_marker::TipMarkerArgs),
}

/// Runs `pcr calibrate`.
pub fn run(args: &CalibrateArgs) -> Result<Outcome, CliError> {
    match &args.what {
        Calibration::Jaws(a) => jaws::run(a),
        Calibration::Pots(a) => crate::board::calibrate_pots(a),
        Calibration::Stiffness(a) => stiffness::run(a),
        Calibration::TipMarker(a) => tip_marker::run(a),
    }
}

/// `value` with `decimals` decimal places, as the shortest float that prints that way
/// (so the file says `4.1`, not `4.1000000000000005`).
fn round_to(value: f64, decimals: usize) -> f64 {
    format!("{value:.decimals$}").parse().unwrap_or(value)
}

/// The rows of a CSV file of `T`, each error naming the file and the line.
fn read_rows<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<Vec<T>, CliError> {
    let name = path.display().to_string();
    let file =
        crate::input_file::open_regular(path, Some(crate::input_file::MAX_MEASUREMENT_FILE_BYTES))?;
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(file);
    reader
        .deserialize()
        .enumerate()
        .map(|(k, row)| row.map_err(|e| CliError::Usage(format!("{name}: row {}: {e}", k + 1))))
        .collect()
}
