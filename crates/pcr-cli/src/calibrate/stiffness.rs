//! `pcr calibrate stiffness --config FILE --readings FILE.csv --free-length-mm L`: the rods'
//! Young's modulus from a cantilever test (seed Sec. 5.1.5), `pcr_analysis::rod_stiffness`.
//!
//! Readings are a CSV file with the header `load_n,deflection_mm` (or `mass_g,deflection_mm`,
//! the weights hung, taken at standard gravity): one weight hung from the tip of a rod of the
//! config's material and section, clamped horizontally with the free length given, and the
//! tip's deflection along the load from the unloaded rod. `--write` sets
//! `[robot.rod] youngs_modulus_gpa`.

use std::io::Write;
use std::path::{Path, PathBuf};

use pcr_analysis::rod_stiffness::{
    deflection_m, fit_youngs_modulus, CantileverReading, ModulusFit,
};
use serde::{Deserialize, Serialize};

use super::{read_rows, round_to};
use crate::{print_report, CliError, Outcome};

/// Standard gravity, m/s^2 (the weights' loads from their masses).
const STANDARD_GRAVITY_M_S2: f64 = 9.806_65;

/// Arguments of `pcr calibrate stiffness`.
#[derive(Debug, clap::Args)]
pub struct StiffnessArgs {
    /// The robot (or session) file whose `[robot.rod]` material and section the test rod
    /// has.
    #[arg(long)]
    config: PathBuf,
    /// CSV of readings: `load_n,deflection_mm` or `mass_g,deflection_mm`.
    #[arg(long)]
    readings: PathBuf,
    /// The test rod's free length from the clamp to where the weights hang, mm.
    #[arg(long)]
    free_length_mm: f64,
    /// Write the calibrated modulus into `[robot.rod] youngs_modulus_gpa` (comments and
    /// layout kept; the new file is validated before it replaces the old one).
    #[arg(long)]
    write: bool,
    /// Print one JSON object instead of words.
    #[arg(long)]
    json: bool,
}

/// One row of the readings file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Row {
    load_n: Option<f64>,
    mass_g: Option<f64>,
    deflection_mm: f64,
}

/// What `pcr calibrate stiffness` found.
#[derive(Debug, Serialize)]
struct StiffnessReport {
    /// The fit.
    fit: ModulusFit,
    /// Per reading: load, measured and predicted deflection at the calibrated modulus, m.
    readings: Vec<ReadingReport>,
    /// The file was rewritten.
    written: bool,
}

#[derive(Debug, Serialize)]
struct ReadingReport {
    load_n: f64,
    measured_m: f64,
    predicted_m: f64,
}

/// Runs `pcr calibrate stiffness`.
pub fn run(args: &StiffnessArgs) -> Result<Outcome, CliError> {
    if !(args.free_length_mm.is_finite() && args.free_length_mm > 0.0) {
        return Err(CliError::Usage(format!(
            "--free-length-mm {} is not a length above 0 mm",
            args.free_length_mm
        )));
    }
    let config = pcr_config::load(&args.config)?;
    let readings = read_readings(&args.readings)?;
    let rod = config.robot.params.rod;
    let length_m = args.free_length_mm * 1e-3;
    let fit = fit_youngs_modulus(&rod, length_m, &readings)
        .map_err(|e| CliError::Usage(format!("{}: {e}", args.readings.display())))?;
    let mut calibrated = rod;
    calibrated.material.youngs_modulus_pa = fit.youngs_modulus_pa;
    let rows = readings
        .iter()
        .map(|r| {
            let predicted_m = deflection_m(&calibrated, length_m, r.load_n)
                .map_err(|e| CliError::Usage(e.to_string()))?;
            Ok(ReadingReport {
                load_n: r.load_n,
                measured_m: r.deflection_m,
                predicted_m,
            })
        })
        .collect::<Result<Vec<_>, CliError>>()?;
    let mut report = StiffnessReport {
        fit,
        readings: rows,
        written: false,
    };
    if args.write {
        write_back(&args.config, fit.youngs_modulus_pa)?;
        report.written = true;
    }
    print_report(args.json, &report, |out, r| {
        print_words(out, r, &args.config)
    })?;
    Ok(Outcome::Success)
}

fn print_words(out: &mut impl Write, r: &StiffnessReport, config: &Path) -> std::io::Result<()> {
    let f = &r.fit;
    writeln!(
        out,
        "Young's modulus {:.1} +- {:.1} GPa (95 %), nominal {:.1} GPa; EI {:.5} N m^2; residual {:.3} mm RMS",
        f.youngs_modulus_pa * 1e-9,
        f.ci95_pa * 1e-9,
        f.nominal_pa * 1e-9,
        f.bending_stiffness_nm2,
        f.residual_rms_m * 1e3
    )?;
    writeln!(out, "load N   measured mm   predicted mm")?;
    for row in &r.readings {
        writeln!(
            out,
            "{:>6.3}   {:>11.2}   {:>12.2}",
            row.load_n,
            row.measured_m * 1e3,
            row.predicted_m * 1e3
        )?;
    }
    if r.written {
        writeln!(out, "wrote {}", config.display())?;
    }
    Ok(())
}

/// The readings, each with its load in newtons; a row with both or neither of `load_n`
/// and `mass_g` names its line.
fn read_readings(path: &Path) -> Result<Vec<CantileverReading>, CliError> {
    let rows: Vec<Row> = read_rows(path)?;
    rows.iter()
        .enumerate()
        .map(|(k, row)| {
            let load_n = match (row.load_n, row.mass_g) {
                (Some(n), None) => n,
                (None, Some(g)) => g * 1e-3 * STANDARD_GRAVITY_M_S2,
                _ => {
                    return Err(CliError::Usage(format!(
                        "{}: row {}: give either load_n or mass_g",
                        path.display(),
                        k + 1
                    )))
                }
            };
            Ok(CantileverReading {
                load_n,
                deflection_m: row.deflection_mm * 1e-3,
            })
        })
        .collect()
}

/// Sets `[robot.rod] youngs_modulus_gpa`, keeping every other byte of the file.
fn write_back(path: &Path, youngs_modulus_pa: f64) -> Result<(), CliError> {
    crate::config_edit::rewrite(path, |document, name| {
        let rod = document
            .get_mut("robot")
            .and_then(|r| r.get_mut("rod"))
            .and_then(toml_edit::Item::as_table_mut)
            .ok_or_else(|| CliError::Usage(format!("{name}: no [robot.rod] section")))?;
        let gpa = round_to(youngs_modulus_pa * 1e-9, 2);
        crate::config_edit::set_value(rod, "youngs_modulus_gpa", toml_edit::Value::from(gpa));
        Ok(())
    })
}
