//! `pcr calibrate jaws` (also `pcr calibrate jaws`): fits each jaw's effective pulley diameter (pulley plus Kevlar
//! thread) from measured jaw angles, as the seed does in Sec. 3.8.2, and optionally
//! writes the result back into the configuration file.
//!
//! Samples are a CSV file with the header `jaw,cable_differential_mm,angle_deg`: the jaw
//! (1 or 2), the differential cable displacement applied (first cable minus second, each
//! relative to its leg), and the jaw angle measured. The fit is the least-squares one of
//! `pcr_teleop::calibration`.

use std::io::Write;
use std::path::{Path, PathBuf};

use pcr_teleop::calibration::{fit_pulley_diameter, HomeAngle, JawSample, PulleyFit};
use serde::Deserialize;

use super::round_to;
use crate::{CliError, Outcome};

/// Arguments of `pcr calibrate jaws`.
#[derive(Debug, clap::Args)]
pub struct CalibrateJawsArgs {
    /// Configuration file with a `[teleop.gripper]` section.
    #[arg(long)]
    pub config: PathBuf,
    /// CSV of measurements: `jaw,cable_differential_mm,angle_deg`.
    #[arg(long)]
    pub samples: PathBuf,
    /// Fit each jaw's home angle too, instead of taking `jaw_home_deg` from the config.
    #[arg(long)]
    pub fit_home: bool,
    /// Write the fitted values into the configuration file (comments and layout are kept;
    /// the new file is validated before it replaces the old one).
    #[arg(long)]
    pub write: bool,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SampleRow {
    jaw: usize,
    cable_differential_mm: f64,
    angle_deg: f64,
}

/// Runs `pcr calibrate jaws`.
pub fn run(args: &CalibrateJawsArgs) -> Result<Outcome, CliError> {
    let config = pcr_config::load(&args.config)?;
    let gripper = config
        .session
        .as_ref()
        .map(|s| s.teleop.gripper)
        .ok_or_else(|| {
            CliError::Usage(format!(
                "{}: no [teleop.gripper] section",
                args.config.display()
            ))
        })?;
    let samples = read_samples(&args.samples)?;
    let mut fits = Vec::with_capacity(2);
    for (jaw, jaw_samples) in samples.iter().enumerate() {
        let home = match args.fit_home {
            true => HomeAngle::Fit,
            false => HomeAngle::Known(gripper.jaw_home_deg[jaw].to_radians()),
        };
        let fit = fit_pulley_diameter(jaw_samples, home)
            .map_err(|e| CliError::Usage(format!("jaw {}: {e}", jaw + 1)))?;
        fits.push(fit);
    }
    let mut out = std::io::stdout().lock();
    for (jaw, fit) in fits.iter().enumerate() {
        writeln!(
            out,
            "jaw {}: pulley diameter {:.4} mm (was {:.4}), home {:.2} deg, rms residual {:.3} deg",
            jaw + 1,
            fit.diameter_m * 1e3,
            gripper.pulley_diameter_mm[jaw],
            fit.home_angle_rad.to_degrees(),
            fit.rms_residual_rad.to_degrees()
        )?;
    }
    if args.write {
        write_back(&args.config, &fits, args.fit_home)?;
        writeln!(out, "wrote {}", args.config.display())?;
    }
    Ok(Outcome::Success)
}

/// The samples of jaw 1 and jaw 2, in SI units.
fn read_samples(path: &Path) -> Result<[Vec<JawSample>; 2], CliError> {
    let name = path.display().to_string();
    let file =
        crate::input_file::open_regular(path, Some(crate::input_file::MAX_MEASUREMENT_FILE_BYTES))?;
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(file);
    let mut jaws: [Vec<JawSample>; 2] = [Vec::new(), Vec::new()];
    for (index, row) in reader.deserialize::<SampleRow>().enumerate() {
        // Line 1 is the header.
        let bad = |message: String| CliError::BatchLine {
            path: name.clone(),
            line: index + 2,
            message,
        };
        let row = row.map_err(|e| bad(e.to_string()))?;
        let jaw = match row.jaw {
            1 | 2 => row.jaw - 1,
            other => return Err(bad(format!("jaw must be 1 or 2, got {other}"))),
        };
        jaws[jaw].push(JawSample {
            cable_differential_m: row.cable_differential_mm * 1e-3,
            measured_angle_rad: row.angle_deg.to_radians(),
        });
    }
    Ok(jaws)
}

/// Rewrites `teleop.gripper.pulley_diameter_mm` (and `jaw_home_deg` when fitted) in place,
/// keeping every other byte of the file; the new text must load before it replaces the old.
fn write_back(path: &Path, fits: &[PulleyFit], home_fitted: bool) -> Result<(), CliError> {
    crate::config_edit::rewrite(path, |document, name| {
        let gripper = document
            .get_mut("teleop")
            .and_then(|t| t.get_mut("gripper"))
            .and_then(toml_edit::Item::as_table_mut)
            .ok_or_else(|| CliError::Usage(format!("{name}: no [teleop.gripper] section")))?;
        let diameters: Vec<f64> = fits
            .iter()
            .map(|f| round_to(f.diameter_m * 1e3, 4))
            .collect();
        set_array(gripper, "pulley_diameter_mm", &diameters);
        if home_fitted {
            let homes: Vec<f64> = fits
                .iter()
                .map(|f| round_to(f.home_angle_rad.to_degrees(), 3))
                .collect();
            set_array(gripper, "jaw_home_deg", &homes);
        }
        Ok(())
    })
}

/// Replaces the value of `key` with a float array, keeping the key's comments.
fn set_array(table: &mut toml_edit::Table, key: &str, values: &[f64]) {
    let array: toml_edit::Array = values.iter().copied().collect();
    crate::config_edit::set_value(table, key, toml_edit::Value::Array(array));
}
