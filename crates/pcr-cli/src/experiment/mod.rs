//! `pcr experiment`: the seed's experiments. `run` plays a playlist on the robot (or the
//! emulated board) through `pcrd` and measures it with the tracker; `report` turns its
//! poses file into the seed's Tables 3.6-3.8 (Sec. 3.8.4). `sensing` is the
//! force-sensing experiment of Table 5.1 (Sec. 5.1.3-5.1.4), `stiffness` the passive
//! stiffness control simulation of Fig. 5.3 (Sec. 5.2.1).

mod report;
mod run;
mod sensing;
mod stiffness;

use crate::{CliError, Outcome};

/// Arguments of `pcr experiment`.
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    experiment: Experiment,
}

#[derive(Debug, clap::Subcommand)]
enum Experiment {
    /// Play an experiment's playlist through `pcrd` (its gate, at the jog speed, while
    /// `[experiment]`'s input is held or in its bench mode) and write the tracker's
    /// measurement at each dwell to a poses file.
    Run(run::RunArgs),
    /// The seed's accuracy (Tables 3.7, 3.8) or repeatability (Table 3.6) table from a
    /// poses file.
    Report(report::ReportArgs),
    /// The force-sensing experiment of seed Table 5.1: a 2.94 N weight along +x, -y and -z
    /// in nine configurations, sensed from the emulated load cells with `F_qtau`.
    Sensing(sensing::SensingArgs),
    /// The passive stiffness control of seed Fig. 5.3: a 1.1 N tip force along +x, the
    /// gain of eq. 5.11 for a desired compliance of 3C to 8C, the loop iterated against
    /// the forward model until the displacement settles.
    Stiffness(stiffness::StiffnessArgs),
}

/// Runs `pcr experiment`.
pub fn run(args: &ExperimentArgs) -> Result<Outcome, CliError> {
    match &args.experiment {
        Experiment::Run(args) => run::run(args),
        Experiment::Report(args) => report::run(args),
        Experiment::Sensing(args) => sensing::run(args),
        Experiment::Stiffness(args) => stiffness::run(args),
    }
}
