//! Inverse kinetostatics on a dedicated thread.
//!
//! [`ModelIk`] implements the teleop core's [`InverseKinetostatics`] with the
//! Cosserat-rod solver of pcr-model (formulation `F_gw`: pose and external wrench known,
//! leg displacements unknown), warm-started from its last converged state, and reports
//! the largest bending strain of every tube (seed Sec. 3.8.3). Its forward solves
//! (`F_qw`) start from the configuration last commanded and continue along the legs'
//! straight path from there, as the robot moves: `follow` gives the equilibrium a step's
//! legs reach, which the gate judges before the step is sent (near a fold the rods have
//! two for the same legs, and the inverse may land on the other), and `forward` the one
//! the measured legs reach when the core seeds its commanded state (the model's cold
//! homotopy when that fails), re-anchoring the inverse solver there. [`IkThread`]
//! owns one `ModelIk` on its own OS thread: the tick hands it a [`Job`] and waits for the
//! [`Answer`] no longer than its deadline. After a job that accepted a step or a seed
//! the thread samples the accepted solution's rod centrelines ([`Rods`], for the live
//! view and the record's `/scene`) into a buffer the tick hands back and forth, so that
//! the steps' hot loop allocates nothing once the buffers have grown (a seed, once per
//! start-up or clear, allocates its cold solve).
//!
//! With an approximate `[teleop] ik_model` (seed Sec. 4.2.1) the inverse is that model's
//! legs, solved forward with the Cosserat model (`F_qw`, warm-started): the gate checks
//! the strain, forces and stability margin of the Cosserat solution of the legs it
//! sends, and the outcome carries the pose error of the approximation.
//!
//! Keeping the deadline is the thread's job as much as the tick's: a step's search
//! stops starting solves once [`SEARCH_BUDGET_FRACTION`] of the deadline is spent and
//! answers with the best fraction found, and a job the tick has already given up on is
//! dropped unsolved, so one slow search never makes the next ticks miss theirs too.

use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Vector3, Vector6};
use pcr_model::approximate::{ApproximateError, ApproximateKind, ApproximateModel};
use pcr_model::params::RobotParams;
use pcr_model::scenario::{benchmark_options, cold_inverse};
use pcr_model::{Formulation, MatrixWorkspace, ParamError, Robot, RobotState, SolveError, Solver};
use pcr_teleop::ik::{ForwardOutcome, ModelError, LEGS};
use pcr_teleop::search::{run_job, Answer, Job};
use pcr_teleop::settings::IkModel;
use pcr_teleop::stiffness::{StiffnessGain, StiffnessRefusal};
use pcr_teleop::{IkOutcome, IkStatus, InverseKinetostatics};
use tokio::sync::oneshot;

use crate::stiffness::StiffnessDesigner;

/// Why the solver could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum IkSetupError {
    /// The robot parameters are invalid.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The robot has a leg count the teleop core does not drive.
    #[error("the robot has {0} legs; the gripper PCR has {LEGS}")]
    LegCount(usize),
    /// The home pose (q = 0) or its inverse could not be solved.
    #[error("home pose: {0}")]
    Home(#[from] SolveError),
    /// The approximate model cannot be built for this robot.
    #[error("ik_model: {0}")]
    Approximate(#[from] ApproximateError),
    /// The thread could not be spawned.
    #[error("cannot start the IK thread: {0}")]
    Spawn(#[from] std::io::Error),
    /// The force sensing of `[teleop.sensing]` cannot be set up.
    #[error("teleop.sensing: {0}")]
    Sensing(String),
}

/// Share of a job's deadline in which a search may start solves; the rest covers the
/// solve under way (at most the iteration cap) and the rod sampling.
pub const SEARCH_BUDGET_FRACTION: f64 = 0.75;

/// Smallest continuation step of a teleoperation step's solve: a one-tick step that a
/// direct Newton solve misses is continued from the last solution in at most three
/// halvings. Past the edge of the workspace the default (1/1024) spent ~20 ms, most of a
/// tick's deadline, before failing (the soak), and the step is tried again next tick.
pub const STEP_MIN_CONTINUATION: f64 = 1.0 / 8.0;

/// The solver options of the steps (and of the sensing thread's warm solves): the
/// benchmark's tolerances (1 um, 1e-6 N), a coarse continuation.
pub(crate) fn step_options() -> pcr_model::SolverOptions {
    pcr_model::SolverOptions {
        min_continuation_step: STEP_MIN_CONTINUATION,
        ..benchmark_options()
    }
}

/// The pcr-model solver behind the teleop core's solver trait.
#[derive(Debug, Clone)]
pub struct ModelIk {
    /// Until when the current search may start solves (None: no limit).
    budget_until: Option<Instant>,
    solver: Solver,
    /// `F_qw`, for the seed's forward solve (and the approximate models' legs).
    forward: Solver,
    /// `F_qw` with the steps' coarse continuation, for the follow of a chosen step (one
    /// tick of leg travel from the commanded configuration).
    follower: Solver,
    last: RobotState,
    trial: RobotState,
    /// The configuration last commanded: the seed, or the last followed step the gate
    /// passed ([`InverseKinetostatics::keep_accepted`]); every follow starts from it.
    accepted: RobotState,
    /// Buffers of the compliance behind every converged solve's stability margin.
    matrices: MatrixWorkspace,
    /// The approximate model that chooses the legs (`None`: the Cosserat inverse).
    approximate: Option<ApproximateModel>,
    /// The external wrench on the end effector every solve assumes, `[F; M]` (the
    /// sensed tip load, [`InverseKinetostatics::set_tip_wrench`]).
    tip_wrench: Vector6<f64>,
    /// The stiffness mode's gain designer, with `[teleop.stiffness]`.
    stiffness: Option<StiffnessDesigner>,
}

/// The six rods of a solution as drawn: each centreline sampled at the integration
/// grid (`integration_steps + 1` points from the base hole to the platform, base
/// frame, m) and each rod's largest bending strain.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rods {
    /// Centreline points of each rod, base to tip.
    pub points_m: [Vec<Vector3<f64>>; LEGS],
    /// Largest bending strain of each rod.
    pub strain: [f64; LEGS],
}

impl ModelIk {
    /// A solver for `params`, warm-started at the home pose (q = 0, no load), which
    /// it also returns.
    pub fn at_home(params: RobotParams) -> Result<(Self, Isometry3<f64>), IkSetupError> {
        Self::at_home_with(params, IkModel::Cosserat)
    }

    /// A solver for `params` whose inverse is `model` (`[teleop] ik_model`), warm-started
    /// at the home pose, which it also returns.
    pub fn at_home_with(
        params: RobotParams,
        model: IkModel,
    ) -> Result<(Self, Isometry3<f64>), IkSetupError> {
        let robot = Robot::new(params)?;
        if robot.leg_count() != LEGS {
            return Err(IkSetupError::LegCount(robot.leg_count()));
        }
        let home = forward_home(&robot)?;
        let forward = Solver::new(robot.clone(), Formulation::ForwardQW, benchmark_options());
        let follower = Solver::new(robot.clone(), Formulation::ForwardQW, step_options());
        let matrices = MatrixWorkspace::new(robot.clone());
        let mut cold = Solver::new(robot.clone(), Formulation::InverseGW, benchmark_options());
        let (state, _) = cold_inverse(&mut cold, home)?;
        let mut solver = Solver::new(robot, Formulation::InverseGW, step_options());
        solver.set_anchor(&state);
        let approximate = approximate_kind(model)
            .map(|kind| ApproximateModel::new(kind, solver.robot(), &state))
            .transpose()?;
        Ok((
            Self {
                budget_until: None,
                solver,
                forward,
                follower,
                trial: state.clone(),
                accepted: state.clone(),
                last: state,
                matrices,
                approximate,
                tip_wrench: Vector6::zeros(),
                stiffness: None,
            },
            home,
        ))
    }

    /// This solver designing the stiffness mode's gains with `designer`
    /// ([`InverseKinetostatics::stiffness_gain`]).
    pub fn with_stiffness(mut self, designer: Option<StiffnessDesigner>) -> Self {
        self.stiffness = designer;
        self
    }

    /// The robot it solves.
    pub fn robot(&self) -> &Robot {
        self.solver.robot()
    }

    /// Samples the rods of the last accepted solution (the home pose until a step is
    /// accepted) into `rods`, reusing its buffers.
    pub fn sample_rods(&self, rods: &mut Rods) {
        let robot = self.solver.robot();
        for (i, (points, strain)) in rods.points_m.iter_mut().zip(&mut rods.strain).enumerate() {
            points.clear();
            *strain = robot.leg_strain(i, &self.accepted.legs[i], Some(points));
        }
    }
}

/// The approximate model of `model`, if it is one.
fn approximate_kind(model: IkModel) -> Option<ApproximateKind> {
    match model {
        IkModel::Cosserat => None,
        IkModel::Rigid6 => Some(ApproximateKind::Rigid6),
        IkModel::Rigid18 => Some(ApproximateKind::Rigid18),
        IkModel::ConstantJacobian => Some(ApproximateKind::ConstantJacobian),
    }
}

/// How far `reached` is from `target`.
fn model_error(reached: &Isometry3<f64>, target: &Isometry3<f64>) -> ModelError {
    ModelError {
        position_m: (reached.translation.vector - target.translation.vector).norm(),
        angle_rad: target.rotation.angle_to(&reached.rotation),
    }
}

/// The outcome of a solve that ended in `state`; the stability margin is computed for
/// converged states only (the gate refuses the others before looking at it).
fn outcome(
    robot: &Robot,
    matrices: &mut MatrixWorkspace,
    status: IkStatus,
    state: &RobotState,
    iterations: usize,
) -> IkOutcome {
    let strains = robot.strains(state);
    let compliance_m_per_n = match status {
        IkStatus::Converged => matrices.stability_margin(state),
        _ => f64::INFINITY,
    };
    IkOutcome {
        status,
        q_m: std::array::from_fn(|i| state.legs[i].q_m),
        tau_n: std::array::from_fn(|i| state.legs[i].tau_n),
        max_strain: std::array::from_fn(|i| strains[i]),
        compliance_m_per_n,
        iterations: u32::try_from(iterations).unwrap_or(u32::MAX),
        model_error: None,
    }
}

/// Solves `F_qw` (`forward`) for `legs_m` under the tip load `wrench` into `trial`,
/// warm from `commanded` and, when that misses, continued from it along the straight
/// path of the legs (and of the load): what the robot does when sent them from there.
fn forward_from(
    forward: &mut Solver,
    commanded: &RobotState,
    legs_m: &[f64; LEGS],
    wrench: &Vector6<f64>,
    trial: &mut RobotState,
) -> Result<pcr_model::SolveStats, SolveError> {
    trial.clone_from(commanded);
    for (leg, q) in trial.legs.iter_mut().zip(legs_m) {
        leg.q_m = *q;
    }
    trial.wrench = *wrench;
    forward.set_anchor(commanded);
    forward.solve(trial)
}

/// `trial` solved by `solver` warm from `anchor`, and with the model's cold homotopy when
/// that does not converge; `None` when neither does.
pub fn solve_warm_or_cold(
    solver: &mut Solver,
    anchor: &RobotState,
    mut trial: RobotState,
) -> Option<RobotState> {
    solver.set_anchor(anchor);
    match solver.solve(&mut trial) {
        Ok(stats) if stats.residual_norm <= 1.0 => Some(trial),
        _ => solver
            .solve_cold(&trial)
            .ok()
            .filter(|(_, stats)| stats.residual_norm <= 1.0)
            .map(|(state, _)| state),
    }
}

/// The solved state with every leg at home (q = 0) and no external load.
pub fn home_state(robot: &Robot) -> Result<RobotState, SolveError> {
    let mut forward = Solver::new(robot.clone(), Formulation::ForwardQW, benchmark_options());
    let z = robot.params().nominal_length_m;
    let mut home = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), &[0.0; LEGS]);
    forward.solve(&mut home)?;
    Ok(home)
}

/// The end-effector pose with every leg at home (q = 0) and no external load.
pub fn forward_home(robot: &Robot) -> Result<Isometry3<f64>, SolveError> {
    home_state(robot).map(|home| home.pose)
}

impl InverseKinetostatics for ModelIk {
    fn may_continue(&self) -> bool {
        self.budget_until.is_none_or(|until| Instant::now() < until)
    }

    fn keep_accepted(&mut self) {
        // The gate passed the last follow, a converged solve, which became `last`.
        self.accepted.clone_from(&self.last);
    }

    fn follow(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        let solved = forward_from(
            &mut self.follower,
            &self.accepted,
            legs_m,
            &self.tip_wrench,
            &mut self.trial,
        );
        let outcome = self.finish(solved);
        let pose = match outcome.status {
            IkStatus::Converged => self.last.pose,
            _ => self.trial.pose,
        };
        ForwardOutcome {
            status: outcome.status,
            pose,
            outcome,
        }
    }

    fn forward(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        // Along the legs' path from the configuration last commanded (after a clear the
        // legs are near it, and the robot went from there), the model's cold homotopy
        // when that fails (at start-up, from home).
        let solved = match forward_from(
            &mut self.forward,
            &self.accepted,
            legs_m,
            &self.tip_wrench,
            &mut self.trial,
        ) {
            Ok(stats) if stats.residual_norm <= 1.0 => Ok((self.trial.clone(), stats)),
            _ => self.forward.solve_cold(&self.trial),
        };
        let knowns = &self.trial;
        match solved {
            Ok((state, stats)) if stats.residual_norm <= 1.0 => {
                // The inverse solver continues from the measured configuration.
                self.solver.reset();
                self.solver.set_anchor(&state);
                self.trial.clone_from(&state);
                self.accepted.clone_from(&state);
                self.last = state;
                ForwardOutcome {
                    status: IkStatus::Converged,
                    pose: self.last.pose,
                    outcome: outcome(
                        self.solver.robot(),
                        &mut self.matrices,
                        IkStatus::Converged,
                        &self.last,
                        stats.iterations,
                    ),
                }
            }
            Ok((state, stats)) => ForwardOutcome {
                status: IkStatus::NotConverged,
                pose: state.pose,
                outcome: outcome(
                    self.solver.robot(),
                    &mut self.matrices,
                    IkStatus::NotConverged,
                    &state,
                    stats.iterations,
                ),
            },
            Err(e) => {
                let status = match e.kind {
                    pcr_model::FailureKind::MaxIterations => IkStatus::NotConverged,
                    _ => IkStatus::Failed,
                };
                ForwardOutcome {
                    status,
                    pose: knowns.pose,
                    outcome: outcome(
                        self.solver.robot(),
                        &mut self.matrices,
                        status,
                        knowns,
                        e.stats.iterations,
                    ),
                }
            }
        }
    }

    fn set_tip_wrench(&mut self, wrench: &[f64; 6]) {
        self.tip_wrench = Vector6::from_column_slice(wrench);
    }

    fn stiffness_gain(&mut self, pose: &Isometry3<f64>) -> Result<StiffnessGain, StiffnessRefusal> {
        // From the configuration last commanded: the robot stands there.
        match self.stiffness.as_mut() {
            Some(designer) => designer.design(&self.accepted, pose),
            None => Err(StiffnessRefusal::NotConfigured),
        }
    }

    fn solve(&mut self, target: &Isometry3<f64>) -> IkOutcome {
        self.trial.clone_from(&self.last);
        self.trial.wrench = self.tip_wrench;
        let Some(model) = self.approximate.as_mut() else {
            self.trial.pose = *target;
            let solved = self.solver.solve(&mut self.trial);
            return self.finish(solved);
        };
        let mut q_m = [0.0; LEGS];
        model.inverse(target, &mut q_m);
        for (leg, q) in self.trial.legs.iter_mut().zip(q_m) {
            leg.q_m = q;
        }
        let solved = self.forward.solve(&mut self.trial);
        let mut outcome = self.finish(solved);
        if outcome.status == IkStatus::Converged {
            outcome.model_error = Some(model_error(&self.last.pose, target));
        }
        outcome
    }
}

impl ModelIk {
    /// The outcome of the solve of `self.trial` that ended in `solved`; a converged
    /// solve becomes `self.last`.
    fn finish(&mut self, solved: Result<pcr_model::SolveStats, SolveError>) -> IkOutcome {
        match solved {
            Ok(stats) if stats.residual_norm <= 1.0 => {
                std::mem::swap(&mut self.last, &mut self.trial);
                outcome(
                    self.solver.robot(),
                    &mut self.matrices,
                    IkStatus::Converged,
                    &self.last,
                    stats.iterations,
                )
            }
            Ok(stats) => outcome(
                self.solver.robot(),
                &mut self.matrices,
                IkStatus::NotConverged,
                &self.trial,
                stats.iterations,
            ),
            Err(e) => {
                let status = match e.kind {
                    pcr_model::FailureKind::MaxIterations => IkStatus::NotConverged,
                    _ => IkStatus::Failed,
                };
                outcome(
                    self.solver.robot(),
                    &mut self.matrices,
                    status,
                    &self.last,
                    e.stats.iterations,
                )
            }
        }
    }
}

/// A job answered by the IK thread, with its compute time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedResult {
    /// The job's answer.
    pub result: Answer,
    /// Wall time the job took on the IK thread (the search and the rod sampling).
    pub solve_time: Duration,
    /// Jobs the tick had given up on (missed deadlines) that the thread dropped
    /// unsolved since its previous answer.
    pub stale_dropped: u32,
}

/// The IK thread's answer to one job.
#[derive(Debug, Clone, PartialEq)]
pub struct IkAnswer {
    /// The search and its time.
    pub timed: TimedResult,
    /// The rods of the accepted solution when the job accepted a step or a seed;
    /// otherwise the buffer handed in with the job, as it was.
    pub rods: Rods,
}

struct Request {
    job: Job,
    rods: Rods,
    /// Until when the search may start solves.
    budget_until: Instant,
    reply: oneshot::Sender<IkAnswer>,
}

/// The IK thread: owns the warm-started solver, answers one job at a time.
#[derive(Debug)]
pub struct IkThread {
    jobs: Option<mpsc::Sender<Request>>,
    thread: Option<JoinHandle<()>>,
}

impl IkThread {
    /// Starts the thread with `solver`.
    pub fn spawn(mut solver: ModelIk) -> Result<Self, IkSetupError> {
        let (jobs, inbox) = mpsc::channel::<Request>();
        let thread = std::thread::Builder::new()
            .name("pcrd-ik".into())
            .spawn(move || {
                let mut stale_dropped = 0;
                for Request {
                    job,
                    mut rods,
                    budget_until,
                    reply,
                } in inbox
                {
                    if reply.is_closed() {
                        stale_dropped += 1;
                        continue;
                    }
                    let started = Instant::now();
                    solver.budget_until = Some(budget_until);
                    let result = run_job(&mut solver, &job);
                    let accepted = match &result {
                        Answer::Step(step) => step.accepted.is_some(),
                        Answer::Seed(seed) => seed.forward.status == IkStatus::Converged,
                        Answer::Legs(legs) => legs.verdict.is_ok(),
                        Answer::Stiffness(_) => false,
                    };
                    if accepted {
                        solver.sample_rods(&mut rods);
                    }
                    // The tick may have given up on this job (deadline): that is fine.
                    let _ = reply.send(IkAnswer {
                        timed: TimedResult {
                            result,
                            solve_time: started.elapsed(),
                            stale_dropped,
                        },
                        rods,
                    });
                    stale_dropped = 0;
                }
            })?;
        Ok(Self {
            jobs: Some(jobs),
            thread: Some(thread),
        })
    }

    /// Does `job` and waits for the answer at most `deadline`; `None` when the thread
    /// missed it (the late answer is dropped: its job id is stale). `rods` is the
    /// buffer the accepted solution's rods are sampled into (empty the first time).
    pub async fn run(&self, job: Job, rods: Rods, deadline: Duration) -> Option<IkAnswer> {
        let (reply, answer) = oneshot::channel();
        let budget_until = Instant::now() + deadline.mul_f64(SEARCH_BUDGET_FRACTION);
        self.jobs
            .as_ref()?
            .send(Request {
                job,
                rods,
                budget_until,
                reply,
            })
            .ok()?;
        tokio::time::timeout(deadline, answer).await.ok()?.ok()
    }
}

impl Drop for IkThread {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pcr_teleop::board::CABLES;
    use pcr_teleop::gate::Positions;
    use pcr_teleop::search::{SeedJob, SeedReach};

    /// The shipped bench session's robot.
    fn shipped_config() -> pcr_config::Config {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
        pcr_config::load_session(path).unwrap().0
    }

    fn thread() -> IkThread {
        let config = shipped_config();
        let (solver, _) = ModelIk::at_home(config.robot.params).unwrap();
        IkThread::spawn(solver).unwrap()
    }

    fn seed(id: u64, leg_mm: f64) -> Job {
        Job::Seed(SeedJob {
            tip_wrench: [0.0; 6],
            id,
            measured: Positions {
                legs_m: [leg_mm * 1e-3, 0.0, -leg_mm * 1e-3, 0.0, leg_mm * 1e-3, 0.0],
                cables_m: [0.0; CABLES],
            },
            reach: SeedReach::Anywhere,
        })
    }

    #[tokio::test]
    async fn a_job_the_tick_gave_up_on_is_dropped_unsolved() {
        let ik = thread();
        // Four jobs sent at once and given up on at once: the thread is still solving
        // the first (a forward solve far from its warm start) when the tick has left
        // the others, which it must then drop unsolved.
        let give_up = |id, leg_mm| ik.run(seed(id, leg_mm), Rods::default(), Duration::ZERO);
        let missed = tokio::join!(
            give_up(1, 3.0),
            give_up(2, -3.0),
            give_up(3, 3.0),
            give_up(4, -3.0)
        );
        assert!(missed.0.is_none() && missed.1.is_none() && missed.2.is_none());
        assert!(missed.3.is_none());
        let answer = ik
            .run(seed(5, 1.0), Rods::default(), Duration::from_secs(10))
            .await
            .unwrap();
        assert_eq!(answer.timed.result.job_id(), 5);
        assert!(
            answer.timed.stale_dropped >= 1,
            "a job given up on was solved: {} dropped",
            answer.timed.stale_dropped
        );
    }

    /// Finding 23 of the soak: leg 1 jammed 1 mm short of the last commanded legs while
    /// the others went on; the measured legs are past a fold the model loses its
    /// equilibrium at. The way back's seed (along the legs' path from the configuration
    /// kept, never the cold homotopy) fails there and finds the robot again part of the
    /// way back, where it seeds.
    #[test]
    fn a_way_back_seed_finds_the_jammed_robot_again_on_the_way_to_the_last_commanded_legs() {
        let config = shipped_config();
        let (mut solver, _) = ModelIk::at_home(config.robot.params).unwrap();
        let mm = |q: [f64; LEGS]| q.map(|v| v * 1e-3);
        let commanded = mm([-1.076, -2.184, 3.891, -1.251, -2.202, -0.917]);
        let measured = mm([-0.078, -2.207, 3.518, -1.295, -2.226, -0.950]);
        let between = |share: f64| -> [f64; LEGS] {
            std::array::from_fn(|i| measured[i] + share * (commanded[i] - measured[i]))
        };
        let status = |solver: &mut ModelIk, legs_m, reach| {
            let job = Job::Seed(SeedJob {
                tip_wrench: [0.0; 6],
                id: 1,
                measured: Positions {
                    legs_m,
                    cables_m: [0.0; CABLES],
                },
                reach,
            });
            match run_job(solver, &job) {
                Answer::Seed(seed) => seed.forward.status,
                _ => panic!("a seed job gets a seed answer"),
            }
        };
        // The soak's robot stood at the commanded legs (reached along its setpoints).
        for k in 1..=20 {
            let share = f64::from(k) / 20.0;
            let legs = std::array::from_fn(|i| share * commanded[i]);
            let reached = status(&mut solver, legs, SeedReach::Anywhere);
            assert_eq!(reached, IkStatus::Converged, "step {k}");
        }
        let along = SeedReach::AlongPath;
        assert_ne!(status(&mut solver, measured, along), IkStatus::Converged);
        assert_ne!(
            status(&mut solver, between(0.75), along),
            IkStatus::Converged
        );
        // A single solve from the kept configuration bridges 15 % of the line (the
        // soak's path, solved in small steps, held to 36 %): the way back seeds there.
        assert_eq!(
            status(&mut solver, between(0.9), along),
            IkStatus::Converged
        );
    }

    #[test]
    fn the_solver_allows_solves_until_its_budget_ends() {
        let config = shipped_config();
        let (mut solver, _) = ModelIk::at_home(config.robot.params).unwrap();
        assert!(solver.may_continue(), "no budget, no limit");
        solver.budget_until = Some(Instant::now() + Duration::from_secs(60));
        assert!(solver.may_continue());
        solver.budget_until = Some(Instant::now());
        assert!(!solver.may_continue());
    }

    /// The pose the soak reached (strain 1.3 %, every leg in its stroke) is past an
    /// elastic limit point: the solver reports it unstable and the gate refuses it,
    /// while the start of the same path passes.
    #[test]
    fn the_solver_reports_the_soaks_snap_through_pose_as_unstable() {
        use nalgebra::{Translation3, UnitQuaternion};
        use pcr_teleop::gate::{check_solution, Limits, Rejection, StepReference, TrackingLimits};
        use pcr_teleop::settings::{ActuatorSettings, GateSettings};
        let config = shipped_config();
        let (mut solver, home) = ModelIk::at_home(config.robot.params).unwrap();
        let limits = Limits::new(
            &GateSettings::default(),
            &ActuatorSettings::default(),
            25.0,
            TrackingLimits {
                leg_m: 1.0,
                cable_m: 1.0,
            },
        );
        let far = Isometry3::from_parts(
            Translation3::new(-7.7389e-3, -3.0760e-3, 43.2074e-3),
            UnitQuaternion::from_scaled_axis(Vector3::new(3.60, 4.78, -0.125).map(f64::to_radians)),
        );
        let mut verdicts = Vec::new();
        for k in 1..=20 {
            let target = pcr_teleop::motion::interpolate(&home, &far, f64::from(k) / 20.0);
            let outcome = solver.solve(&target);
            assert_eq!(outcome.status, IkStatus::Converged, "step {k}");
            let at = Positions {
                legs_m: outcome.q_m,
                cables_m: [0.0; CABLES],
            };
            let reference = StepReference {
                commanded: at,
                measured: at,
                compliance_m_per_n: limits.max_compliance_m_per_n,
                max_strain: limits.strain_limit,
            };
            verdicts.push(check_solution(
                &limits,
                &outcome,
                &[0.0; CABLES],
                &reference,
            ));
        }
        assert_eq!(verdicts[0], Ok(()));
        assert!(
            matches!(
                verdicts[19],
                Err(Rejection::Unstable { compliance_m_per_n }) if compliance_m_per_n.is_infinite()
            ),
            "{:?}",
            verdicts[19]
        );
    }

    /// Every IK back-end drives the robot along a path from home that bends it ever
    /// harder: the first step passes the gate (the approximate ones with their pose
    /// error reported, the Cosserat one at its target), and the gate refuses the
    /// Cosserat strain of each back-end's legs once it is over the limit.
    #[test]
    fn every_back_end_drives_and_the_gate_refuses_its_over_strain() {
        use nalgebra::{Translation3, UnitQuaternion};
        use pcr_teleop::gate::{check_solution, Limits, Rejection, StepReference, TrackingLimits};
        use pcr_teleop::settings::{ActuatorSettings, GateSettings};
        let config = shipped_config();
        let mut limits = Limits::new(
            &GateSettings::default(),
            &ActuatorSettings::default(),
            25.0,
            TrackingLimits {
                leg_m: 1.0,
                cable_m: 1.0,
            },
        );
        // Along this path the robot reaches an elastic limit point at about 1.7 %
        // strain, before NiTi's 2.5 %, and the stability margin (5 mm/N) refuses it
        // near 1 %: with spring steel's 1 % limit and a margin of 1 m/N (finite, so an
        // unstable state is still refused) the strain check is the one to show.
        limits.strain_limit = 0.01;
        limits.max_compliance_m_per_n = 1.0;
        for model in [
            IkModel::Cosserat,
            IkModel::Rigid6,
            IkModel::Rigid18,
            IkModel::ConstantJacobian,
        ] {
            let (mut solver, home) =
                ModelIk::at_home_with(config.robot.params.clone(), model).unwrap();
            // 8 mm sideways and an 80 deg tilt: far past the strain limit.
            let far = home
                * Isometry3::from_parts(
                    Translation3::new(8e-3, 0.0, 0.0),
                    UnitQuaternion::from_scaled_axis(Vector3::y() * 80_f64.to_radians()),
                );
            let mut first_refusal = None;
            for k in 1..=80 {
                let target = pcr_teleop::motion::interpolate(&home, &far, f64::from(k) / 80.0);
                let outcome = solver.solve(&target);
                let at = Positions {
                    legs_m: outcome.q_m,
                    cables_m: [0.0; CABLES],
                };
                let reference = StepReference {
                    commanded: at,
                    measured: at,
                    compliance_m_per_n: limits.max_compliance_m_per_n,
                    max_strain: limits.strain_limit,
                };
                let verdict = check_solution(&limits, &outcome, &[0.0; CABLES], &reference);
                if k == 1 {
                    assert_eq!(verdict, Ok(()), "{model:?}");
                    let error = outcome.model_error;
                    match model {
                        IkModel::Cosserat => assert_eq!(error, None),
                        _ => {
                            let e = error.unwrap_or_else(|| panic!("{model:?}: no error"));
                            assert!(e.position_m > 0.0 && e.position_m < 5e-4, "{model:?} {e:?}");
                            assert!(e.angle_rad < 1e-2, "{model:?} {e:?}");
                        }
                    }
                }
                if let Err(rejection) = verdict {
                    first_refusal = Some((rejection, outcome));
                    break;
                }
            }
            let (rejection, outcome) =
                first_refusal.unwrap_or_else(|| panic!("{model:?}: every step passed"));
            let strain = outcome.max_strain.iter().copied().fold(0.0, f64::max);
            assert!(
                matches!(rejection, Rejection::StrainLimit { .. }),
                "{model:?}: {rejection:?} at strain {strain}"
            );
            assert!(strain > limits.strain_limit, "{model:?}: {strain}");
        }
    }

    /// The gripper robot has more than one equilibrium for the legs the soak's robot
    /// was seeded at: reached along the legs' path from home, 2.00 % strain; from another
    /// configuration, 2.03 % and an end effector 0.6 mm away. `follow` (and the seed's
    /// `forward`) give the one the robot reaches from the configuration last commanded,
    /// which is what the gate must judge: the soak's daemon had judged a step's inverse
    /// at 2.39 % that the robot, moving its legs, reached at 2.50 % and beyond.
    #[test]
    fn the_legs_are_followed_from_the_commanded_configuration_to_its_equilibrium() {
        let config = shipped_config();
        let legs_m = [238e-6, -532e-6, 3784e-6, 58e-6, -385e-6, 501e-6];
        let elsewhere_m = [1037e-6, -1591e-6, 3133e-6, -1199e-6, 706e-6, 1490e-6];
        let strain = |o: &ForwardOutcome| o.outcome.worst_strain();
        // Seeded there along the legs' path from home.
        let (mut from_home, _) = ModelIk::at_home(config.robot.params.clone()).unwrap();
        let a = from_home.forward(&legs_m);
        assert_eq!(a.status, IkStatus::Converged);
        // Walked there from the other configuration (seeded first) a tick of travel at a
        // time, each step followed and kept as the search does.
        let (mut solver, _) = ModelIk::at_home(config.robot.params).unwrap();
        assert_eq!(solver.forward(&elsewhere_m).status, IkStatus::Converged);
        let ticks = 10;
        let mut c = None;
        for k in 1..=ticks {
            let f = f64::from(k) / f64::from(ticks);
            let step_m = std::array::from_fn(|i| elsewhere_m[i] + f * (legs_m[i] - elsewhere_m[i]));
            let followed = solver.follow(&step_m);
            assert_eq!(followed.status, IkStatus::Converged, "tick {k}");
            assert_eq!(followed.outcome.q_m, step_m);
            solver.keep_accepted();
            c = Some(followed);
        }
        let c = c.unwrap();
        let apart_m = (a.pose.translation.vector - c.pose.translation.vector).norm();
        assert!(
            apart_m > 0.3e-3,
            "two equilibria, {:.3} mm apart",
            apart_m * 1e3
        );
        assert!((strain(&a) - 0.02005).abs() < 5e-5, "{}", strain(&a));
        assert!((strain(&c) - 0.02031).abs() < 5e-5, "{}", strain(&c));
        // Not kept, a follow moves nothing: the next one starts where the last did.
        let again = solver.follow(&legs_m);
        assert!((again.pose.translation.vector - c.pose.translation.vector).norm() < 1e-6);
        // The seed follows the same path: from the commanded configuration, not from
        // whatever the solver tried last (here the other equilibrium).
        solver.last.clone_from(&from_home.last);
        let seeded = solver.forward(&legs_m);
        assert!((seeded.pose.translation.vector - c.pose.translation.vector).norm() < 1e-6);
    }
}
