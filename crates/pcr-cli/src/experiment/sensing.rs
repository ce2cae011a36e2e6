//! `pcr experiment sensing`: the force-sensing experiment of seed Sec. 5.1.3-5.1.4 (Table
//! 5.1) against the emulated board's load cells.
//!
//! As in the seed: the load cells are zeroed in the nominal configuration, unloaded; then
//! for each direction of the calibration weight (+x, -y, -z) and each of the nine
//! configurations (`pcr_analysis::sensing_experiment`), the legs are driven to the
//! configuration's actuation (the inverse solve at zero load), the weight is hung from the
//! end effector's centroid, the cells are read for a while and averaged, the weight is
//! taken off; the zeroed readings and the commanded actuation go into the actuation-based
//! estimate `F_qtau`, which is compared with the weight by eq. 5.4.
//!
//! The cells are the emulated board's ([`KinetostaticLoadCells`], the forces the model
//! says the rods carry), read with the seed's errors ([`SensorErrors::SEED`]: white noise,
//! 0.15 N repeatability each time a rod has moved) or, with `--noise off`, exactly, when
//! the estimate is the applied load to the solver's tolerance. The rods are where they are
//! commanded (no actuator positioning error), and the readings are the cells' forces in
//! full precision (not TELEMETRY's whole mN).

use std::io::Write;
use std::path::PathBuf;

use nalgebra::{Vector3, Vector6};
use pcr_analysis::sensing_experiment::{
    configurations, estimate_error, loads, median, ConfigurationAmounts, EstimateError,
    TestConfiguration, CALIBRATION_LOAD_N,
};
use pcr_board::{ImperfectLoadCells, KinetostaticLoadCells, LoadCells, SensorErrors};
use serde::Serialize;

use crate::args::{strain_limit_of, Request};
use crate::session::Session;
use crate::{print_report, CliError, Outcome};

/// Arguments of `pcr experiment sensing`.
#[derive(Debug, clap::Args)]
pub struct SensingArgs {
    /// Robot configuration file (config/sensing-145.toml is the seed's robot).
    #[arg(long)]
    config: PathBuf,
    /// The load cells' errors: `on` the seed's (0.1 N noise, 0.15 N repeatability), `off`
    /// none.
    #[arg(long, value_enum, default_value_t = Noise::On)]
    noise: Noise,
    /// Readings averaged per measurement, taken every 0.1 s (600: the seed's minute).
    #[arg(long, default_value_t = 600)]
    samples: usize,
    /// Seed of the load cells' errors (a run replays exactly).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Tilt about y of the tilted configurations, deg.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    tilt_deg: f64,
    /// Twist about z of the twisted configurations, deg.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    twist_deg: f64,
    /// Translation along x of the translated configurations, mm.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    translate_mm: f64,
    /// Angle of the arc of the bent configurations, about y, deg.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    bend_deg: f64,
    /// Print one JSON object as the last line instead of the table.
    #[arg(long)]
    json: bool,
}

/// Whether the emulated load cells have errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Noise {
    /// The seed's errors.
    On,
    /// Exact readings.
    Off,
}

/// Time between two load-cell readings, s.
const SAMPLE_PERIOD_S: f64 = 0.1;
/// Readings taken while the legs move from one configuration to the next.
const MOVE_READINGS: usize = 20;
/// Readings taken while the weight is hung or taken off.
const LOAD_READINGS: usize = 10;
/// The most readings a measurement may average.
const MAX_SAMPLES: usize = 100_000;
/// The largest angle of a tilt, twist or bend, deg.
const MAX_ANGLE_DEG: f64 = 45.0;

/// What `--json` prints.
#[derive(Debug, Serialize)]
struct SensingReport {
    /// The robot's name.
    robot: String,
    /// Whether the load cells had errors.
    noise: bool,
    /// Readings averaged per measurement.
    samples: usize,
    /// One per direction and configuration, directions outer.
    cases: Vec<CaseReport>,
    /// Mean `M_e` over the cases, N.
    mean_magnitude_error_n: f64,
    /// Median `Theta_e` over the cases with an estimate that has a direction, deg.
    median_angle_error_deg: Option<f64>,
}

/// One case of Table 5.1.
#[derive(Debug, Serialize)]
struct CaseReport {
    /// The configuration's name.
    configuration: &'static str,
    /// The weight, `[Fx, Fy, Fz]`, N.
    applied_n: [f64; 3],
    /// The `F_qtau` estimate, N.
    estimated_n: [f64; 3],
    /// Its errors (eq. 5.4).
    #[serde(flatten)]
    error: EstimateError,
    /// The zeroed load-cell readings that went into it, N.
    tau_n: Vec<f64>,
}

/// Runs `pcr experiment sensing`.
pub fn run(args: &SensingArgs) -> Result<Outcome, CliError> {
    let amounts = amounts_of(args)?;
    let config = pcr_config::load(&args.config)?;
    let params = config.robot.params.clone();
    let mut session = Session::new(params.clone(), strain_limit_of(&config))?;
    let nominal = session.robot().reference_pose();
    let poses = configurations(&nominal, &amounts, params.nominal_length_m);
    let errors = match args.noise {
        Noise::On => SensorErrors::SEED,
        Noise::Off => SensorErrors::NONE,
    };
    let cells = KinetostaticLoadCells::new(params.clone(), Vector6::zeros())
        .map_err(|e| CliError::Usage(e.to_string()))?;
    // Every configuration is checked before anything is measured.
    let actuations = poses
        .iter()
        .map(|pose| actuation(&mut session, pose))
        .collect::<Result<Vec<_>, _>>()?;
    let mut bench = Bench {
        cells: ImperfectLoadCells::new(cells, errors, SAMPLE_PERIOD_S, args.seed),
        retracted_m: params.legs.iter().map(|leg| leg.stroke.min_m).collect(),
        samples: args.samples,
        at_q_m: actuations[0].clone(),
    };
    let zero = bench.zero(&actuations[0])?;
    let mut cases = Vec::new();
    for load in loads(CALIBRATION_LOAD_N) {
        for (pose, q_m) in poses.iter().zip(&actuations) {
            let reading = bench.measure(q_m, &load)?;
            let tau_n: Vec<f64> = reading.iter().zip(&zero).map(|(r, z)| r - z).collect();
            let Some(estimated) = estimate(&mut session, pose, q_m, &tau_n)? else {
                return Ok(Outcome::Unsuccessful);
            };
            cases.push(CaseReport {
                configuration: pose.name,
                applied_n: load.into(),
                estimated_n: estimated.into(),
                error: estimate_error(&load, &estimated),
                tau_n,
            });
        }
    }
    let report = summarize(&config.robot.name, args, cases);
    print_report(args.json, &report, print_table)?;
    Ok(Outcome::Success)
}

/// The configuration amounts of the flags, in SI, each finite, positive and not beyond
/// [`MAX_ANGLE_DEG`] or half a metre.
fn amounts_of(args: &SensingArgs) -> Result<ConfigurationAmounts, CliError> {
    if !(1..=MAX_SAMPLES).contains(&args.samples) {
        return Err(CliError::Usage(format!(
            "--samples {} is outside 1..={MAX_SAMPLES}",
            args.samples
        )));
    }
    let angle = |flag: &str, deg: f64| match deg.is_finite() && deg > 0.0 && deg <= MAX_ANGLE_DEG {
        true => Ok(deg.to_radians()),
        false => Err(CliError::Usage(format!(
            "--{flag} {deg} is not an angle in (0, {MAX_ANGLE_DEG}] deg"
        ))),
    };
    let mm = args.translate_mm;
    if !(mm.is_finite() && mm > 0.0 && mm <= 500.0) {
        return Err(CliError::Usage(format!(
            "--translate-mm {mm} is not a distance in (0, 500] mm"
        )));
    }
    Ok(ConfigurationAmounts {
        tilt_rad: angle("tilt-deg", args.tilt_deg)?,
        twist_rad: angle("twist-deg", args.twist_deg)?,
        translation_m: mm * 1e-3,
        bend_rad: angle("bend-deg", args.bend_deg)?,
    })
}

/// The actuation that puts the unloaded robot in `pose`; an error naming the configuration
/// when it does not converge or leaves a stroke or the strain limit.
fn actuation(session: &mut Session, pose: &TestConfiguration) -> Result<Vec<f64>, CliError> {
    let request = Request {
        pose: Some(pose.pose),
        q_m: None,
        wrench: None,
        tau_n: None,
    };
    let report = session
        .solve(&request)
        .map_err(|e| CliError::Usage(e.for_flags()))?;
    let refused = |why: String| {
        CliError::Usage(format!(
            "configuration {}: {why}; choose a smaller amount",
            pose.name
        ))
    };
    match report.q_m {
        Some(_) if !report.warnings.is_empty() => Err(refused(report.warnings.join("; "))),
        Some(q_m) => Ok(q_m),
        None => Err(refused(format!(
            "the inverse solve did not converge ({})",
            report.status
        ))),
    }
}

/// The `F_qtau` force for actuation `q_m` and actuator forces `tau_n`; `None` (said on
/// stderr) when the solve does not converge.
fn estimate(
    session: &mut Session,
    pose: &TestConfiguration,
    q_m: &[f64],
    tau_n: &[f64],
) -> Result<Option<Vector3<f64>>, CliError> {
    let request = Request {
        pose: None,
        q_m: Some(q_m.to_vec()),
        wrench: None,
        tau_n: Some(tau_n.to_vec()),
    };
    let report = session
        .solve(&request)
        .map_err(|e| CliError::Usage(e.for_flags()))?;
    match report.wrench {
        Some(w) => Ok(Some(Vector3::new(w[0], w[1], w[2]))),
        None => {
            eprintln!(
                "pcr: experiment sensing: the F_qtau estimate in configuration {} did not \
                 converge ({})",
                pose.name, report.status
            );
            Ok(None)
        }
    }
}

/// The emulated load cells under the robot, and where its legs stand.
struct Bench {
    cells: ImperfectLoadCells<KinetostaticLoadCells>,
    /// Each leg's `q` at the retracted end of its stroke (negative), m.
    retracted_m: Vec<f64>,
    samples: usize,
    /// The actuation the legs stand at (nominal to begin with).
    at_q_m: Vec<f64>,
}

impl Bench {
    /// Drives the legs to `q_m`, unloaded, and returns the mean readings there: the zero.
    fn zero(&mut self, q_m: &[f64]) -> Result<Vec<f64>, CliError> {
        self.drive_to(q_m);
        self.mean_reading()
    }

    /// Drives the legs to `q_m`, hangs a weight of `force_n` on the centroid, returns the
    /// mean readings and takes the weight off again.
    fn measure(&mut self, q_m: &[f64], force_n: &Vector3<f64>) -> Result<Vec<f64>, CliError> {
        self.drive_to(q_m);
        self.ramp_load(&Vector3::zeros(), force_n);
        let reading = self.mean_reading();
        self.ramp_load(force_n, &Vector3::zeros());
        reading
    }

    /// Moves the legs in [`MOVE_READINGS`] even steps, reading the cells at each (a rod
    /// that moved reads a fresh repeatability offset, and the model follows the move).
    fn drive_to(&mut self, q_m: &[f64]) {
        let from = std::mem::replace(&mut self.at_q_m, q_m.to_vec());
        for k in 1..=MOVE_READINGS {
            let t = k as f64 / MOVE_READINGS as f64;
            let q: Vec<f64> = from.iter().zip(q_m).map(|(a, b)| a + t * (b - a)).collect();
            self.read(&q);
        }
    }

    /// Changes the hung force from `from` to `to` in [`LOAD_READINGS`] even steps.
    fn ramp_load(&mut self, from: &Vector3<f64>, to: &Vector3<f64>) {
        let q = self.at_q_m.clone();
        for k in 1..=LOAD_READINGS {
            let force = from.lerp(to, k as f64 / LOAD_READINGS as f64);
            let wrench = Vector6::new(force.x, force.y, force.z, 0.0, 0.0, 0.0);
            self.cells.cells_mut().set_tip_wrench(wrench);
            self.read(&q);
        }
    }

    /// The mean of `samples` readings where the legs stand; an error when the model gives
    /// a cell no reading there.
    fn mean_reading(&mut self) -> Result<Vec<f64>, CliError> {
        let q = self.at_q_m.clone();
        let mut sum = vec![0.0; q.len()];
        for _ in 0..self.samples {
            let reading = self.read(&q);
            for (total, force) in sum.iter_mut().zip(reading) {
                *total += force.ok_or_else(|| {
                    CliError::Usage(
                        "the emulated load cells have no reading here: the forward model \
                         does not converge under the weight"
                            .into(),
                    )
                })?;
            }
        }
        Ok(sum
            .iter()
            .map(|total| total / self.samples as f64)
            .collect())
    }

    /// One reading of every leg's cell at actuation `q_m`.
    fn read(&mut self, q_m: &[f64]) -> Vec<Option<f64>> {
        let positions: Vec<f64> = q_m
            .iter()
            .zip(&self.retracted_m)
            .map(|(q, retracted)| q - retracted)
            .collect();
        self.cells.forces_n(&positions)
    }
}

/// The report of `cases`: their mean `M_e` and median `Theta_e`.
fn summarize(robot: &str, args: &SensingArgs, cases: Vec<CaseReport>) -> SensingReport {
    let magnitude: Vec<f64> = cases.iter().map(|c| c.error.magnitude_error_n).collect();
    let angles: Vec<f64> = cases
        .iter()
        .filter_map(|c| c.error.angle_error_deg)
        .collect();
    SensingReport {
        robot: robot.to_string(),
        noise: args.noise == Noise::On,
        samples: args.samples,
        mean_magnitude_error_n: magnitude.iter().sum::<f64>() / magnitude.len().max(1) as f64,
        median_angle_error_deg: median(&angles),
        cases,
    }
}

/// The table of Table 5.1's columns, a case a row, then the summary.
fn print_table(out: &mut impl Write, report: &SensingReport) -> std::io::Result<()> {
    writeln!(
        out,
        "Force sensing with F_qtau, {} (load-cell errors {}, {} readings averaged)",
        report.robot,
        if report.noise { "on" } else { "off" },
        report.samples
    )?;
    writeln!(
        out,
        "{:>22}  {:<14}  {:>24}  {:>7}  {:>7}  {:>9}",
        "F_t [N]", "configuration", "F_est [N]", "M_e [N]", "%", "Theta_e"
    )?;
    for case in &report.cases {
        let [fx, fy, fz] = case.applied_n;
        let [ex, ey, ez] = case.estimated_n;
        let angle = case
            .error
            .angle_error_deg
            .map_or_else(|| "-".to_string(), |deg| format!("{deg:.2} deg"));
        writeln!(
            out,
            "[{fx:6.2} {fy:6.2} {fz:6.2}]  {:<14}  [{ex:7.3} {ey:7.3} {ez:7.3}]  {:7.3}  {:7.2}  {angle:>9}",
            case.configuration, case.error.magnitude_error_n, case.error.percent_error
        )?;
    }
    let median = report
        .median_angle_error_deg
        .map_or_else(|| "-".to_string(), |deg| format!("{deg:.2} deg"));
    writeln!(
        out,
        "mean M_e {:.3} N, median Theta_e {median}",
        report.mean_magnitude_error_n
    )
}
