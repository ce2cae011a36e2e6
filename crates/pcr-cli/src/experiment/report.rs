//! `pcr experiment report accuracy|repeatability --poses P.csv --config S`: the seed's
//! tables from an experiment's poses file (Sec. 3.8.4). Each row's sensed end-effector
//! pose is `1T2 (tT2)^-1 tT3 3T4`, with `1T2` and `3T4` from the config's
//! `[robot.markers]` (after `pcr calibrate tip-marker --write`).
//!
//! - `accuracy` (Tables 3.7 and 3.8): each sensed pose against the pose the model
//!   commanded; mean, maximum, minimum and standard deviation of the position error (mm
//!   and % of the 42 mm home length) and of the rotation error (deg). Run the playlist
//!   once per model (`[teleop] ik_model`, `[robot]` torsion) for the two tables.
//! - `repeatability` (Table 3.6): every pose measured more than once (a reference such
//!   as home, returned to after each excursion), each measurement against the one
//!   before it; RMS and maximum per reference.

use std::io::Write;
use std::path::PathBuf;

use pcr_analysis::tip_marker::{
    ErrorStats, MarkerSample, PoseError, PoseErrorStats, TipMarkerSet, SEED_NOMINAL_LENGTH_M,
};
use serde::Serialize;

use crate::calibrate::tip_marker::read_poses;
use crate::{print_report, CliError, Outcome};

/// Arguments of `pcr experiment report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Which table.
    #[arg(value_enum)]
    table: Table,
    /// The poses file an experiment wrote.
    #[arg(long)]
    poses: PathBuf,
    /// The robot (or session) file whose `[robot.markers]` give `1T2` and `3T4`.
    #[arg(long)]
    config: PathBuf,
    /// Print one JSON object instead of words.
    #[arg(long)]
    json: bool,
}

/// The seed's tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Table {
    /// Sensed against commanded poses (Tables 3.7, 3.8).
    Accuracy,
    /// Repeated measurements of the same pose (Table 3.6).
    Repeatability,
}

/// One group of errors with its statistics.
#[derive(Debug, Serialize)]
struct Group {
    /// `all` for accuracy, the reference pose's label for repeatability.
    label: String,
    /// The statistics (SI: m, rad; position also in % of 42 mm).
    stats: PoseErrorStats,
    /// The label of the largest position error.
    worst: String,
}

/// Runs `pcr experiment report`.
pub fn run(args: &ReportArgs) -> Result<Outcome, CliError> {
    let markers = pcr_config::load(&args.config)?
        .robot
        .markers
        .ok_or_else(|| {
            CliError::Usage(format!(
                "{}: no [robot.markers] section (1T2 and 3T4)",
                args.config.display()
            ))
        })?;
    let (labels, samples) = read_poses(&args.poses)?;
    if samples.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: no poses",
            args.poses.display()
        )));
    }
    let set = TipMarkerSet {
        base_marker_in_robot: markers.base_in_robot.isometry(),
        characteristic_length_m: markers.characteristic_length_m,
        samples: Vec::new(),
    };
    let tip_to_ee = markers.ee_in_tip.isometry();
    let sensed = |s: &MarkerSample| set.sensed(s, &tip_to_ee);
    let groups = match args.table {
        Table::Accuracy => {
            let errors: Vec<_> = samples
                .iter()
                .map(|s| PoseError::between(&sensed(s), &s.predicted))
                .collect();
            vec![group("all", &errors, &labels)]
        }
        Table::Repeatability => repeatability(&labels, &samples, sensed),
    };
    if groups.is_empty() {
        return Err(CliError::Usage(format!(
            "{}: no pose is measured twice: nothing to compare",
            args.poses.display()
        )));
    }
    print_report(args.json, &groups, |out, groups| match args.table {
        Table::Accuracy => print_accuracy(out, &groups[0]),
        Table::Repeatability => print_repeatability(out, groups),
    })?;
    Ok(Outcome::Success)
}

/// For each label measured more than once (in order of first appearance), each
/// measurement's sensed pose against the previous one of the same label.
fn repeatability(
    labels: &[String],
    samples: &[MarkerSample],
    sensed: impl Fn(&MarkerSample) -> nalgebra::Isometry3<f64>,
) -> Vec<Group> {
    let mut order: Vec<&String> = Vec::new();
    for label in labels {
        if !order.contains(&label) {
            order.push(label);
        }
    }
    order
        .into_iter()
        .filter_map(|label| {
            let poses: Vec<_> = labels
                .iter()
                .zip(samples)
                .filter(|(l, _)| *l == label)
                .map(|(_, s)| sensed(s))
                .collect();
            let errors: Vec<_> = poses
                .windows(2)
                .map(|pair| PoseError::between(&pair[1], &pair[0]))
                .collect();
            let names = vec![label.clone(); errors.len()];
            (!errors.is_empty()).then(|| group(label, &errors, &names))
        })
        .collect()
}

fn group(label: &str, errors: &[PoseError], labels: &[String]) -> Group {
    let worst = errors
        .iter()
        .zip(labels)
        .max_by(|a, b| a.0.position_m.total_cmp(&b.0.position_m))
        .map_or_else(String::new, |(_, l)| l.clone());
    Group {
        label: label.to_owned(),
        stats: PoseErrorStats::of(errors, SEED_NOMINAL_LENGTH_M),
        worst,
    }
}

fn print_accuracy(out: &mut impl Write, g: &Group) -> std::io::Result<()> {
    let s = &g.stats;
    writeln!(
        out,
        "end-effector pose error (Tables 3.7, 3.8), {} poses",
        s.poses
    )?;
    writeln!(out, "statistic   position [mm]   % error   angle [deg]")?;
    let row = |f: fn(&ErrorStats) -> f64| {
        (
            f(&s.position_m) * 1e3,
            f(&s.position_percent),
            f(&s.rotation_rad).to_degrees(),
        )
    };
    for (name, (p, pct, a)) in [
        ("Mean", row(|e| e.mean)),
        ("Max.", row(|e| e.max)),
        ("Min.", row(|e| e.min)),
        ("Std. dev.", row(|e| e.std)),
    ] {
        writeln!(out, "{name:<11} {p:>13.2}   {pct:>7.2}   {a:>11.2}")?;
    }
    writeln!(out, "largest position error: {}", g.worst)
}

fn print_repeatability(out: &mut impl Write, groups: &[Group]) -> std::io::Result<()> {
    writeln!(
        out,
        "repeatability error of the end-effector pose (Table 3.6)"
    )?;
    writeln!(
        out,
        "reference        returns   RMS pos. [mm] (%)   max pos. [mm] (%)   RMS rot. [deg]   max rot. [deg]"
    )?;
    for g in groups {
        let s = &g.stats;
        writeln!(
            out,
            "{:<16} {:>7}   {:>7.2} ({:>5.2})     {:>7.2} ({:>5.2})     {:>14.2}   {:>14.2}",
            g.label,
            s.poses,
            s.position_m.rms * 1e3,
            s.position_percent.rms,
            s.position_m.max * 1e3,
            s.position_percent.max,
            s.rotation_rad.rms.to_degrees(),
            s.rotation_rad.max.to_degrees(),
        )?;
    }
    Ok(())
}
