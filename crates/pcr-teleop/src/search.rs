//! The step search that runs beside the solver: solve the proposed step, gate it, and
//! when it fails find the largest fraction of it that passes by bisection.
//!
//! This is the part of a tick that belongs on the IK thread: it owns no state, takes
//! an [`IkJob`] built by the tick ([`crate::teleop::Teleop::plan`]) and a solver, and
//! returns a [`StepResult`] for [`crate::teleop::Teleop::complete`]. Fraction 0 (the
//! last accepted pose with its setpoints) is always valid, so a step either advances
//! or holds; it never jumps and the rejected part is forgotten (no wind-up).
//!
//! Bisection alone would stick to a limit: once the pose sits on it, every fraction of
//! an outward step fails. So after bisecting, what is left of the step is tried one
//! base-frame axis at a time (x, y, z, rx, ry, rz) and every axis whose remainder
//! passes is kept: the blocked direction stops while the others carry on, and the
//! operator slides along the limit. The step chosen is then gated once more where the
//! robot goes: its legs solved forward from the commanded configuration
//! ([`InverseKinetostatics::follow`]), since near a fold the rods have more than one
//! equilibrium for the same legs and the inverse may have found one the robot does not
//! reach. A full search costs at most `1 + max_bisections + 6 + 1` solves, fewer when
//! the solver's time runs out ([`InverseKinetostatics::may_continue`]): the search then
//! answers with what it has.
//! When nothing passed because the solver did not converge, one more solve of the last
//! accepted pose tells an unreachable target (a hold at the workspace's edge) from a
//! solver that has stopped working ([`StepResult::held_pose_solves`]).

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use crate::board::CABLES;
use crate::gate::{check_solution, Limits, Positions, Rejection, StepReference};
use crate::gripper::CableMap;
use crate::ik::{ForwardOutcome, IkOutcome, IkStatus, InverseKinetostatics, LEGS};
use crate::motion::interpolate;
use crate::stiffness::{StiffnessGain, StiffnessRefusal};

/// Work for the IK thread: a step to search, or the forward solve that seeds the
/// commanded state from the measured legs.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // moved once a tick; a Box would allocate on the tick
pub enum Job {
    /// Search a step of the engaged operator.
    Step(IkJob),
    /// Find the pose of the measured legs.
    Seed(SeedJob),
    /// Design the stiffness mode's gain at a commanded pose (switching the mode on).
    Stiffness(StiffnessJob),
    /// Gate the stiffness loop's leg setpoints where the robot goes.
    Legs(LegsJob),
}

/// The IK thread's answer to a [`Job`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // moved once a tick; a Box would allocate on the tick
pub enum Answer {
    /// The answer to [`Job::Step`].
    Step(StepResult),
    /// The answer to [`Job::Seed`].
    Seed(SeedResult),
    /// The answer to [`Job::Stiffness`].
    Stiffness(StiffnessAnswer),
    /// The answer to [`Job::Legs`].
    Legs(LegsResult),
}

/// The design of the stiffness mode's gain at the commanded pose `g_d`, handed from the
/// tick to the IK thread when the mode is switched on
/// ([`InverseKinetostatics::stiffness_gain`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessJob {
    /// Identifies the job; the result must carry it back.
    pub id: u64,
    /// The commanded pose `g_d`.
    pub pose: Isometry3<f64>,
}

/// The gain of a [`StiffnessJob`], or why there is none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessAnswer {
    /// The job this answers.
    pub job_id: u64,
    /// The gain, or why it was refused.
    pub gain: Result<StiffnessGain, StiffnessRefusal>,
}

/// Leg setpoints of the stiffness loop to gate, handed from the tick to the IK thread:
/// solved forward from the commanded configuration under the sensed load
/// ([`InverseKinetostatics::follow`]), then gated as a step is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegsJob {
    /// Identifies the job; the result must carry it back.
    pub id: u64,
    /// The leg setpoints, m.
    pub legs_m: [f64; LEGS],
    /// The last accepted pose (where the legs last commanded put the robot).
    pub from: Isometry3<f64>,
    /// The setpoints last sent and the positions last measured.
    pub reference: StepReference,
    /// The jaw angles this tick commands, rad.
    pub jaw_rad: [f64; 2],
    /// The gate's limits.
    pub limits: Limits,
    /// Leg and jaw to cable map.
    pub cable_map: CableMap,
    /// The tip wrench to solve under ([`InverseKinetostatics::set_tip_wrench`]).
    pub tip_wrench: [f64; 6],
}

/// The gate's verdict on a [`LegsJob`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegsResult {
    /// The job this answers.
    pub job_id: u64,
    /// Where the legs take the robot (its outcome's legs the job's).
    pub followed: ForwardOutcome,
    /// The cable setpoints with those legs, m.
    pub cables_m: [f64; CABLES],
    /// The gate's verdict; passed, the configuration is kept as the commanded one.
    pub verdict: Result<(), Rejection>,
    /// When the follow did not converge: whether the last accepted pose still solves
    /// under the load (`Some(true)`: the new legs lie where the model finds no
    /// equilibrium from the commanded configuration, a hold like any limit, as for a
    /// step's [`StepResult::held_pose_solves`]; `Some(false)`: the solver has stopped
    /// working).
    pub held_pose_solves: Option<bool>,
}

/// A forward solve of the measured legs, handed from the tick to the IK thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedJob {
    /// Identifies the job; the result must carry it back.
    pub id: u64,
    /// The positions the board measured.
    pub measured: Positions,
    /// Where the solve may look.
    pub reach: SeedReach,
    /// The tip wrench to solve under ([`InverseKinetostatics::set_tip_wrench`]).
    pub tip_wrench: [f64; 6],
}

/// Where a seed's forward solve looks for the measured legs' equilibrium.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeedReach {
    /// Along the legs' path from the configuration last kept, then anywhere (the
    /// model's cold homotopy, which can take longer than a tick): at start-up and after
    /// a clear ([`InverseKinetostatics::forward`]).
    Anywhere,
    /// Along the legs' path from the configuration last kept only
    /// ([`InverseKinetostatics::follow`], a tick's worth of solving), and made the warm
    /// start when it converges: every tick of a way back, whose legs approach that
    /// configuration.
    AlongPath,
}

/// The forward solve of a [`SeedJob`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedResult {
    /// The job this answers.
    pub job_id: u64,
    /// The solve.
    pub forward: ForwardOutcome,
}

impl Job {
    /// The job's id.
    pub fn id(&self) -> u64 {
        match self {
            Job::Step(job) => job.id,
            Job::Seed(job) => job.id,
            Job::Stiffness(job) => job.id,
            Job::Legs(job) => job.id,
        }
    }
}

impl Answer {
    /// The id of the job this answers.
    pub fn job_id(&self) -> u64 {
        match self {
            Answer::Step(result) => result.job_id,
            Answer::Seed(result) => result.job_id,
            Answer::Stiffness(result) => result.job_id,
            Answer::Legs(result) => result.job_id,
        }
    }
}

/// Does `job` with `solver`.
pub fn run_job<S: InverseKinetostatics + ?Sized>(solver: &mut S, job: &Job) -> Answer {
    match job {
        Job::Step(job) => Answer::Step(search_step(solver, job)),
        Job::Seed(job) => Answer::Seed(SeedResult {
            job_id: job.id,
            forward: seed(solver, job),
        }),
        Job::Stiffness(job) => Answer::Stiffness(StiffnessAnswer {
            job_id: job.id,
            gain: solver.stiffness_gain(&job.pose),
        }),
        Job::Legs(job) => Answer::Legs(gate_legs(solver, job)),
    }
}

/// Solves the legs of `job` forward from the commanded configuration under its load
/// and gates them; passed, they become the commanded configuration.
pub fn gate_legs<S: InverseKinetostatics + ?Sized>(solver: &mut S, job: &LegsJob) -> LegsResult {
    solver.set_tip_wrench(&job.tip_wrench);
    let followed = solver.follow(&job.legs_m);
    let outcome = IkOutcome {
        q_m: job.legs_m,
        ..followed.outcome
    };
    let cables_m = job.cable_map.cables(&job.legs_m, &job.jaw_rad);
    let verdict = check_solution(&job.limits, &outcome, &cables_m, &job.reference);
    if verdict.is_ok() {
        solver.keep_accepted();
    }
    let held_pose_solves = (followed.status != IkStatus::Converged)
        .then(|| solver.solve(&job.from).status == IkStatus::Converged);
    LegsResult {
        job_id: job.id,
        followed: ForwardOutcome {
            outcome,
            ..followed
        },
        cables_m,
        verdict,
        held_pose_solves,
    }
}

/// The forward solve of a seed job, as far as its reach allows.
fn seed<S: InverseKinetostatics + ?Sized>(solver: &mut S, job: &SeedJob) -> ForwardOutcome {
    solver.set_tip_wrench(&job.tip_wrench);
    let legs = &job.measured.legs_m;
    match job.reach {
        SeedReach::Anywhere => solver.forward(legs),
        SeedReach::AlongPath => {
            let followed = solver.follow(legs);
            if followed.status == IkStatus::Converged {
                // Its path along the legs is the follow's: converged, it seeds from there.
                solver.forward(legs)
            } else {
                followed
            }
        }
    }
}

/// One step to search, handed from the tick to the IK thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkJob {
    /// Identifies the job; the result must carry it back.
    pub id: u64,
    /// The last accepted pose (fraction 0).
    pub from: Isometry3<f64>,
    /// The proposed pose (fraction 1).
    pub to: Isometry3<f64>,
    /// The setpoints last sent and the positions last measured.
    pub reference: StepReference,
    /// The jaw angles this tick commands, rad (they set the cables with the legs).
    pub jaw_rad: [f64; 2],
    /// The gate's limits.
    pub limits: Limits,
    /// Leg and jaw to cable map.
    pub cable_map: CableMap,
    /// Solves allowed after a failed full step.
    pub max_bisections: u32,
    /// The tip wrench to solve under ([`InverseKinetostatics::set_tip_wrench`]).
    pub tip_wrench: [f64; 6],
}

/// The search's answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// The job this answers.
    pub job_id: u64,
    /// The solve of the full step.
    pub full_outcome: IkOutcome,
    /// Why the full step was rejected, if it was.
    pub full_rejection: Option<Rejection>,
    /// The accepted (fraction of the) step, if any fraction above 0 passed, also where
    /// the robot goes ([`InverseKinetostatics::follow`]).
    pub accepted: Option<AcceptedStep>,
    /// Why the step the search chose was refused where the robot goes (its legs followed
    /// from the commanded configuration land on another equilibrium, beyond a limit), if
    /// it was: nothing is accepted then, a hold.
    pub followed_rejection: Option<Rejection>,
    /// Solves performed, the full step included.
    pub solves: u32,
    /// When no fraction passed and the full step did not converge: whether the last
    /// accepted pose (fraction 0) still solves. `Some(true)` means the target lies where
    /// the solver does not reach from here (the edge of the workspace, a fold of the
    /// inverse): a hold, like any other limit, not a solver that has stopped working.
    pub held_pose_solves: Option<bool>,
}

/// A step, or a fraction of one, that passed the gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AcceptedStep {
    /// Fraction of the straight-line step accepted before sliding, in [0, 1].
    pub fraction: f64,
    /// Base-frame axes (of x, y, z, rx, ry, rz) whose remainder was then accepted.
    pub slid_axes: u8,
    /// The pose reached.
    pub pose: Isometry3<f64>,
    /// Its solve.
    pub outcome: IkOutcome,
    /// Its cable setpoints, m.
    pub cables_m: [f64; CABLES],
}

/// Solves and gates `job` with `solver`, bisecting when the full step fails, then
/// judges the chosen step again where the robot goes (`follow_step`).
pub fn search_step<S: InverseKinetostatics + ?Sized>(solver: &mut S, job: &IkJob) -> StepResult {
    solver.set_tip_wrench(&job.tip_wrench);
    let full = try_fraction(solver, job, 1.0);
    let mut result = StepResult {
        job_id: job.id,
        full_outcome: full.outcome,
        full_rejection: full.verdict.err(),
        accepted: full.verdict.ok(),
        followed_rejection: None,
        solves: 1,
        held_pose_solves: None,
    };
    if result.accepted.is_none() {
        bisect(solver, job, &mut result);
        slide(solver, job, &mut result);
    }
    follow_step(solver, job, &mut result);
    if result.accepted.is_none() && result.full_outcome.status != IkStatus::Converged {
        // Whatever the time left: one warm solve of a solved pose.
        result.held_pose_solves = Some(solver.solve(&job.from).status == IkStatus::Converged);
        result.solves += 1;
    }
    result
}

/// Gates the chosen step once more with the equilibrium its legs reach from the
/// commanded configuration ([`InverseKinetostatics::follow`], whatever the time left,
/// like the full step): the robot moves its legs, it does not jump to whichever
/// equilibrium the inverse found. Passing, that configuration is kept and its strain
/// and margin are the step's; refused, nothing is accepted.
fn follow_step<S: InverseKinetostatics + ?Sized>(
    solver: &mut S,
    job: &IkJob,
    result: &mut StepResult,
) {
    let Some(step) = result.accepted else {
        return;
    };
    let followed = solver.follow(&step.outcome.q_m);
    result.solves += 1;
    // The legs are the step's (the followed solve's by definition); what they reach,
    // its forces, strain and margin, is the followed equilibrium's.
    let outcome = IkOutcome {
        q_m: step.outcome.q_m,
        model_error: step.outcome.model_error,
        ..followed.outcome
    };
    match check_solution(&job.limits, &outcome, &step.cables_m, &job.reference) {
        Ok(()) => {
            solver.keep_accepted();
            result.accepted = Some(AcceptedStep { outcome, ..step });
        }
        Err(rejection) => {
            result.accepted = None;
            result.followed_rejection = Some(rejection);
        }
    }
}

/// Halves the interval between the last passing and the first failing fraction.
fn bisect<S: InverseKinetostatics + ?Sized>(solver: &mut S, job: &IkJob, result: &mut StepResult) {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..job.max_bisections {
        if !solver.may_continue() {
            return;
        }
        let mid = 0.5 * (lo + hi);
        let attempt = try_fraction(solver, job, mid);
        result.solves += 1;
        match attempt.verdict {
            Ok(step) => {
                lo = mid;
                result.accepted = Some(step);
            }
            Err(_) => hi = mid,
        }
    }
}

/// Remainders smaller than this (m or rad) are not worth a solve.
const SLIDE_EPSILON: f64 = 1e-9;

/// Tries what is left of the step one base-frame axis at a time from the pose reached,
/// keeping each axis whose remainder passes: the blocked direction stays put while the
/// others carry on along the limit.
fn slide<S: InverseKinetostatics + ?Sized>(solver: &mut S, job: &IkJob, result: &mut StepResult) {
    let start = result
        .accepted
        .map_or((job.from, 0.0, 0), |a| (a.pose, a.fraction, a.slid_axes));
    let (mut current, fraction, mut slid_axes) = start;
    let translation_left = job.to.translation.vector - current.translation.vector;
    let rotation_left = (job.to.rotation * current.rotation.inverse()).scaled_axis();
    for axis in 0..6 {
        let amount = if axis < 3 {
            translation_left[axis]
        } else {
            rotation_left[axis - 3]
        };
        if amount.abs() < SLIDE_EPSILON {
            continue;
        }
        if !solver.may_continue() {
            return;
        }
        let mut candidate = current;
        if axis < 3 {
            candidate.translation.vector[axis] += amount;
        } else {
            let mut w = Vector3::zeros();
            w[axis - 3] = amount;
            candidate.rotation = UnitQuaternion::from_scaled_axis(w) * current.rotation;
        }
        let attempt = try_pose(solver, job, candidate, fraction);
        result.solves += 1;
        if let Ok(step) = attempt.verdict {
            current = candidate;
            slid_axes += 1;
            result.accepted = Some(AcceptedStep { slid_axes, ..step });
        }
    }
}

struct Attempt {
    outcome: IkOutcome,
    verdict: Result<AcceptedStep, Rejection>,
}

fn try_fraction<S: InverseKinetostatics + ?Sized>(
    solver: &mut S,
    job: &IkJob,
    fraction: f64,
) -> Attempt {
    try_pose(
        solver,
        job,
        interpolate(&job.from, &job.to, fraction),
        fraction,
    )
}

fn try_pose<S: InverseKinetostatics + ?Sized>(
    solver: &mut S,
    job: &IkJob,
    pose: Isometry3<f64>,
    fraction: f64,
) -> Attempt {
    let outcome = solver.solve(&pose);
    let cables_m = job.cable_map.cables(&outcome.q_m, &job.jaw_rad);
    let verdict =
        check_solution(&job.limits, &outcome, &cables_m, &job.reference).map(|()| AcceptedStep {
            fraction,
            slid_axes: 0,
            pose,
            outcome,
            cables_m,
        });
    Attempt { outcome, verdict }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gate::TrackingLimits;
    use crate::ik::{ForwardOutcome, LEGS};
    use crate::settings::{ActuatorSettings, GateSettings};
    use nalgebra::Vector3;

    /// Every leg follows x one to one; strain grows with |x| and reaches 0.025 at
    /// x = 2.5 mm. Its legs followed from where the robot stands reach that same
    /// equilibrium, or from `fold_m` on another one, `branch_strain` times as strained
    /// (a fold of the rods).
    struct Linear {
        calls: u32,
        follows: u32,
        last: Option<Isometry3<f64>>,
        followed: Option<Isometry3<f64>>,
        kept: Option<Isometry3<f64>>,
        /// Solves its time allows.
        budget: u32,
        /// Beyond this |x| (m) the solver does not converge (the workspace's edge).
        edge_m: f64,
        /// Beyond this |x| (m) the followed equilibrium is the other branch.
        fold_m: f64,
        /// Strain of the other branch over the inverse's.
        branch_strain: f64,
    }

    impl Linear {
        fn new() -> Self {
            Self {
                calls: 0,
                follows: 0,
                last: None,
                followed: None,
                kept: None,
                budget: u32::MAX,
                edge_m: f64::INFINITY,
                fold_m: f64::INFINITY,
                branch_strain: 1.0,
            }
        }

        fn outcome_at(&self, x: f64) -> IkOutcome {
            let status = match x.abs() <= self.edge_m {
                true => IkStatus::Converged,
                false => IkStatus::NotConverged,
            };
            IkOutcome {
                status,
                q_m: [x; LEGS],
                tau_n: [0.0; LEGS],
                max_strain: [10.0 * x.abs(); LEGS],
                compliance_m_per_n: 0.0005,
                iterations: 1,
                model_error: None,
            }
        }
    }

    impl InverseKinetostatics for Linear {
        fn keep_accepted(&mut self) {
            self.kept = self.followed;
        }

        fn may_continue(&self) -> bool {
            self.calls < self.budget
        }

        fn solve(&mut self, target: &Isometry3<f64>) -> IkOutcome {
            self.calls += 1;
            self.last = Some(*target);
            self.outcome_at(target.translation.x)
        }

        fn follow(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
            self.follows += 1;
            let x = legs_m[0];
            let pose = Isometry3::translation(x, 0.0, 0.0);
            self.followed = Some(pose);
            let mut outcome = self.outcome_at(x);
            if x.abs() >= self.fold_m {
                outcome.max_strain = outcome.max_strain.map(|s| s * self.branch_strain);
                outcome.tau_n = [1.0; LEGS];
            }
            ForwardOutcome {
                status: outcome.status,
                pose,
                outcome,
            }
        }

        fn forward(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
            let pose = Isometry3::translation(legs_m[0], 0.0, 0.0);
            ForwardOutcome {
                status: IkStatus::Converged,
                pose,
                outcome: self.solve(&pose),
            }
        }
    }

    fn job(from_x: f64, to_x: f64) -> IkJob {
        IkJob {
            tip_wrench: [0.0; 6],
            id: 7,
            from: Isometry3::translation(from_x, 0.0, 0.0),
            to: Isometry3::translation(to_x, 0.0, 0.0),
            reference: StepReference {
                commanded: Positions {
                    legs_m: [from_x; LEGS],
                    cables_m: [from_x; CABLES],
                },
                measured: Positions {
                    legs_m: [from_x; LEGS],
                    cables_m: [from_x; CABLES],
                },
                compliance_m_per_n: 0.0005,
                max_strain: 0.01,
            },
            jaw_rad: [0.0; 2],
            limits: Limits::new(
                &GateSettings::default(),
                &ActuatorSettings::default(),
                25.0,
                TrackingLimits {
                    leg_m: 0.001,
                    cable_m: 0.002,
                },
            ),
            cable_map: CableMap {
                pulley_diameter_m: [0.004; 2],
                cable_legs: [0, 1, 2, 3],
                jaw_home_rad: [0.0; 2],
                slack_m: [0.0; CABLES],
            },
            max_bisections: 4,
        }
    }

    #[test]
    fn a_passing_step_costs_one_solve_and_its_follow() {
        let mut solver = Linear::new();
        let r = search_step(&mut solver, &job(0.0, 0.0001));
        assert_eq!(
            (r.job_id, r.solves, solver.calls, solver.follows),
            (7, 2, 1, 1)
        );
        assert_eq!(r.full_rejection, None);
        assert_eq!(r.accepted.map(|a| a.fraction), Some(1.0));
        assert_eq!(solver.kept, r.accepted.map(|a| a.pose));
    }

    #[test]
    fn a_step_into_the_strain_limit_advances_as_far_as_bisection_allows() {
        let mut solver = Linear::new();
        // From 2.4 mm a 0.17 mm step would reach strain 0.0257.
        let r = search_step(&mut solver, &job(0.0024, 0.00257));
        assert!(matches!(
            r.full_rejection,
            Some(Rejection::StrainLimit { .. })
        ));
        let accepted = r.accepted.unwrap();
        // The limit is at 0.1 mm = fraction 0.588 of the step; 4 bisections find 0.5625.
        assert_eq!(accepted.fraction, 0.5625);
        let x = 0.0024 + 0.5625 * 0.00017;
        assert!((accepted.pose.translation.vector - Vector3::new(x, 0.0, 0.0)).norm() < 1e-12);
        // Four bisections, then the x remainder alone (which fails), then the follow.
        assert_eq!((r.solves, accepted.slid_axes), (7, 0));
        // The solver was told which solve was accepted, not just the last one.
        assert_eq!(solver.kept, Some(accepted.pose));
        assert_ne!(solver.last, Some(accepted.pose));
    }

    #[test]
    fn a_step_is_judged_where_the_robot_goes_not_where_the_inverse_landed() {
        // From 2.0 to 2.19 mm the inverse finds 2.19 % strain; the legs followed from the
        // robot's configuration reach the other branch at 1.2 times that, 2.63 %.
        let mut solver = Linear {
            fold_m: 0.0021,
            branch_strain: 1.2,
            ..Linear::new()
        };
        let r = search_step(&mut solver, &job(0.002, 0.00219));
        assert_eq!(r.full_rejection, None, "the inverse passed");
        assert_eq!(r.accepted, None, "the robot's equilibrium did not: a hold");
        assert!(matches!(
            r.followed_rejection,
            Some(Rejection::StrainLimit { strain, .. }) if (strain - 0.02628).abs() < 1e-12
        ));
        assert_eq!(solver.kept, None, "nothing refused is kept");
        // Where the other branch is within the limit the step passes with its numbers.
        let mut solver = Linear {
            fold_m: 0.0021,
            branch_strain: 1.1,
            ..Linear::new()
        };
        let r = search_step(&mut solver, &job(0.002, 0.00219));
        let accepted = r.accepted.unwrap();
        assert_eq!(
            accepted.outcome.tau_n, [1.0; LEGS],
            "the followed equilibrium"
        );
        assert!((accepted.outcome.worst_strain() - 0.02409).abs() < 1e-12);
        assert_eq!(solver.kept, Some(accepted.pose));
        assert_eq!(r.followed_rejection, None);
    }

    #[test]
    fn a_step_faster_than_the_actuator_is_cut_to_its_speed() {
        let mut solver = Linear::new();
        let r = search_step(&mut solver, &job(0.0, 0.0007));
        assert!(matches!(r.full_rejection, Some(Rejection::LegStep { .. })));
        assert_eq!(r.accepted.unwrap().fraction, 0.25);
    }

    #[test]
    fn a_step_further_than_an_actuator_may_lead_its_measurement_is_cut() {
        let mut solver = Linear::new();
        let mut lagging = job(0.0011, 0.0013);
        lagging.reference.measured.legs_m[4] = 0.00003;
        let r = search_step(&mut solver, &lagging);
        assert!(matches!(
            r.full_rejection,
            Some(Rejection::LegLead { leg: 4, .. })
        ));
        // 1.2 mm of lead allowed: up to x = 1.23 mm, 0.65 of the step; 4 bisections
        // find 0.625.
        assert_eq!(r.accepted.unwrap().fraction, 0.625);
    }

    fn seed_job(leg_m: f64, reach: SeedReach) -> Job {
        Job::Seed(SeedJob {
            tip_wrench: [0.0; 6],
            id: 3,
            measured: Positions {
                legs_m: [leg_m; LEGS],
                cables_m: [0.0; CABLES],
            },
            reach,
        })
    }

    fn seed_answer(solver: &mut Linear, job: &Job) -> SeedResult {
        let Answer::Seed(answer) = run_job(solver, job) else {
            panic!("a seed job gets a seed answer");
        };
        assert_eq!((answer.job_id, job.id()), (3, 3));
        answer
    }

    #[test]
    fn a_seed_job_is_a_forward_solve_of_the_measured_legs() {
        let mut solver = Linear::new();
        let answer = seed_answer(&mut solver, &seed_job(0.002, SeedReach::Anywhere));
        assert_eq!(answer.forward.pose.translation.x, 0.002);
        assert_eq!(solver.follows, 0);
    }

    #[test]
    fn a_seed_along_the_path_seeds_only_where_the_follow_converges() {
        let mut solver = Linear::new();
        solver.edge_m = 0.002;
        let lost = seed_answer(&mut solver, &seed_job(0.0021, SeedReach::AlongPath));
        assert_eq!(lost.forward.status, IkStatus::NotConverged);
        assert_eq!(
            solver.last, None,
            "no forward solve: the warm start is kept"
        );
        let found = seed_answer(&mut solver, &seed_job(0.0019, SeedReach::AlongPath));
        assert_eq!(found.forward.status, IkStatus::Converged);
        assert_eq!(found.forward.pose.translation.x, 0.0019);
        assert_eq!(solver.follows, 2);
        assert_eq!(solver.last, Some(found.forward.pose), "seeded from there");
    }

    #[test]
    fn a_step_with_no_passing_fraction_holds() {
        let mut solver = Linear::new();
        let r = search_step(&mut solver, &job(0.0025, 0.003));
        assert_eq!(r.accepted, None);
        assert_eq!(r.solves, 6);
        assert_eq!(solver.kept, None);
    }

    #[test]
    fn a_diagonal_push_into_a_limit_slides_along_it() {
        let mut solver = Linear::new();
        let mut j = job(0.0025 - 1e-9, 0.0026);
        j.to.translation.y = 0.0001;
        let r = search_step(&mut solver, &j);
        let accepted = r.accepted.unwrap();
        assert_eq!(accepted.slid_axes, 1);
        assert!(
            (accepted.pose.translation.y - 0.0001).abs() < 1e-15,
            "y carries on"
        );
        assert!(
            accepted.pose.translation.x <= 0.0025,
            "x stays at the limit"
        );
        assert_eq!(r.solves, 1 + 4 + 2 + 1);
        // The fake's followed pose knows x only (its legs are x).
        let kept_x = solver.kept.map(|p| p.translation.x);
        assert_eq!(kept_x, Some(accepted.pose.translation.x));
    }

    #[test]
    fn a_search_out_of_time_answers_with_the_best_fraction_so_far() {
        let mut solver = Linear {
            budget: 3,
            ..Linear::new()
        };
        // As in the speed test: 0.25 passes, found by the second bisection.
        let r = search_step(&mut solver, &job(0.0, 0.0007));
        assert_eq!((r.solves, solver.calls, solver.follows), (4, 3, 1));
        assert_eq!(
            r.accepted.map(|a| (a.fraction, a.slid_axes)),
            Some((0.25, 0))
        );
        // With no time at all the full step is still solved, and held when it fails.
        let mut broke = Linear {
            budget: 0,
            ..Linear::new()
        };
        let r = search_step(&mut broke, &job(0.0, 0.0007));
        assert_eq!((r.solves, r.accepted), (1, None));
    }

    #[test]
    fn a_target_past_the_solvers_reach_is_a_hold_when_the_last_pose_still_solves() {
        // The edge at 1 mm: a step from 0.99 to 1.05 mm converges nowhere past it.
        let mut solver = Linear {
            edge_m: 0.001,
            ..Linear::new()
        };
        let r = search_step(&mut solver, &job(0.001, 0.00105));
        assert_eq!(r.accepted, None);
        assert_eq!(r.full_outcome.status, IkStatus::NotConverged);
        assert_eq!(r.held_pose_solves, Some(true));
        // A solver that has stopped working fails at the last pose too.
        let mut broken = Linear {
            edge_m: -1.0,
            ..Linear::new()
        };
        let r = search_step(&mut broken, &job(0.001, 0.00105));
        assert_eq!(r.held_pose_solves, Some(false));
        // A step that passes needs no such check.
        let r = search_step(&mut Linear::new(), &job(0.0, 0.0001));
        assert_eq!(r.held_pose_solves, None);
    }
}
