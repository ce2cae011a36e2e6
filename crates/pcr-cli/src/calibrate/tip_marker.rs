//! `pcr calibrate tip-marker --poses FILE.csv --base-marker-in-robot P --initial P`: the
//! tip marker's transform to the end-effector frame `3T4` that best explains tracked poses
//! (seed Sec. 3.8.4, Table 3.5), `pcr_analysis::tip_marker`, with the pose errors before
//! and after as the seed's Tables 3.6-3.8 give them.
//!
//! The poses file is a CSV with, per pose, the model's end-effector pose in the robot's
//! frame (`predicted_*`) and the tracker's base and tip marker poses (`base_*`, `tip_*`):
//! positions in mm (`_x_mm`, `_y_mm`, `_z_mm`) and rotation vectors in degrees (`_rx_deg`,
//! `_ry_deg`, `_rz_deg`, as `pcr solve --pose` takes them), and an optional `label`.
//! Transforms on the command line are `x,y,z,theta_x,theta_y,theta_z` in mm and degrees,
//! XYZ Euler angles as in Table 3.5.
//!
//! With `--fit-leg-offsets` each rod's length offset is fitted beside `3T4`
//! (`pcr_analysis::leg_offsets`), the model being the config's robot at each pose's legs.

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::Isometry3;
use pcr_analysis::leg_offsets::{calibrate_with_leg_offsets, CosseratOffsets, JointCalibration};
use pcr_analysis::poses_file::PoseRow;
use pcr_analysis::tip_marker::{
    EulerPose, MarkerSample, PoseErrorStats, TipMarkerCalibration, TipMarkerSet,
    SEED_CHARACTERISTIC_LENGTH_M, SEED_NOMINAL_LENGTH_M,
};
use serde::Serialize;

use super::{read_rows, round_to};
use crate::{print_report, CliError, Outcome};

/// Arguments of `pcr calibrate tip-marker`.
#[derive(Debug, clap::Args)]
pub struct TipMarkerArgs {
    /// CSV of tracked poses (`predicted_*`, `base_*`, `tip_*` columns; see the docs).
    #[arg(long)]
    poses: PathBuf,
    /// The robot (or session) file whose `[robot.markers]` give `1T2`, the start `3T4` and
    /// `S`, and where `--write` puts the calibrated `3T4`.
    #[arg(long)]
    config: Option<PathBuf>,
    /// `1T2`, the base marker in the robot's frame: x,y,z mm, theta_x,theta_y,theta_z deg
    /// (XYZ Euler; measured with a stylus on the base plate, seed Sec. 3.8.4); instead of
    /// the config's.
    #[arg(long, value_parser = parse_euler, allow_hyphen_values = true)]
    base_marker_in_robot: Option<EulerPose>,
    /// The `3T4` to start from: x,y,z mm, theta_x,theta_y,theta_z deg (the seed's gripper
    /// drawing: -22,0,8,0,90,90); instead of the config's.
    #[arg(long, value_parser = parse_euler, allow_hyphen_values = true)]
    initial: Option<EulerPose>,
    /// `S`, the length that scales the rotation error against the position error, mm;
    /// instead of the config's (the seed's 8.25 without one).
    #[arg(long)]
    characteristic_length_mm: Option<f64>,
    /// Fit each rod's length offset beside `3T4`: the model (the config's robot, which must
    /// be the one the experiment ran with) at each pose's legs plus the offsets.
    #[arg(long, requires = "config")]
    fit_leg_offsets: bool,
    /// Write the calibrated `3T4` into the config's `[robot.markers] ee_in_tip` (comments
    /// and layout kept; the new file is validated before it replaces the old one); with
    /// `--fit-leg-offsets` also the offsets, added to `[robot.geometry]
    /// rod_length_offset_mm`.
    #[arg(long, requires = "config")]
    write: bool,
    /// Print one JSON object instead of words.
    #[arg(long)]
    json: bool,
}

/// What the calibration starts from, each from a flag or the config.
struct Start {
    base_in_robot: EulerPose,
    initial: EulerPose,
    characteristic_length_m: f64,
}

impl TipMarkerArgs {
    /// The flags, filled in from `[robot.markers]` of `--config`; a value in neither is bad
    /// usage naming both places.
    fn start(&self) -> Result<Start, CliError> {
        let markers = match &self.config {
            Some(path) => pcr_config::load(path)?.robot.markers,
            None => None,
        };
        let from_config = |t: &pcr_config::markers::MarkerTransform| EulerPose {
            position_m: t.position_m,
            euler_xyz_rad: t.euler_xyz_rad,
        };
        let missing = |flag: &str| {
            CliError::Usage(format!(
                "give {flag}, or --config with a [robot.markers] section"
            ))
        };
        let s_mm = self.characteristic_length_mm;
        if let Some(s) = s_mm.filter(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(CliError::Usage(format!(
                "--characteristic-length-mm {s} is not a length above 0 mm"
            )));
        }
        Ok(Start {
            base_in_robot: self
                .base_marker_in_robot
                .or(markers.map(|m| from_config(&m.base_in_robot)))
                .ok_or_else(|| missing("--base-marker-in-robot"))?,
            initial: self
                .initial
                .or(markers.map(|m| from_config(&m.ee_in_tip)))
                .ok_or_else(|| missing("--initial"))?,
            characteristic_length_m: s_mm
                .map(|s| s * 1e-3)
                .or(markers.map(|m| m.characteristic_length_m))
                .unwrap_or(SEED_CHARACTERISTIC_LENGTH_M),
        })
    }
}

/// What `pcr calibrate tip-marker` found.
#[derive(Debug, Serialize)]
struct TipMarkerReport {
    /// The calibration (SI: m, rad).
    calibration: TipMarkerCalibration,
    /// Pose errors with the initial `3T4`.
    before: PoseErrorStats,
    /// Pose errors with the calibrated `3T4`.
    after: PoseErrorStats,
    /// Each pose's error with the calibrated `3T4`, in the file's order.
    poses: Vec<PoseReport>,
    /// With `--fit-leg-offsets`: the offsets, the uncertainties and the `3T4` of the seed's
    /// fit alone, for comparison.
    #[serde(skip_serializing_if = "Option::is_none")]
    leg_offsets: Option<LegOffsetsReport>,
    /// The config was rewritten.
    written: bool,
}

/// The joint fit's extras.
#[derive(Debug, Serialize)]
struct LegOffsetsReport {
    /// `3T4`, the offsets and their standard deviations (SI: m, rad).
    fit: JointCalibration,
    /// `3T4` fitted alone (the seed's method), from the same start.
    without_offsets: EulerPose,
    /// The offsets the config had (the model's), m: the written ones are these plus the fit's.
    config_offsets_m: Vec<f64>,
}

/// One pose's error after calibration.
#[derive(Debug, Serialize)]
struct PoseReport {
    /// The file's label, or its row number.
    label: String,
    /// Position error, m.
    position_m: f64,
    /// Rotation error, rad.
    rotation_rad: f64,
}

/// Runs `pcr calibrate tip-marker`.
pub fn run(args: &TipMarkerArgs) -> Result<Outcome, CliError> {
    let start = args.start()?;
    let (labels, samples) = read_poses(&args.poses)?;
    let mut set = TipMarkerSet {
        base_marker_in_robot: start.base_in_robot.isometry(),
        characteristic_length_m: start.characteristic_length_m,
        samples,
    };
    let calibration = set
        .calibrate(&start.initial)
        .map_err(|e| in_poses(&args.poses, e))?;
    let leg_offsets = match (args.fit_leg_offsets, &args.config) {
        (true, Some(config)) => Some(fit_leg_offsets(
            config,
            &args.poses,
            &mut set,
            &calibration,
        )?),
        _ => None,
    };
    let calibrated = leg_offsets
        .as_ref()
        .map_or(calibration, |l| TipMarkerCalibration {
            calibrated: l.fit.calibrated,
            cost_m2: l.fit.cost_m2,
            ..calibration
        });
    let stats =
        |pose: &EulerPose| PoseErrorStats::of(&set.errors(&pose.isometry()), SEED_NOMINAL_LENGTH_M);
    let poses = labels
        .into_iter()
        .zip(set.errors(&calibrated.calibrated.isometry()))
        .map(|(label, e)| PoseReport {
            label,
            position_m: e.position_m,
            rotation_rad: e.rotation_rad,
        })
        .collect();
    let mut report = TipMarkerReport {
        before: stats(&calibrated.initial),
        after: stats(&calibrated.calibrated),
        calibration: calibrated,
        poses,
        leg_offsets,
        written: false,
    };
    if let (true, Some(path)) = (args.write, &args.config) {
        write_back(path, &report)?;
        report.written = true;
    }
    print_report(args.json, &report, print_words)?;
    Ok(Outcome::Success)
}

/// The joint fit on the config's robot. On return `set`'s predictions are the model's at
/// the fitted offsets, so the report's errors after calibration are the joint fit's.
fn fit_leg_offsets(
    config: &Path,
    poses: &Path,
    set: &mut TipMarkerSet,
    plain: &TipMarkerCalibration,
) -> Result<LegOffsetsReport, CliError> {
    let params = pcr_config::load(config)?.robot.params;
    let config_offsets_m = params.legs.iter().map(|l| l.length_offset_m).collect();
    let robot = pcr_model::Robot::new(params)
        .map_err(|e| CliError::Usage(format!("{}: {e}", config.display())))?;
    let predicted: Vec<Isometry3<f64>> = set.samples.iter().map(|s| s.predicted).collect();
    let mut model = CosseratOffsets::new(robot, &predicted).map_err(|e| in_poses(poses, e))?;
    let fit = calibrate_with_leg_offsets(set, plain, &mut model).map_err(|e| in_poses(poses, e))?;
    for (sample, pose) in set.samples.iter_mut().zip(&fit.predicted) {
        sample.predicted = *pose;
    }
    Ok(LegOffsetsReport {
        fit,
        without_offsets: plain.calibrated,
        config_offsets_m,
    })
}

/// An error in the poses file at `path`: bad usage naming it.
fn in_poses(path: &Path, e: impl std::fmt::Display) -> CliError {
    CliError::Usage(format!("{}: {e}", path.display()))
}

fn print_words(out: &mut impl Write, r: &TipMarkerReport) -> std::io::Result<()> {
    writeln!(
        out,
        "tip marker to end effector (Table 3.5), from {} poses",
        r.after.poses
    )?;
    writeln!(
        out,
        "              theta_x   theta_y   theta_z     x [mm]    y [mm]    z [mm]"
    )?;
    for (name, p) in [
        ("initial", &r.calibration.initial),
        ("calibrated", &r.calibration.calibrated),
    ] {
        let [a, b, c] = p.euler_xyz_rad.map(f64::to_degrees);
        let [x, y, z] = p.position_m.map(|v| v * 1e3);
        writeln!(
            out,
            "{name:<12} {a:>8.2}  {b:>8.2}  {c:>8.2}   {x:>8.2}  {y:>8.2}  {z:>8.2}"
        )?;
    }
    writeln!(out, "pose error      position mean / std / max [mm] (% of 42 mm)   rotation mean / std / max [deg]")?;
    for (name, e) in [("initial", &r.before), ("calibrated", &r.after)] {
        let p = e.position_m;
        let q = e.rotation_rad;
        writeln!(
            out,
            "{name:<12} {:.2} / {:.2} / {:.2} ({:.2} / {:.2} / {:.2} %)       {:.2} / {:.2} / {:.2}",
            p.mean * 1e3,
            p.std * 1e3,
            p.max * 1e3,
            e.position_percent.mean,
            e.position_percent.std,
            e.position_percent.max,
            q.mean.to_degrees(),
            q.std.to_degrees(),
            q.max.to_degrees()
        )?;
    }
    let worst = r
        .poses
        .iter()
        .max_by(|a, b| a.position_m.total_cmp(&b.position_m));
    if let Some(p) = worst {
        writeln!(
            out,
            "largest position error after calibration: {} ({:.2} mm, {:.2} deg)",
            p.label,
            p.position_m * 1e3,
            p.rotation_rad.to_degrees()
        )?;
    }
    if let Some(l) = &r.leg_offsets {
        print_leg_offsets(out, l)?;
    }
    if r.written {
        let offsets = match r.leg_offsets {
            Some(_) => " and [robot.geometry] rod_length_offset_mm",
            None => "",
        };
        writeln!(out, "wrote [robot.markers] ee_in_tip{offsets}")?;
    }
    Ok(())
}

/// The joint fit's offsets with their standard deviations, and `3T4` fitted alone.
fn print_leg_offsets(out: &mut impl Write, l: &LegOffsetsReport) -> std::io::Result<()> {
    let f = &l.fit;
    let um = |v: &[f64]| {
        v.iter()
            .map(|v| format!("{:>6.1}", v * 1e6))
            .collect::<Vec<_>>()
            .join(" ")
    };
    writeln!(out, "rod length offsets [um]   {}", um(&f.leg_offsets_m))?;
    writeln!(
        out,
        "  1 sigma: of each less their mean {}; of their mean {:.1}",
        um(&f.relative_offset_std_m),
        f.common_offset_std_m * 1e6
    )?;
    let [a, b, c] = f.rotation_std_rad.map(f64::to_degrees);
    let [x, y, z] = f.position_std_m.map(|v| v * 1e3);
    writeln!(
        out,
        "3T4 1 sigma: {a:.2}, {b:.2}, {c:.2} deg about its axes; {x:.2}, {y:.2}, {z:.2} mm"
    )?;
    let [a, b, c] = l.without_offsets.euler_xyz_rad.map(f64::to_degrees);
    let [x, y, z] = l.without_offsets.position_m.map(|v| v * 1e3);
    writeln!(
        out,
        "3T4 without offsets {a:>8.2}  {b:>8.2}  {c:>8.2}   {x:>8.2}  {y:>8.2}  {z:>8.2}"
    )
}

/// Sets `[robot.markers] ee_in_tip` to the calibrated `3T4` (mm and degrees to 3
/// decimals) and, after a joint fit, `[robot.geometry] rod_length_offset_mm` to the config's
/// offsets plus the fit's (mm to 4 decimals), keeping every other byte of the file.
fn write_back(path: &Path, report: &TipMarkerReport) -> Result<(), CliError> {
    let calibrated = &report.calibration.calibrated;
    crate::config_edit::rewrite(path, |document, name| {
        if let Some(l) = &report.leg_offsets {
            let geometry = document
                .get_mut("robot")
                .and_then(|r| r.get_mut("geometry"))
                .and_then(toml_edit::Item::as_table_mut)
                .ok_or_else(|| CliError::Usage(format!("{name}: no [robot.geometry] section")))?;
            let offsets_mm = l
                .config_offsets_m
                .iter()
                .zip(&l.fit.leg_offsets_m)
                .map(|(old, fit)| round_to((old + fit) * 1e3, 4));
            crate::config_edit::set_value(
                geometry,
                "rod_length_offset_mm",
                toml_edit::Value::Array(offsets_mm.collect()),
            );
        }
        let markers = document
            .get_mut("robot")
            .and_then(|r| r.get_mut("markers"))
            .and_then(toml_edit::Item::as_table_mut)
            .ok_or_else(|| CliError::Usage(format!("{name}: no [robot.markers] section")))?;
        let array = |values: [f64; 3]| -> toml_edit::Value {
            toml_edit::Value::Array(values.iter().map(|v| round_to(*v, 3)).collect())
        };
        let mut transform = toml_edit::InlineTable::new();
        transform.insert("position_mm", array(calibrated.position_m.map(|v| v * 1e3)));
        transform.insert(
            "euler_xyz_deg",
            array(calibrated.euler_xyz_rad.map(f64::to_degrees)),
        );
        crate::config_edit::set_value(
            markers,
            "ee_in_tip",
            toml_edit::Value::InlineTable(transform),
        );
        Ok(())
    })
}

/// `x,y,z,theta_x,theta_y,theta_z` in mm and degrees.
fn parse_euler(text: &str) -> Result<EulerPose, String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>().map_err(|e| format!("{v:?}: {e}")))
        .collect::<Result<_, _>>()?;
    let [x, y, z, a, b, c] = values.as_slice() else {
        return Err(format!(
            "expected x,y,z,theta_x,theta_y,theta_z (6 numbers), got {}",
            values.len()
        ));
    };
    if values.iter().any(|v| !v.is_finite()) {
        return Err("every value must be a finite number".into());
    }
    Ok(EulerPose {
        position_m: [x * 1e-3, y * 1e-3, z * 1e-3],
        euler_xyz_rad: [a.to_radians(), b.to_radians(), c.to_radians()],
    })
}

/// Each pose's label (its row number when it has none) and its sample.
pub(crate) fn read_poses(path: &Path) -> Result<(Vec<String>, Vec<MarkerSample>), CliError> {
    let rows: Vec<PoseRow> = read_rows(path)?;
    for (k, row) in rows.iter().enumerate() {
        row.check()
            .map_err(|e| CliError::Usage(format!("{}: row {}: {e}", path.display(), k + 1)))?;
    }
    let labels = rows
        .iter()
        .enumerate()
        .map(|(k, r)| r.label.clone().unwrap_or_else(|| format!("row {}", k + 1)))
        .collect();
    Ok((labels, rows.iter().map(PoseRow::sample).collect()))
}
