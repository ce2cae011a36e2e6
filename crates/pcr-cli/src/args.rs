//! `pcr solve`: arguments, batch lines, and the problem they describe (knowns in SI).

use std::io::Write;
use std::path::PathBuf;

use nalgebra::{Isometry3, Vector6};
use serde::Deserialize;

use pcr_teleop::settings::GateSettings;

use crate::input_file::read_bounded_line;
use crate::limits::MM;
use crate::report::{print_human, Report};
use crate::session::Session;
use crate::{CliError, Outcome};

/// Arguments of `pcr solve`. Which knowns are given picks the formulation (Table 3.3):
/// `--q-mm` forward F_qw; `--pose` inverse F_gw; `--q-mm --tau-n` actuation-based wrench
/// sensing F_qtau; `--pose --q-mm` F_gq; `--pose --tau-n` F_gtau; `--tau-n` F_tauw. F_tauw
/// has a one-parameter family of solutions on the seed robots (a combination of actuation and
/// platform motion changes neither tau nor w): the model returns the member nearest its start
/// (the straight-leg guess, or the previous line of a batch).
#[derive(Debug, clap::Args)]
pub struct SolveArgs {
    /// Robot configuration file (config/*.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Actuator displacements from home, one per leg, mm.
    #[arg(
        long = "q-mm",
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1
    )]
    pub q_mm: Option<Vec<f64>>,
    /// End-effector pose `x,y,z,rx,ry,rz`: position in mm, rotation vector in deg.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
    pub pose: Option<Vec<f64>>,
    /// Applied tip wrench `Fx,Fy,Fz,Mx,My,Mz` in N and N*m, global frame, at the
    /// end-effector centroid. Zero when absent (for formulations where it is known).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
    pub wrench: Option<Vec<f64>>,
    /// Actuator forces `tau_i = -n_iz(0)`, one per leg, N (positive: the actuator pushes,
    /// the rod in compression).
    #[arg(
        long = "tau-n",
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1
    )]
    pub tau_n: Option<Vec<f64>>,
    /// Solve every JSON line of FILE (`{"q_mm": [...]}` or `{"pose": [...]}`, optional
    /// `"wrench"`, `"tau_n"`), warm-starting along the file; print one JSON object per line.
    #[arg(long, conflicts_with_all = ["q_mm", "pose", "wrench", "tau_n"])]
    pub batch: Option<PathBuf>,
    /// Print one JSON object (SI units) instead of a human-readable report.
    #[arg(long)]
    pub json: bool,
}

/// The knowns of one problem, in SI units; absent means unknown (the wrench defaults to
/// zero where the formulation needs it known).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Request {
    /// Actuator displacements, m.
    pub q_m: Option<Vec<f64>>,
    /// End-effector pose.
    pub pose: Option<Isometry3<f64>>,
    /// Applied wrench `[F; M]`, N and N*m.
    pub wrench: Option<Vector6<f64>>,
    /// Actuator forces, N.
    pub tau_n: Option<Vec<f64>>,
}

/// One line of a `--batch` file; the same units as the flags.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BatchLine {
    q_mm: Option<Vec<f64>>,
    pose: Option<Vec<f64>>,
    wrench: Option<Vec<f64>>,
    tau_n: Option<Vec<f64>>,
}

/// A request that cannot be solved as given (bad input, exit 2): the argument it is
/// about, when there is one, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct RequestError {
    /// The batch key of the argument (`q_mm`, `pose`, `wrench`, `tau_n`); None for a
    /// combination of arguments.
    pub key: Option<&'static str>,
    /// What is wrong.
    pub message: String,
}

impl RequestError {
    /// An error about argument `key`.
    pub fn new(key: &'static str, message: String) -> Self {
        Self {
            key: Some(key),
            message,
        }
    }

    /// An error about the combination of arguments.
    pub fn combination(message: impl Into<String>) -> Self {
        Self {
            key: None,
            message: message.into(),
        }
    }

    /// Named as on the command line: `--q-mm: ...`.
    pub(crate) fn for_flags(&self) -> String {
        match self.key {
            Some(key) => format!("--{}: {}", key.replace('_', "-"), self.message),
            None => self.message.clone(),
        }
    }

    /// Named as in a batch line: `q_mm: ...`.
    pub(crate) fn for_batch(&self) -> String {
        match self.key {
            Some(key) => format!("{key}: {}", self.message),
            None => self.message.clone(),
        }
    }
}

impl Request {
    /// Builds a request from values in the units of the command line.
    pub(crate) fn from_edge_units(
        q_mm: Option<&[f64]>,
        pose: Option<&[f64]>,
        wrench: Option<&[f64]>,
        tau_n: Option<&[f64]>,
    ) -> Result<Self, RequestError> {
        let pose = pose.map(pose_from_mm_deg).transpose()?;
        let wrench = wrench
            .map(|w| fixed::<6>("wrench", w).map(Vector6::from))
            .transpose()?;
        let finite = |name: &'static str, values: &[f64]| -> Result<Vec<f64>, RequestError> {
            match values.iter().all(|v| v.is_finite()) {
                true => Ok(values.to_vec()),
                false => Err(RequestError::new(
                    name,
                    "every value must be a finite number".into(),
                )),
            }
        };
        Ok(Self {
            q_m: q_mm
                .map(|q| finite("q_mm", q))
                .transpose()?
                .map(|q| q.iter().map(|v| v * MM).collect()),
            pose,
            wrench,
            tau_n: tau_n.map(|t| finite("tau_n", t)).transpose()?,
        })
    }
}

/// `x,y,z` mm and a rotation vector in deg to a pose.
fn pose_from_mm_deg(values: &[f64]) -> Result<Isometry3<f64>, RequestError> {
    let v = fixed::<6>("pose", values)?;
    pcr_model::check_rotation_vector_deg([v[3], v[4], v[5]])
        .map_err(|e| RequestError::new("pose", e.to_string()))?;
    Ok(pcr_model::pose_from_mm_deg(
        [v[0], v[1], v[2]],
        [v[3], v[4], v[5]],
    ))
}

fn fixed<const N: usize>(name: &'static str, values: &[f64]) -> Result<[f64; N], RequestError> {
    let array: [f64; N] = values.try_into().map_err(|_| {
        RequestError::new(
            name,
            format!("expected {N} comma-separated numbers, got {}", values.len()),
        )
    })?;
    match array.iter().all(|v| v.is_finite()) {
        true => Ok(array),
        false => Err(RequestError::new(
            name,
            "every value must be a finite number".into(),
        )),
    }
}

/// Runs `pcr solve`.
pub fn run_solve(args: &SolveArgs) -> Result<Outcome, CliError> {
    let config = pcr_config::load(&args.config)?;
    let strain_limit = strain_limit_of(&config);
    let mut session = Session::new(config.robot.params, strain_limit)?;
    match &args.batch {
        Some(path) => run_batch(&mut session, path),
        None => {
            let report = Request::from_edge_units(
                args.q_mm.as_deref(),
                args.pose.as_deref(),
                args.wrench.as_deref(),
                args.tau_n.as_deref(),
            )
            .and_then(|request| session.solve(&request))
            .map_err(|e| CliError::Usage(e.for_flags()))?;
            let mut out = std::io::stdout().lock();
            match args.json {
                true => writeln!(out, "{}", report.to_json())?,
                false => print_human(&mut out, &config.robot.name, &report)?,
            }
            Ok(outcome_of(&report))
        }
    }
}

/// The strain limit a solution of `config` is checked against: its `[teleop.gate]
/// strain_limit`, or the seed's 2.5 % for a robot-only file.
pub(crate) fn strain_limit_of(config: &pcr_config::Config) -> f64 {
    config
        .session
        .as_ref()
        .map_or_else(GateSettings::default, |s| s.teleop.gate)
        .strain_limit
}

fn run_batch(session: &mut Session, path: &std::path::Path) -> Result<Outcome, CliError> {
    let mut out = std::io::stdout().lock();
    let mut outcome = Outcome::Success;
    for_each_batch_line(path, |line, request| {
        let report = session
            .solve(&request)
            .map_err(|e| batch_line_error(path, line, e.for_batch()))?;
        writeln!(out, "{}", report.to_json())?;
        outcome = outcome.max(outcome_of(&report));
        Ok(())
    })?;
    Ok(outcome)
}

/// Calls `each` with the 1-based number and the request of every non-empty line of the
/// batch file `path`, in order; a line that is not a request is bad input naming file
/// and line, and ends the batch.
pub(crate) fn for_each_batch_line(
    path: &std::path::Path,
    mut each: impl FnMut(usize, Request) -> Result<(), CliError>,
) -> Result<(), CliError> {
    let file = std::fs::File::open(path).map_err(|source| CliError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let mut reader = std::io::BufReader::new(file);
    let mut line = String::new();
    for number in 1.. {
        match read_bounded_line(&mut reader, &mut line) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(batch_line_error(path, number, e.to_string())),
        }
        if line.trim().is_empty() {
            continue;
        }
        let parsed: BatchLine = serde_json::from_str(&line)
            .map_err(|e| batch_line_error(path, number, e.to_string()))?;
        let request = Request::from_edge_units(
            parsed.q_mm.as_deref(),
            parsed.pose.as_deref(),
            parsed.wrench.as_deref(),
            parsed.tau_n.as_deref(),
        )
        .map_err(|e| batch_line_error(path, number, e.for_batch()))?;
        each(number, request)?;
    }
    Ok(())
}

/// Bad input on line `line` of batch file `path`.
pub(crate) fn batch_line_error(path: &std::path::Path, line: usize, message: String) -> CliError {
    CliError::BatchLine {
        path: path.display().to_string(),
        line,
        message,
    }
}

/// Success; a converged solution outside a limit; a failed solve.
pub(crate) fn outcome_of(report: &Report) -> Outcome {
    match (report.converged, report.warnings.is_empty()) {
        (true, true) => Outcome::Success,
        (true, false) => Outcome::OutsideLimits,
        (false, _) => Outcome::Unsuccessful,
    }
}
