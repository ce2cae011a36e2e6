//! `pcr workspace`: the reachable and strain-limited workspace of a configured robot by a
//! sweep of its actuation space (seed Sec. 3.8.3), and `pcr workspace merge` of the parts
//! of a sharded sweep. The sweep itself is `pcr-workspace`; this module reads the
//! arguments, reports (mm, N at this edge) and writes the files.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nalgebra::UnitQuaternion;
use nalgebra::{Vector3, Vector6};
use pcr_model::Robot;
use pcr_teleop::settings::GateSettings;
use pcr_workspace::dexterity::{self, DexteritySettings, Hub, Pose};
use pcr_workspace::{plot, Part, PoseRecord, Shard, SweepSpec};
use serde::Serialize;

use crate::{CliError, Outcome};

/// The largest grid swept (16^6 is the documented cluster sweep).
const MAX_SAMPLES: u64 = 1 << 32;

/// Arguments of `pcr workspace` (a sweep) or `pcr workspace merge`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct WorkspaceArgs {
    /// `merge`: combine the part files of a sharded sweep.
    #[command(subcommand)]
    pub command: Option<WorkspaceCommand>,
    /// The sweep (when no subcommand is given).
    #[command(flatten)]
    pub sweep: SweepArgs,
}

/// Subcommands of `pcr workspace`.
#[derive(Debug, clap::Subcommand)]
pub enum WorkspaceCommand {
    /// Merge the part files of `pcr workspace --shard K/N` runs into the whole sweep's
    /// summary (every part of one sweep, each once).
    Merge(MergeArgs),
    /// The dexterity map (seed Fig. 3.14 d) of a sweep's `poses.csv`, without solving
    /// again.
    Dexterity(DexterityArgs),
}

/// Arguments of `pcr workspace dexterity`.
#[derive(Debug, clap::Args)]
pub struct DexterityArgs {
    /// The `poses.csv` a sweep wrote with `--out`.
    pub poses: PathBuf,
    /// Write `dexterity.csv` and `dexterity.png` here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object (the map's summary) as the last line of stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of a sweep.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// Robot configuration file (config/*.toml); its `[teleop.gate] strain_limit` (2.5 %
    /// without one) is the strain limit of `strain_limited_volume_mm3`.
    #[arg(long, required = true)]
    pub config: Option<PathBuf>,
    /// Equally spaced positions per leg over its stroke, ends included (>= 2).
    #[arg(long = "per-leg", default_value_t = 8)]
    pub per_leg: usize,
    /// Constant tip wrench `Fx,Fy,Fz,Mx,My,Mz` in N and N*m, global frame, at the
    /// end-effector centroid (the seed's loaded workspace: 1,0,0,0,0,0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
    pub wrench: Option<Vec<f64>>,
    /// More strain limits to report the strain-limited volume at, fractions (0.01 = 1 %).
    #[arg(long = "strain-limit", value_delimiter = ',', num_args = 1)]
    pub strain_limit: Vec<f64>,
    /// Voxel edge of the volumes, mm (default: 1/40 of the nominal length).
    #[arg(long = "voxel-mm")]
    pub voxel_mm: Option<f64>,
    /// Write the per-pose CSV, the summary and the plots here (and the part file, with
    /// --shard; the current directory without --out).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Sweep only part K of N (0 <= K < N) of the sample order and write a part file
    /// for `pcr workspace merge`.
    #[arg(long)]
    pub shard: Option<Shard>,
    /// Print one JSON object (the summary) as the last line of stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `pcr workspace merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Part files (`workspace-part-K-of-N.json`).
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// Write the summary and the plots (of the occupied voxels) here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object (the summary) as the last line of stdout.
    #[arg(long)]
    pub json: bool,
}

/// A strain limit and the strain-limited volume there, mm^3.
#[derive(Debug, Serialize)]
struct LimitReport {
    strain_limit: f64,
    strain_limited_volume_mm3: f64,
    strain_limited_volume_error_mm3: f64,
    strain_limited_volume_half_voxel_mm3: f64,
    strain_limited_volume_double_voxel_mm3: f64,
}

/// The summary as printed (`--json`) and written (`summary.json`).
#[derive(Debug, Serialize)]
struct Report {
    robot: String,
    per_leg: usize,
    shard: String,
    wrench: [f64; 6],
    poses: u64,
    converged: u64,
    subdivided: u64,
    unstable: u64,
    failed: std::collections::BTreeMap<String, u64>,
    seconds: f64,
    voxel_mm: f64,
    reachable_volume_mm3: f64,
    reachable_volume_error_mm3: f64,
    reachable_volume_half_voxel_mm3: f64,
    reachable_volume_double_voxel_mm3: f64,
    strain_limit: f64,
    strain_limited_volume_mm3: f64,
    strain_limited_volume_error_mm3: f64,
    other_strain_limits: Vec<LimitReport>,
    max_strain: f64,
    max_actuator_force_n: f64,
    mean_actuator_force_n: f64,
    mean_pose_max_actuator_force_n: f64,
    centroid_mm: [f64; 3],
    /// The dexterity map's summary (sweeps that keep their poses: `--out`).
    #[serde(skip_serializing_if = "Option::is_none")]
    dexterity: Option<DexterityReport>,
}

/// The dexterity map in numbers (docs/workspace.md: hubs 1 mm apart, clusters within 1 mm).
#[derive(Debug, PartialEq, Serialize)]
struct DexterityReport {
    hubs: usize,
    max_diameter_deg: f64,
    mean_diameter_deg: f64,
    mean_twist_range_deg: f64,
}

/// Runs `pcr workspace` or `pcr workspace merge`.
pub fn run(args: &WorkspaceArgs) -> Result<Outcome, CliError> {
    match &args.command {
        Some(WorkspaceCommand::Merge(merge)) => run_merge(merge),
        Some(WorkspaceCommand::Dexterity(args)) => run_dexterity(args),
        None => run_sweep(&args.sweep),
    }
}

fn run_sweep(args: &SweepArgs) -> Result<Outcome, CliError> {
    let Some(config_path) = &args.config else {
        return Err(CliError::Usage("--config: required".into()));
    };
    let config = pcr_config::load(config_path)?;
    let configured_limit = config
        .session
        .as_ref()
        .map_or_else(GateSettings::default, |s| s.teleop.gate)
        .strain_limit;
    let limits = strain_limits(configured_limit, &args.strain_limit)?;
    let robot = Robot::new(config.robot.params).map_err(|e| CliError::Usage(e.to_string()))?;
    let spec = sweep_spec(args, config.robot.name, robot)?;
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let keep_records = args.out.is_some();
    let started = Instant::now();
    let output = {
        let bar = progress_bar(shard_samples(&spec, shard));
        let output = spec.run(shard, keep_records, &|n| bar.inc(n));
        bar.finish_and_clear();
        output.map_err(|e| CliError::Usage(format!("{}: {e}", config_path.display())))?
    };
    let seconds = started.elapsed().as_secs_f64();
    let part = Part::of(&spec, &limits, &output, seconds);
    let mut report = report_of(&part);
    let hubs = args.out.as_ref().map(|_| dexterity_hubs(&output.records));
    report.dexterity = hubs.as_deref().map(dexterity_report);
    if let Some(shard) = args.shard {
        let dir = args.out.clone().unwrap_or_else(|| PathBuf::from("."));
        let name = format!("workspace-part-{}-of-{}.json", shard.index, shard.count);
        write_json(&dir, &name, &part)?;
    }
    if let Some(dir) = &args.out {
        write_poses_csv(dir, &output.records)?;
        let points: Vec<(Vector3<f64>, f64)> = (output.records.iter())
            .filter(|r| !r.strain.is_empty())
            .map(|r| (r.position_m, r.max_strain()))
            .collect();
        write_outputs(dir, &part, &report, &points)?;
        if let (Some(hubs), Some(dexterity)) = (&hubs, &report.dexterity) {
            write_dexterity(dir, &part.sweep.robot, hubs, dexterity)?;
        }
    }
    print_report(&report, args.json)?;
    Ok(Outcome::Success)
}

fn run_merge(args: &MergeArgs) -> Result<Outcome, CliError> {
    let parts = args
        .parts
        .iter()
        .map(|path| read_part(path))
        .collect::<Result<Vec<Part>, CliError>>()?;
    let merged = Part::merge(&parts).map_err(|e| CliError::Usage(e.to_string()))?;
    let report = report_of(&merged);
    if let Some(dir) = &args.out {
        let points: Vec<(Vector3<f64>, f64)> = merged.summary.voxel_centres().collect();
        write_outputs(dir, &merged, &report, &points)?;
    }
    print_report(&report, args.json)?;
    Ok(Outcome::Success)
}

fn run_dexterity(args: &DexterityArgs) -> Result<Outcome, CliError> {
    let poses = read_poses_csv(&args.poses)?;
    let hubs = map_dexterity(&poses);
    let report = dexterity_report(&hubs);
    if let Some(dir) = &args.out {
        create_dir(dir)?;
        let robot = args.poses.display().to_string();
        write_dexterity(dir, &robot, &hubs, &report)?;
    }
    crate::print_report(args.json, &report, |out, d| {
        writeln!(
            out,
            "dexterity of {} reached poses: {} hubs, orientation range in every direction max {:.1} deg, mean {:.1} deg; twist range mean {:.1} deg",
            poses.len(), d.hubs, d.max_diameter_deg, d.mean_diameter_deg, d.mean_twist_range_deg
        )
    })?;
    Ok(Outcome::Success)
}

/// The columns of `poses.csv` a pose is read from: position, mm; rotation vector, deg.
const POSE_COLUMNS: [&str; 6] = ["x_mm", "y_mm", "z_mm", "rx_deg", "ry_deg", "rz_deg"];

/// The reached poses (position, orientation) of a sweep's `poses.csv`: the rows with a
/// position (the others were not reached).
fn read_poses_csv(path: &Path) -> Result<Vec<Pose>, CliError> {
    let shown = path.display().to_string();
    let mut reader = csv::Reader::from_reader(crate::input_file::open_regular(path, None)?);
    let headers = reader
        .headers()
        .map_err(|e| CliError::Usage(format!("{shown}: {e}")))?
        .clone();
    let column = |name: &str| {
        headers.iter().position(|h| h == name).ok_or_else(|| {
            CliError::Usage(format!(
                "{shown}: no column {name:?}: not a poses.csv of `pcr workspace --out`"
            ))
        })
    };
    let columns = POSE_COLUMNS.map(column);
    let mut indices = [0; 6];
    for (index, found) in indices.iter_mut().zip(columns) {
        *index = found?;
    }
    let mut poses = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let line = row + 2;
        let bad = |message: String| CliError::BatchLine {
            path: shown.clone(),
            line,
            message,
        };
        let record = record.map_err(|e| bad(e.to_string()))?;
        let fields = indices.map(|i| record.get(i).unwrap_or(""));
        if fields.iter().all(|f| f.is_empty()) {
            continue;
        }
        let mut values = [0.0; 6];
        for ((value, field), name) in values.iter_mut().zip(fields).zip(POSE_COLUMNS) {
            *value = field
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("{name}: {field:?} is not a finite number")))?;
        }
        let position = Vector3::new(values[0], values[1], values[2]) * 1e-3;
        let rotation_deg = [values[3], values[4], values[5]];
        pcr_model::check_rotation_vector_deg(rotation_deg).map_err(|e| bad(e.to_string()))?;
        let rotation = Vector3::from(rotation_deg).map(f64::to_radians);
        poses.push((position, UnitQuaternion::from_scaled_axis(rotation)));
    }
    Ok(poses)
}

/// The configured limit first, then the extra ones; each in (0, 1).
fn strain_limits(configured: f64, extra: &[f64]) -> Result<Vec<f64>, CliError> {
    if let Some(bad) = extra.iter().find(|s| !(**s > 0.0 && **s < 1.0)) {
        return Err(CliError::Usage(format!(
            "--strain-limit: {bad} is not a strain between 0 and 1 (0.01 = 1 %)"
        )));
    }
    Ok(std::iter::once(configured)
        .chain(extra.iter().copied())
        .collect())
}

fn sweep_spec(args: &SweepArgs, name: String, robot: Robot) -> Result<SweepSpec, CliError> {
    let usage = |message: String| Err(CliError::Usage(message));
    if args.per_leg < 2 {
        return usage(format!(
            "--per-leg: {} is fewer than 2 positions",
            args.per_leg
        ));
    }
    let mut spec = SweepSpec::new(name, robot, args.per_leg);
    if spec.samples().is_none_or(|n| n > MAX_SAMPLES) {
        return usage(format!(
            "--per-leg: {}^{} samples is more than {MAX_SAMPLES}",
            args.per_leg,
            spec.robot.leg_count()
        ));
    }
    if let Some(w) = &args.wrench {
        if w.len() != 6 || w.iter().any(|x| !x.is_finite()) {
            return usage(format!(
                "--wrench: expected 6 finite numbers Fx,Fy,Fz,Mx,My,Mz, got {w:?}"
            ));
        }
        spec.wrench = Vector6::from_column_slice(w);
    }
    if let Some(mm) = args.voxel_mm {
        if let Err(e) = pcr_workspace::check_voxel_edge(mm * 1e-3) {
            return usage(format!("--voxel-mm: {e}"));
        }
        spec.voxel_edge_m = mm * 1e-3;
    }
    Ok(spec)
}

fn shard_samples(spec: &SweepSpec, shard: Shard) -> u64 {
    spec.samples_in(&shard.blocks(spec.grid().blocks()))
}

/// A progress bar on stderr, hidden when stderr is not a terminal.
fn progress_bar(samples: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(samples), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} poses  {per_sec}  eta {eta}")
    {
        bar.set_style(style);
    }
    bar
}

fn report_of(part: &Part) -> Report {
    let s = &part.summary;
    let id = &part.sweep;
    let mm3 = 1e9;
    let volumes = |limit: f64| s.volumes(limit);
    let configured = id.strain_limits.first().copied().unwrap_or(0.025);
    let at = volumes(configured);
    let limit_report = |limit: f64| {
        let v = volumes(limit).strain_limited;
        LimitReport {
            strain_limit: limit,
            strain_limited_volume_mm3: v.m3 * mm3,
            strain_limited_volume_error_mm3: v.error_m3() * mm3,
            strain_limited_volume_half_voxel_mm3: v.half_edge_m3 * mm3,
            strain_limited_volume_double_voxel_mm3: v.double_edge_m3 * mm3,
        }
    };
    let whole = part.first_block == 0 && part.end_block == id.blocks;
    Report {
        robot: id.robot.clone(),
        per_leg: id.per_leg,
        shard: if whole {
            "whole".into()
        } else {
            format!(
                "blocks {}..{} of {}",
                part.first_block, part.end_block, id.blocks
            )
        },
        wrench: id.wrench,
        poses: s.poses,
        converged: s.converged,
        subdivided: s.subdivided,
        unstable: s.unstable,
        failed: s.failures.clone(),
        seconds: part.seconds,
        voxel_mm: id.voxel_edge_m * 1e3,
        reachable_volume_mm3: at.reachable.m3 * mm3,
        reachable_volume_error_mm3: at.reachable.error_m3() * mm3,
        reachable_volume_half_voxel_mm3: at.reachable.half_edge_m3 * mm3,
        reachable_volume_double_voxel_mm3: at.reachable.double_edge_m3 * mm3,
        strain_limit: configured,
        strain_limited_volume_mm3: at.strain_limited.m3 * mm3,
        strain_limited_volume_error_mm3: at.strain_limited.error_m3() * mm3,
        other_strain_limits: id
            .strain_limits
            .iter()
            .skip(1)
            .map(|l| limit_report(*l))
            .collect(),
        max_strain: s.max_strain,
        max_actuator_force_n: s.max_actuator_force_n,
        mean_actuator_force_n: s.mean_actuator_force_n(),
        mean_pose_max_actuator_force_n: s.mean_pose_max_force_n(),
        centroid_mm: (s.centroid_m() * 1e3).into(),
        dexterity: None,
    }
}

/// The dexterity at every hub of the reached poses of `records` (the same poses a
/// `poses.csv` holds, so `pcr workspace dexterity` of it gives the same map).
fn dexterity_hubs(records: &[PoseRecord]) -> Vec<Hub> {
    let poses: Vec<Pose> = (records.iter())
        .filter(|r| r.status.reached())
        .map(|r| {
            (
                r.position_m,
                UnitQuaternion::from_scaled_axis(r.rotation_vector_rad),
            )
        })
        .collect();
    map_dexterity(&poses)
}

/// The dexterity at every hub of `poses`, with a progress bar on a terminal.
fn map_dexterity(poses: &[Pose]) -> Vec<Hub> {
    let settings = DexteritySettings::default();
    let bar = progress_bar(dexterity::hub_count(poses, &settings) as u64);
    let hubs = dexterity::hubs(poses, &settings, &|n| bar.inc(n));
    bar.finish_and_clear();
    hubs
}

fn dexterity_report(hubs: &[Hub]) -> DexterityReport {
    let n = hubs.len().max(1) as f64;
    // Folded from +0: an empty `sum` of floats is -0, which JSON would print as -0.0.
    let deg = |f: &dyn Fn(&Hub) -> f64| hubs.iter().map(f).fold(0.0, |sum, x| sum + x) / n;
    DexterityReport {
        hubs: hubs.len(),
        max_diameter_deg: hubs
            .iter()
            .map(|h| h.diameter_rad.to_degrees())
            .fold(0.0, f64::max),
        mean_diameter_deg: deg(&|h| h.diameter_rad.to_degrees()),
        mean_twist_range_deg: deg(&|h| h.twist_range_rad.to_degrees()),
    }
}

/// `dexterity.csv` (a row per hub) and `dexterity.png` (the map, seed Fig. 3.14 d).
fn write_dexterity(
    dir: &Path,
    robot: &str,
    hubs: &[Hub],
    report: &DexterityReport,
) -> Result<(), CliError> {
    let path = dir.join("dexterity.csv");
    let csv_error = |e: csv::Error| CliError::Usage(format!("{}: {e}", path.display()));
    let mut writer = csv::Writer::from_path(&path).map_err(csv_error)?;
    writer
        .write_record([
            "x_mm",
            "y_mm",
            "z_mm",
            "poses",
            "diameter_deg",
            "twist_range_deg",
        ])
        .map_err(csv_error)?;
    for hub in hubs {
        let p = hub.position_m * 1e3;
        let row = [
            p.x,
            p.y,
            p.z,
            hub.poses as f64,
            hub.diameter_rad.to_degrees(),
            hub.twist_range_rad.to_degrees(),
        ];
        writer
            .write_record(row.map(|x| format!("{x}")))
            .map_err(csv_error)?;
    }
    writer.flush()?;
    let points: Vec<(Vector3<f64>, f64)> = hubs
        .iter()
        .map(|h| (h.position_m, h.diameter_rad.to_degrees()))
        .collect();
    let scale = plot::Scale {
        caption: "dexterity",
        axis: "orientation range in every direction (deg)",
        top: report.max_diameter_deg,
        highest_on_top: true,
        dot_px: 2,
    };
    let title =
        format!("{robot}: dexterity over the workspace (hubs 1 mm apart, poses within 1 mm)");
    plot::map(&dir.join("dexterity.png"), &title, &points, &scale)
        .map_err(|e| CliError::Usage(e.to_string()))
}

fn print_report(report: &Report, json: bool) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    if json {
        let line = serde_json::to_string(report).map_err(std::io::Error::other)?;
        writeln!(out, "{line}")?;
        return Ok(());
    }
    let r = report;
    writeln!(
        out,
        "workspace of {} ({}^6 samples, {}), wrench {:?} N, N*m",
        r.robot, r.per_leg, r.shard, r.wrench
    )?;
    writeln!(
        out,
        "  poses {}  converged {} ({} in smaller steps, {} not stable with the actuators held)  not reached {:?}  in {:.2} s",
        r.poses, r.converged, r.subdivided, r.unstable, r.failed, r.seconds
    )?;
    writeln!(
        out,
        "  reachable volume       {:9.0} mm^3 +- {:.0} (voxels of {:.3} mm)",
        r.reachable_volume_mm3, r.reachable_volume_error_mm3, r.voxel_mm
    )?;
    writeln!(
        out,
        "  strain <= {:5.2} %      {:9.0} mm^3 +- {:.0}",
        r.strain_limit * 100.0,
        r.strain_limited_volume_mm3,
        r.strain_limited_volume_error_mm3
    )?;
    for l in &r.other_strain_limits {
        writeln!(
            out,
            "  strain <= {:5.2} %      {:9.0} mm^3 +- {:.0}",
            l.strain_limit * 100.0,
            l.strain_limited_volume_mm3,
            l.strain_limited_volume_error_mm3
        )?;
    }
    writeln!(out, "  max strain {:.2} %   actuator force max {:.2} N, mean {:.2} N (mean of each pose's max {:.2} N)", r.max_strain * 100.0, r.max_actuator_force_n, r.mean_actuator_force_n, r.mean_pose_max_actuator_force_n)?;
    writeln!(out, "  centroid {:.3?} mm", r.centroid_mm)?;
    if let Some(d) = &r.dexterity {
        writeln!(
            out,
            "  dexterity  {} hubs, orientation range in every direction max {:.1} deg, mean {:.1} deg; twist range mean {:.1} deg",
            d.hubs, d.max_diameter_deg, d.mean_diameter_deg, d.mean_twist_range_deg
        )?;
    }
    Ok(())
}

fn read_part(path: &Path) -> Result<Part, CliError> {
    let file = crate::input_file::open_regular(path, None)?;
    serde_json::from_reader(std::io::BufReader::new(file))
        .map_err(|e| CliError::Usage(format!("{}: not a part file: {e}", path.display())))
}

fn create_dir(dir: &Path) -> Result<(), CliError> {
    std::fs::create_dir_all(dir).map_err(|source| CliError::Read {
        path: dir.display().to_string(),
        source,
    })
}

fn write_json(dir: &Path, name: &str, value: &impl Serialize) -> Result<(), CliError> {
    create_dir(dir)?;
    let text = serde_json::to_string(value).map_err(std::io::Error::other)?;
    std::fs::write(dir.join(name), text)?;
    Ok(())
}

/// `summary.json` and the plots: reachable and strain-limited clouds (`loaded-` ones
/// under a wrench).
fn write_outputs(
    dir: &Path,
    part: &Part,
    report: &Report,
    points: &[(Vector3<f64>, f64)],
) -> Result<(), CliError> {
    write_json(dir, "summary.json", report)?;
    let w = part.sweep.wrench;
    let loaded = w.iter().any(|x| *x != 0.0);
    let (prefix, load) = if loaded {
        (
            "loaded-",
            format!(", tip load F = ({}, {}, {}) N", w[0], w[1], w[2]),
        )
    } else {
        ("", String::new())
    };
    let title = |kind: &str| {
        format!(
            "{}: {kind} workspace{load}, colour = max leg strain",
            part.sweep.robot
        )
    };
    let plot = |name: &str, title: String, cloud: &[(Vector3<f64>, f64)]| {
        plot::cloud(&dir.join(name), &title, cloud, report.max_strain)
            .map_err(|e| CliError::Usage(e.to_string()))
    };
    plot(
        &format!("{prefix}reachable.png"),
        title("reachable"),
        points,
    )?;
    let limit = report.strain_limit;
    let limited: Vec<(Vector3<f64>, f64)> = points
        .iter()
        .copied()
        .filter(|(_, s)| *s <= limit)
        .collect();
    let limited_title = title(&format!("strain-limited ({:.1} %)", limit * 100.0));
    plot(
        &format!("{prefix}strain-limited.png"),
        limited_title,
        &limited,
    )
}

fn write_poses_csv(dir: &Path, records: &[PoseRecord]) -> Result<(), CliError> {
    create_dir(dir)?;
    let path = dir.join("poses.csv");
    let csv_error = |e: csv::Error| CliError::Usage(format!("{}: {e}", path.display()));
    let mut writer = csv::Writer::from_path(&path).map_err(csv_error)?;
    let legs = records.first().map_or(0, |r| r.q_m.len());
    let mut header = vec!["sample".to_owned(), "status".to_owned()];
    header.extend((0..legs).map(|i| format!("q{i}_mm")));
    header.extend(POSE_COLUMNS.map(String::from));
    header.extend((0..legs).map(|i| format!("strain{i}")));
    header.extend((0..legs).map(|i| format!("tau{i}_n")));
    header.push("max_strain".into());
    header.push("stable".into());
    writer.write_record(&header).map_err(csv_error)?;
    for r in records {
        writer.write_record(csv_row(r, legs)).map_err(csv_error)?;
    }
    writer.flush()?;
    Ok(())
}

fn csv_row(r: &PoseRecord, legs: usize) -> Vec<String> {
    let number = |x: f64| {
        if x.is_finite() {
            format!("{x}")
        } else {
            String::new()
        }
    };
    let mut row = vec![r.sample.to_string(), r.status.name().to_owned()];
    row.extend(r.q_m.iter().map(|q| number(q * 1e3)));
    row.extend(r.position_m.iter().map(|x| number(x * 1e3)));
    row.extend(r.rotation_vector_rad.iter().map(|a| number(a.to_degrees())));
    let or_blank = |v: &[f64], i: usize| v.get(i).map_or(String::new(), |x| number(*x));
    row.extend((0..legs).map(|i| or_blank(&r.strain, i)));
    row.extend((0..legs).map(|i| or_blank(&r.tau_n, i)));
    row.push(number(r.max_strain()));
    row.push(r.stable.to_string());
    row
}
