//! A solving session: one robot, one solver per formulation, and the state carried from
//! one solve to the next (the warm start of `--batch`).

use std::collections::HashMap;

use nalgebra::Vector6;
use pcr_model::{
    FailureKind, Formulation, MatrixWorkspace, Robot, RobotParams, RobotState, SolveStats, Solver,
    SolverOptions,
};

use crate::args::{Request, RequestError};
use crate::limits::{Domain, Limits};
use crate::report::{MatricesReport, PoseReport, Report};
use crate::CliError;

/// Solvers and warm-start state for one robot.
pub struct Session {
    robot: Robot,
    /// The numbers the robot can take at all.
    domain: Domain,
    /// Strokes and strain limit a solution is checked against.
    limits: Limits,
    solvers: HashMap<Formulation, Solver>,
    matrices: MatrixWorkspace,
    /// The last converged state, the starting point of the next solve.
    state: Option<RobotState>,
}

impl Session {
    /// A session for a robot whose parameters were validated by the configuration loader;
    /// solutions are checked against its strokes and `strain_limit`.
    pub fn new(params: RobotParams, strain_limit: f64) -> Result<Self, CliError> {
        let domain = Domain::of(&params);
        let limits = Limits::new(&params, strain_limit);
        let robot = Robot::new(params).map_err(|e| CliError::Usage(e.to_string()))?;
        Ok(Self {
            domain,
            limits,
            matrices: MatrixWorkspace::new(robot.clone()),
            robot,
            solvers: HashMap::new(),
            state: None,
        })
    }

    /// Solves one request, warm-started from the previous converged solution (the first
    /// one, and any whose warm start fails, cold: by the model's homotopy from the
    /// unloaded reference state). `Err` means
    /// the request itself is malformed (wrong number of values, a number the robot cannot
    /// take, an impossible combination of knowns); a solve that does not converge is an
    /// `Ok` report with `converged: false`, one outside a limit has `warnings`.
    pub fn solve(&mut self, request: &Request) -> Result<Report, RequestError> {
        let formulation = formulation_of(request)?;
        self.check_lengths(request)?;
        self.domain.check(request)?;
        let mut state = match &self.state {
            Some(previous) => previous.clone(),
            None => self.robot.straight_guess(self.robot.reference_pose(), &[]),
        };
        apply_knowns(&mut state, request, formulation);
        let solver = self.solvers.entry(formulation).or_insert_with(|| {
            Solver::new(self.robot.clone(), formulation, SolverOptions::default())
        });
        // A warm start that fails (a far jump, a switch of formulation) falls back to the
        // cold homotopy, which does not depend on where the previous line ended.
        let solved = match self.state {
            Some(_) => {
                let knowns = state.clone();
                solver
                    .solve(&mut state)
                    .map(|stats| (state, stats))
                    .or_else(|_| solver.solve_cold(&knowns))
            }
            None => solver.solve_cold(&state),
        };
        Ok(match solved {
            Ok((state, stats)) => {
                let report = self.converged_report(formulation, &stats, &state);
                self.state = Some(state);
                report
            }
            Err(error) => failed_report(formulation, error.kind, &error.stats, &self.limits),
        })
    }

    /// The last converged solution (of the last solve when it converged).
    pub fn state(&self) -> Option<&RobotState> {
        self.state.as_ref()
    }

    /// The robot this session solves.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// Every per-leg list has one value per leg.
    fn check_lengths(&self, request: &Request) -> Result<(), RequestError> {
        let n = self.robot.leg_count();
        for (name, values) in [("q_mm", &request.q_m), ("tau_n", &request.tau_n)] {
            if let Some(values) = values.as_ref().filter(|v| v.len() != n) {
                return Err(RequestError::new(
                    name,
                    format!("expected {n} values (one per leg), got {}", values.len()),
                ));
            }
        }
        Ok(())
    }

    fn converged_report(
        &mut self,
        formulation: Formulation,
        stats: &SolveStats,
        state: &RobotState,
    ) -> Report {
        let strain = self.robot.strains(state);
        let max_strain = strain.iter().copied().fold(0.0, f64::max);
        let warnings = self.limits.warnings(state, &strain);
        let w = state.wrench;
        Report {
            formulation: formulation_name(formulation),
            converged: true,
            status: "converged",
            iterations: stats.iterations,
            residual_norm: stats.residual_norm,
            pose: Some(PoseReport::from(&state.pose)),
            q_m: Some(state.legs.iter().map(|l| l.q_m).collect()),
            tau_n: Some(state.legs.iter().map(|l| l.tau_n).collect()),
            wrench: Some([w[0], w[1], w[2], w[3], w[4], w[5]]),
            strain: Some(strain),
            max_strain: Some(max_strain),
            strain_limit: self.limits.strain_limit,
            within_strain_limit: Some(max_strain <= self.limits.strain_limit),
            within_stroke: Some(self.within_stroke(state)),
            warnings,
            matrices: self
                .matrices
                .compute(state)
                .as_ref()
                .map(MatricesReport::from),
        }
    }
}

impl Session {
    fn within_stroke(&self, state: &RobotState) -> bool {
        let mut legs = self.robot.params().legs.iter().zip(&state.legs);
        legs.all(|(geometry, leg)| geometry.stroke.contains(leg.q_m))
    }
}

fn failed_report(
    formulation: Formulation,
    kind: FailureKind,
    stats: &SolveStats,
    limits: &Limits,
) -> Report {
    Report {
        formulation: formulation_name(formulation),
        converged: false,
        status: match kind {
            FailureKind::MaxIterations => "max_iterations",
            FailureKind::Diverged => "diverged",
            FailureKind::Stalled => "stalled",
            FailureKind::Singular => "singular",
            FailureKind::InvalidInput => "invalid_input",
        },
        iterations: stats.iterations,
        residual_norm: stats.residual_norm,
        pose: None,
        q_m: None,
        tau_n: None,
        wrench: None,
        strain: None,
        max_strain: None,
        strain_limit: limits.strain_limit,
        within_strain_limit: None,
        within_stroke: None,
        warnings: Vec::new(),
        matrices: None,
    }
}

/// Which formulation the given knowns call for (Table 3.3).
fn formulation_of(request: &Request) -> Result<Formulation, RequestError> {
    let known = (
        request.pose.is_some(),
        request.q_m.is_some(),
        request.tau_n.is_some(),
    );
    let formulation = match known {
        (false, true, false) => Formulation::ForwardQW,
        (true, false, false) => Formulation::InverseGW,
        (false, true, true) => Formulation::SensingQTau,
        (true, true, false) => Formulation::DeflectionGQ,
        (true, false, true) => Formulation::DeflectionGTau,
        (false, false, true) => Formulation::ForceTauW,
        (false, false, false) => {
            return Err(RequestError::combination(
                "give --q-mm, --pose or --tau-n (or two of them)",
            ))
        }
        (true, true, true) => {
            return Err(RequestError::combination(
                "pose, q and tau together over-determine the problem",
            ))
        }
    };
    if wrench_is_output(formulation) && request.wrench.is_some() {
        return Err(RequestError::new(
            "wrench",
            format!(
                "the wrench is an output of {}: do not give it",
                formulation_name(formulation)
            ),
        ));
    }
    Ok(formulation)
}

/// Whether a formulation solves for the wrench (the wrench-sensing ones).
fn wrench_is_output(formulation: Formulation) -> bool {
    matches!(
        formulation,
        Formulation::SensingQTau | Formulation::DeflectionGQ | Formulation::DeflectionGTau
    )
}

/// Writes the knowns of `request` into `state`; a known wrench defaults to zero.
fn apply_knowns(state: &mut RobotState, request: &Request, formulation: Formulation) {
    if let Some(pose) = request.pose {
        state.pose = pose;
    }
    if let Some(q) = &request.q_m {
        state
            .legs
            .iter_mut()
            .zip(q)
            .for_each(|(leg, q)| leg.q_m = *q);
    }
    if let Some(tau) = &request.tau_n {
        state
            .legs
            .iter_mut()
            .zip(tau)
            .for_each(|(leg, tau)| leg.tau_n = *tau);
    }
    if !wrench_is_output(formulation) {
        state.wrench = request.wrench.unwrap_or_else(Vector6::zeros);
    }
}

/// The seed's name of a formulation.
pub fn formulation_name(formulation: Formulation) -> &'static str {
    match formulation {
        Formulation::ForwardQW => "F_qw",
        Formulation::InverseGW => "F_gw",
        Formulation::SensingQTau => "F_qtau",
        Formulation::DeflectionGQ => "F_gq",
        Formulation::DeflectionGTau => "F_gtau",
        Formulation::ForceTauW => "F_tauw",
    }
}
