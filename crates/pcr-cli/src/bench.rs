//! `pcr bench`: the solver benchmarks anyone can run on their own machine. The scenarios
//! are defined once in `pcr_model::scenario` and shared with the criterion benches.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use pcr_model::scenario::{RunSummary, Scenario, PUBLISHED_IK_SOLVES};
use serde::Serialize;

use crate::{CliError, Outcome};

/// Arguments of `pcr bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Configuration of the prototype of the published benchmark.
    #[arg(long, default_value = "config/prototype-406.toml")]
    pub prototype: PathBuf,
    /// Configuration of the gripper robot for the teleoperation step.
    #[arg(long, default_value = "config/gripper-pcr.toml")]
    pub gripper: PathBuf,
    /// Solves per scenario (the published benchmark has 50,000).
    #[arg(long, default_value_t = PUBLISHED_IK_SOLVES)]
    pub solves: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// The measured figures of one scenario.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioResult {
    /// Solves attempted.
    pub solves: usize,
    /// Solves that did not converge.
    pub failures: usize,
    /// Solves per second of wall time, single-threaded.
    pub solves_per_second: f64,
    /// Largest leg-tip position error of a converged solve, m.
    pub worst_tip_error_m: f64,
    /// Largest platform force imbalance of a converged solve, N.
    pub worst_force_balance_n: f64,
    /// Mean Newton iterations per solve.
    pub mean_iterations: f64,
}

/// Both scenarios, as `--json` prints them.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// The published benchmark (prototype-406, warm-started inverse solves, the solver's
    /// polynomial predictor on).
    pub published_ik: ScenarioResult,
    /// The same benchmark with every solve started from the previous solution alone, the
    /// way the published code starts: the like-for-like figure beside the published one.
    pub published_ik_previous_solution: ScenarioResult,
    /// The gripper teleoperation step (0.2 mm and 0.4 deg per 40 ms tick).
    pub teleop_step: ScenarioResult,
}

/// Runs `pcr bench`.
pub fn run(args: &BenchArgs) -> Result<Outcome, CliError> {
    let prototype = pcr_config::load(&args.prototype)?.robot.params;
    let gripper = pcr_config::load(&args.gripper)?.robot.params;
    let setup = |e: pcr_model::scenario::ScenarioError| CliError::Usage(e.to_string());
    let report = BenchReport {
        published_ik: measure(
            Scenario::published_ik(prototype.clone()).map_err(setup)?,
            args.solves,
        ),
        published_ik_previous_solution: measure(
            Scenario::published_ik(prototype)
                .map_err(setup)?
                .without_predictor(),
            args.solves,
        ),
        teleop_step: measure(
            Scenario::gripper_teleop(gripper).map_err(setup)?,
            args.solves,
        ),
    };
    let mut out = std::io::stdout().lock();
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(&report).unwrap_or_default()
        )?;
    } else {
        for (name, result) in [
            ("published_ik", &report.published_ik),
            (
                "  previous_solution",
                &report.published_ik_previous_solution,
            ),
            ("teleop_step", &report.teleop_step),
        ] {
            writeln!(
                out,
                "{name:<19} {:>7} solves {:>9.0} /s  {:>5.2} it/solve  worst tip error {:.2e} m  worst force balance {:.2e} N  failures {}",
                result.solves,
                result.solves_per_second,
                result.mean_iterations,
                result.worst_tip_error_m,
                result.worst_force_balance_n,
                result.failures
            )?;
        }
    }
    let failed = report.published_ik.failures
        + report.published_ik_previous_solution.failures
        + report.teleop_step.failures
        > 0;
    Ok(if failed {
        Outcome::Unsuccessful
    } else {
        Outcome::Success
    })
}

fn measure(mut scenario: Scenario, solves: usize) -> ScenarioResult {
    let start = Instant::now();
    let summary: RunSummary = scenario.run(solves);
    let seconds = start.elapsed().as_secs_f64();
    ScenarioResult {
        solves: summary.solves,
        failures: summary.failures,
        solves_per_second: summary.solves as f64 / seconds.max(f64::MIN_POSITIVE),
        worst_tip_error_m: summary.worst_tip_error_m,
        worst_force_balance_n: summary.worst_force_balance_n,
        mean_iterations: summary.iterations as f64 / summary.solves.max(1) as f64,
    }
}
