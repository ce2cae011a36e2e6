//! `pcr motion-limits`: how far the end effector goes from home in each pure translation,
//! pure rotation and bend with every tube within the strain limit (seed Sec. 3.8.3).

use std::io::Write;
use std::path::PathBuf;

use pcr_analysis::motion_limits::{LimitSettings, MotionLimits, RayLimit, Stop, MAX_STEPS_PER_RAY};
use pcr_model::scenario::cold_forward;
use pcr_model::Robot;
use pcr_teleop::settings::GateSettings;
use pcr_teleop::settings_error::Shown;
use serde::Serialize;

use crate::limits::MM;
use crate::{CliError, Outcome};

/// Arguments of `pcr motion-limits`.
#[derive(Debug, clap::Args)]
pub struct MotionLimitsArgs {
    /// Robot configuration file (config/*.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// The strain limit (a fraction: 0.025 = 2.5 %); default the session's
    /// `[teleop.gate] strain_limit`, 2.5 % for a file without `[teleop]`.
    #[arg(long = "strain-limit")]
    pub strain_limit: Option<f64>,
    /// Step along the translations, mm (default 1/200 of the nominal length).
    #[arg(long = "step-mm")]
    pub step_mm: Option<f64>,
    /// Step along the rotations and bends, deg.
    #[arg(long = "step-deg", default_value_t = 0.5)]
    pub step_deg: f64,
    /// Print one JSON object (SI units) as the last line instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// What `--json` prints.
#[derive(Debug, Serialize)]
struct Report {
    robot: String,
    strain_limit: f64,
    step_m: f64,
    step_rad: f64,
    /// The home the rays start from: end-effector position, m.
    home_m: [f64; 3],
    /// One per motion and direction; `extent` in m for translations, rad otherwise.
    limits: Vec<RayLimit>,
}

/// Runs `pcr motion-limits`.
pub fn run(args: &MotionLimitsArgs) -> Result<Outcome, CliError> {
    let config = pcr_config::load(&args.config)?;
    let in_file = |e: String| CliError::Usage(format!("{}: {e}", args.config.display()));
    let configured = config
        .session
        .as_ref()
        .map_or_else(GateSettings::default, |s| s.teleop.gate)
        .strain_limit;
    let robot = Robot::new(config.robot.params).map_err(|e| in_file(e.to_string()))?;
    let settings = settings(args, &robot, configured)?;
    let (home, _) = cold_forward(&robot, &vec![0.0; robot.leg_count()])
        .map_err(|e| in_file(format!("home (q = 0) does not solve: {:?}", e.kind)))?;
    let home_m = home.pose.translation.vector.into();
    let limits = MotionLimits::new(robot, home, settings).all();
    let report = Report {
        robot: config.robot.name,
        strain_limit: settings.strain_limit,
        step_m: settings.step_m,
        step_rad: settings.step_rad,
        home_m,
        limits,
    };
    crate::print_report(args.json, &report, print_table)?;
    Ok(Outcome::Success)
}

/// The ray settings from the flags, each checked.
fn settings(
    args: &MotionLimitsArgs,
    robot: &Robot,
    configured: f64,
) -> Result<LimitSettings, CliError> {
    let strain_limit = args.strain_limit.unwrap_or(configured);
    if !(strain_limit > 0.0 && strain_limit < 1.0) {
        return Err(CliError::Usage(format!(
            "--strain-limit: {} is not a strain between 0 and 1 (0.025 = 2.5 %)",
            Shown(strain_limit)
        )));
    }
    let mut settings = LimitSettings::for_robot(robot, strain_limit);
    let steps = f64::from(MAX_STEPS_PER_RAY);
    if let Some(mm) = args.step_mm {
        let (finest, coarsest) = (settings.max_m / steps / MM, settings.max_m / 10.0 / MM);
        if !(mm >= finest && mm <= coarsest) {
            return Err(CliError::Usage(format!(
                "--step-mm: {} is not a step in [{finest:.4}, {coarsest:.1}] mm (a tenth of the \
                 nominal length, down to {MAX_STEPS_PER_RAY} steps to it)",
                Shown(mm)
            )));
        }
        settings.step_m = mm * MM;
    }
    let finest_deg = settings.max_rad.to_degrees() / steps;
    if !(args.step_deg >= finest_deg && args.step_deg <= 10.0) {
        return Err(CliError::Usage(format!(
            "--step-deg: {} is not a step in [{finest_deg:.3}, 10] deg ({MAX_STEPS_PER_RAY} \
             steps to 180 deg at the finest)",
            Shown(args.step_deg)
        )));
    }
    settings.step_rad = args.step_deg.to_radians();
    Ok(settings)
}

fn print_table(out: &mut impl Write, r: &Report) -> std::io::Result<()> {
    let [x, y, z] = r.home_m.map(|v| v * 1e3);
    writeln!(
        out,
        "{}: isolated motion limits from home ({x:.3}, {y:.3}, {z:.3}) mm, strain limit {:.2} %",
        r.robot,
        r.strain_limit * 100.0
    )?;
    writeln!(
        out,
        "  motion        dir      limit   max strain   stopped by"
    )?;
    for limit in &r.limits {
        let (extent, unit) = match limit.motion.is_angular() {
            true => (limit.extent.to_degrees(), "deg"),
            false => (limit.extent * 1e3, "mm"),
        };
        writeln!(
            out,
            "  {:<12}  {}  {extent:8.2} {unit:<3}  {:8.3} %   {}",
            limit.motion.name(),
            if limit.sign > 0.0 { "+" } else { "-" },
            limit.strain * 100.0,
            stop_words(limit.stop)
        )?;
    }
    writeln!(
        out,
        "  (bend_x: the end effector tilted towards +x/-x on a constant-curvature arc of home's height; bend_y likewise)"
    )?;
    Ok(())
}

/// What stopped a ray, in words.
fn stop_words(stop: Stop) -> String {
    match stop {
        Stop::Strain { leg } => format!("the strain limit (leg {})", leg + 1),
        Stop::Stroke { leg } => format!("the stroke of leg {}", leg + 1),
        Stop::NotConverged => "no equilibrium found beyond".into(),
        Stop::Unstable => "the equilibrium becomes unstable".into(),
        Stop::RayEnd => "nothing (the ray's end)".into(),
    }
}
