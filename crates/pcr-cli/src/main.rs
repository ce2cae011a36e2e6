//! `pcr`: the command line of pcr-teleop for lab users and scripts.
//!
//! - `pcr solve` solves one kinetostatic problem (forward, inverse, wrench sensing, ...)
//!   of a configured robot and prints the solution with its J, C, K, W matrices;
//!   `--batch FILE` solves JSON lines warm-started along the file.
//! - `pcr bench` measures the solver on the published benchmark and a teleoperation step.
//! - `pcr calibrate jaws|pots|stiffness|tip-marker` fits what the config holds from
//!   measurements.
//! - `pcr record summarize|recover` inspects and repairs `pcrd`'s MCAP recordings.
//! - `pcr emulate` runs the emulated actuator board (native, or the ELF in simavr).
//! - `pcr experiment run` plays an experiment's playlist through `pcrd` (the seed's
//!   calibration, repeatability and accuracy poses, measured by the tracker);
//!   `pcr experiment report` turns its poses file into Tables 3.6-3.8; `pcr experiment
//!   sensing` repeats the seed's force-sensing experiment (Table 5.1) against the emulated
//!   board's load cells.
//!
//! Exit codes: 0 success; 1 the result is a failure (a solve did not converge, a
//! recording is incomplete or misses ticks, the emulated board stopped by itself: the
//! output says which); 2 bad usage, bad configuration or unreadable input (including a
//! number the robot cannot take, e.g. `--q-mm 1e9,...`); 3 a solve converged to a
//! solution outside an actuator's stroke or over the strain limit (warnings say which
//! leg, by how much).

mod analyze;
mod args;
mod bench;
mod board;
mod buckle;
mod calibrate;
mod compare;
mod compare_joints;
mod config_edit;
mod design_study;
mod emulate;
mod experiment;
mod input_file;
mod limits;
mod motion_limits;
mod record;
mod report;
mod session;
mod workspace;
mod zero_forces;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Exit code for a command whose result is a failure (a solve that did not converge, an
/// incomplete recording).
const EXIT_UNSUCCESSFUL: u8 = 1;
/// Exit code for bad usage, configuration or input.
const EXIT_BAD_INPUT: u8 = 2;
/// Exit code for a solve that converged outside a stroke or over the strain limit.
const EXIT_OUTSIDE_LIMITS: u8 = 3;

#[derive(Debug, Parser)]
#[command(
    name = "pcr",
    version,
    about = "Kinetostatics, benchmarks and tools for parallel continuum robots",
    after_help = "Exit codes: 0 success; 1 a failed result (a solve did not converge, a \
                  recording is incomplete, the emulated board stopped by itself); 2 bad \
                  usage, configuration or input (a number the robot cannot take, e.g. \
                  --q-mm 1e9,...); 3 a solve converged outside an actuator's stroke or over \
                  the strain limit (warnings name the leg and by how much)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Solve one problem (or a batch) for a configured robot.
    Solve(args::SolveArgs),
    /// Benchmark the solver: the published inverse benchmark and a teleoperation step.
    Bench(bench::BenchArgs),
    /// Calibrations from measurements: jaws, pots, stiffness, tip-marker (each with
    /// `--write` into the config).
    Calibrate(calibrate::CalibrateArgs),
    /// Bring-up tools that talk to the actuator board directly, without pcrd: `probe`
    /// says what board is on a port (firmware, configuration, reset cause, telemetry).
    Board(board::BoardArgs),
    /// Run the emulated actuator board on a pseudo-terminal (prints `link: PATH` first;
    /// with `--tracker`, an emulated optical tracker too, `tracker: ADDR` second) until
    /// SIGTERM, SIGINT or SIGHUP: then stop it, remove `--link` and exit 0.
    Emulate(Box<emulate::EmulateArgs>),
    /// Summarize or recover an MCAP recording of `pcrd`.
    Record(record::RecordArgs),
    /// Step a load through the end-effector centroid with the actuators held: where the
    /// structure loses stability, and where the forward solve jumps or stops (seed Sec.
    /// 3.7.4).
    Buckle(buckle::BuckleArgs),
    /// What the joint model changes: actuations from the robot's own (torsional or
    /// torsionless) joints, poses from the other, over a set like the seed's accuracy
    /// poses (Sec. 3.8.4).
    CompareJoints(compare_joints::CompareJointsArgs),
    /// Kinetostatic analysis at a pose: J, C, K, W, indices, force application, ellipsoids.
    Analyze(analyze::AnalyzeArgs),
    /// The non-dimensional compliance study of seed Sec. 4.4 and its surrogate fit.
    DesignStudy(design_study::DesignStudyArgs),
    /// The seed's experiments: `run` a playlist through `pcrd` with the tracker, `report`
    /// its Tables 3.6-3.8, `sensing` (Table 5.1's force sensing from the emulated load
    /// cells), `stiffness` (Fig. 5.3's passive stiffness control).
    Experiment(experiment::ExperimentArgs),
    /// Compare the approximate IK models of seed Sec. 4.2.1 with the Cosserat model along
    /// test paths: the pose error each causes and its time per solve.
    CompareModels(compare::CompareArgs),
    /// Sweep the actuation space from home: reachable and strain-limited workspace,
    /// strains, actuator forces, stability and dexterity (seed Sec. 3.8.3); `merge`
    /// combines the parts of a sharded sweep, `dexterity` maps a sweep's poses again.
    Workspace(workspace::WorkspaceArgs),
    /// Ask the running `pcrd` to zero its load cells (SIGUSR1), as the operator's zero
    /// command does: taken only while the robot rests idle and unloaded.
    ZeroForces(zero_forces::ZeroForcesArgs),
    /// How far the end effector goes from home in each pure translation, pure rotation
    /// and bend within the strain limit (seed Sec. 3.8.3).
    MotionLimits(motion_limits::MotionLimitsArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(why) = pcr_workspace::plot::register_fonts() {
        // Only the plots need it; they report their own error if drawn.
        eprintln!("pcr: plots cannot draw text: {why}");
    }
    let outcome = match cli.command {
        Command::Solve(args) => args::run_solve(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Board(args) => board::run(&args),
        Command::Record(args) => record::run(&args),
        Command::Emulate(args) => emulate::run_emulator(&args),
        Command::Buckle(args) => buckle::run(&args),
        Command::CompareJoints(args) => compare_joints::run(&args),
        Command::Analyze(args) => analyze::run(&args),
        Command::DesignStudy(args) => design_study::run(&args),
        Command::CompareModels(args) => compare::run(&args),
        Command::Experiment(args) => experiment::run(&args),
        Command::Workspace(args) => workspace::run(&args),
        Command::MotionLimits(args) => motion_limits::run(&args),
        Command::ZeroForces(args) => zero_forces::run(&args),
    };
    match outcome {
        Ok(Outcome::Success) => ExitCode::SUCCESS,
        Ok(Outcome::Unsuccessful) => ExitCode::from(EXIT_UNSUCCESSFUL),
        Ok(Outcome::OutsideLimits) => ExitCode::from(EXIT_OUTSIDE_LIMITS),
        Err(error) => {
            eprintln!("pcr: {error}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}

/// Prints `report` as one JSON line when `json`, else as `table` writes it: the two
/// output forms every analysis command has.
pub fn print_report<R: serde::Serialize>(
    json: bool,
    report: &R,
    table: impl FnOnce(&mut std::io::StdoutLock<'static>, &R) -> std::io::Result<()>,
) -> Result<(), CliError> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match json {
        true => {
            let line = serde_json::to_string(report).map_err(|e| CliError::Usage(e.to_string()))?;
            writeln!(out, "{line}")?;
        }
        false => table(&mut out, report)?,
    }
    Ok(())
}

/// How a command ended when it did not hit an input error, from best to worst (a batch
/// ends with its worst line's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Outcome {
    /// Everything converged within its limits.
    Success,
    /// A solve converged to a solution outside a stroke or over the strain limit; the
    /// warnings were printed.
    OutsideLimits,
    /// The command ran but its result is a failure that was printed: a solve that did
    /// not converge, a recording that is incomplete or misses ticks.
    Unsuccessful,
}

/// An error that stops a command before or while it runs: bad configuration, bad
/// arguments, unreadable or malformed input.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The configuration file is unreadable or invalid.
    #[error(transparent)]
    Config(#[from] pcr_config::ConfigError),
    /// The arguments do not describe a problem.
    #[error("{0}")]
    Usage(String),
    /// A batch file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// A batch line is not a valid request.
    #[error("{path}:{line}: {message}")]
    BatchLine {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Writing the output failed.
    #[error("cannot write output: {0}")]
    Write(#[from] std::io::Error),
}
