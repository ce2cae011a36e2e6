//! The emulated tracker's measurement, sans-IO: a "true" robot whose parameters differ
//! from the model's ([`TrackerTruth`]: Young's modulus, rod lengths), solved for the
//! plant's leg positions, and the two marker poses a MicronTracker reports on it, with
//! its noise. [`crate::TrackerServer`] streams them over OpenIGTLink; calibration and
//! accuracy tests use them as a truth that is not the model.
//!
//! Frames (docs/tracker.md, "The emulated tracker"): base marker in the tracker's frame
//! `T_base` (the base marker's frame is the robot's base frame); tip marker in the
//! tracker's frame `T_base · g_e(q) · T_tip`, with `g_e` the true robot's end-effector
//! pose for its legs and `T_tip` the tip marker in the end-effector frame.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use pcr_config::{TrackerNoise, TrackerTruth};
use pcr_model::{
    BaseConfig, Formulation, ParamError, Robot, RobotParams, RobotState, ShearSpec, Solver,
    SolverOptions,
};
use rand::SeedableRng;
use rand_xorshift::XorShiftRng;

use crate::load_cells::standard_normal;

/// Why the emulated tracker cannot be built or run.
#[derive(Debug, thiserror::Error)]
pub enum TrackerError {
    /// The true robot's parameters are invalid.
    #[error("the true robot: {0}")]
    Params(#[from] ParamError),
    /// The truth, the homes and the robot disagree on the number of legs.
    #[error("the true robot has {legs} legs, but {given} {what} were given")]
    LegCount {
        /// Legs of the robot.
        legs: usize,
        /// How many were given.
        given: usize,
        /// "leg homes" or "rod length deltas".
        what: &'static str,
    },
    /// Rod length deltas on a robot without a base plate.
    #[error(
        "rod length deltas need a robot with a base plate (the free length is then \
         longer by the delta); this robot has none"
    )]
    NoBasePlate,
    /// The stream rate is not a positive finite number up to [`MAX_RATE_HZ`].
    #[error("tracker rate {0} Hz: must be more than 0 and at most {MAX_RATE_HZ} Hz")]
    Rate(f64),
    /// The listening socket or the tracker's thread could not be made.
    #[error("tracker: {0}")]
    Io(#[from] std::io::Error),
    /// The tracker's thread panicked.
    #[error("the tracker thread panicked")]
    Panicked,
}

/// Highest stream rate, Hz: an optical tracker's frame rate is tens of Hz (the H3-60's
/// about 20); a thousand leaves room for tests and no room for a typo's busy loop.
pub const MAX_RATE_HZ: f64 = 1000.0;

/// The model's parameters turned into the true robot's: Young's modulus (and, with a
/// given shear modulus, that too, the Poisson's ratio kept) scaled by the truth's factor.
/// The rod length deltas are not parameters: see [`TrueRobot::actuation_m`]. They are
/// the true rods' lengths against the nominal one, so the model's own calibrated
/// [`pcr_model::LegGeometry::length_offset_m`] (its estimate of them) are not the truth's and
/// are set to zero.
pub fn true_params(model: &RobotParams, truth: &TrackerTruth) -> RobotParams {
    let mut params = model.clone();
    for leg in &mut params.legs {
        leg.length_offset_m = 0.0;
    }
    let material = &mut params.rod.material;
    material.youngs_modulus_pa *= truth.youngs_modulus_scale;
    if let ShearSpec::ShearModulusPa(g) = &mut material.shear {
        *g *= truth.youngs_modulus_scale;
    }
    params
}

/// How the true robot's solves went.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolveCounts {
    /// Warm solves (from the last solved state) that converged.
    pub warm: u64,
    /// Cold solves (homotopy from straight legs) that converged: the first, and those after
    /// a failed warm solve.
    pub cold: u64,
    /// Warm solves that failed (each followed by a cold one).
    pub warm_failed: u64,
    /// Positions at which neither solved: no pose.
    pub failed: u64,
}

/// The true robot: the model with the truth's perturbations, solved forward (`F_qw`, no
/// load) for the plant's actuator positions, warm from its last solution.
#[derive(Debug)]
pub struct TrueRobot {
    solver: Solver,
    last: Option<RobotState>,
    tip_wrench: Vector6<f64>,
    home_m: Vec<f64>,
    rod_length_delta_m: Vec<f64>,
    counts: SolveCounts,
}

impl TrueRobot {
    /// The true robot of `model` perturbed by `truth`, carrying `tip_wrench` (`[F; M]` in
    /// N and N*m, global frame, at the end-effector centroid: what `--tip-wrench` hangs on
    /// the emulated robot; zero for none); leg `i`'s actuation is zero at actuator position
    /// `leg_home_m[i]` (from the retracted end, m). Without a load (and without
    /// self-weight) the Young's modulus scale changes no pose: every stiffness scales alike.
    pub fn new(
        model: &RobotParams,
        truth: &TrackerTruth,
        leg_home_m: &[f64],
        tip_wrench: Vector6<f64>,
    ) -> Result<Self, TrackerError> {
        let legs = model.legs.len();
        let count = |given: usize, what| match given == legs {
            true => Ok(()),
            false => Err(TrackerError::LegCount { legs, given, what }),
        };
        count(leg_home_m.len(), "leg homes")?;
        count(truth.rod_length_delta_m.len(), "rod length deltas")?;
        let lengthened = truth.rod_length_delta_m.iter().any(|d| *d != 0.0);
        if lengthened && matches!(model.base, BaseConfig::NoBasePlate) {
            return Err(TrackerError::NoBasePlate);
        }
        let robot = Robot::new(true_params(model, truth))?;
        Ok(Self {
            solver: Solver::new(robot, Formulation::ForwardQW, SolverOptions::default()),
            last: None,
            tip_wrench,
            home_m: leg_home_m.to_vec(),
            rod_length_delta_m: truth.rod_length_delta_m.clone(),
            counts: SolveCounts::default(),
        })
    }

    /// The true actuation of each leg at actuator `positions_m`: `q = position - home +
    /// delta`. A rod `delta` longer, through a base plate, has a free length longer by
    /// `delta` at every actuator position (the straight length behind the plate is set by
    /// the actuator tab, not by the rod), which is the model's leg at `q + delta`.
    /// None when fewer positions than legs are given.
    pub fn actuation_m(&self, positions_m: &[f64]) -> Option<Vec<f64>> {
        let legs = self.home_m.len();
        let positions = positions_m.get(..legs)?;
        let q = positions
            .iter()
            .zip(&self.home_m)
            .zip(&self.rod_length_delta_m)
            .map(|((position, home), delta)| position - home + delta)
            .collect();
        Some(q)
    }

    /// The true end-effector pose in the robot's base frame at actuator `positions_m`
    /// (board order; the legs first), or None when the robot does not solve there.
    pub fn end_effector(&mut self, positions_m: &[f64]) -> Option<Isometry3<f64>> {
        let Some(q) = self.actuation_m(positions_m) else {
            self.counts.failed += 1;
            return None;
        };
        let solved = self.solve_warm(&q).or_else(|| self.solve_cold(&q));
        if solved.is_none() {
            self.counts.failed += 1;
        }
        solved
    }

    /// A warm solve from the last solution, if there is one.
    fn solve_warm(&mut self, q: &[f64]) -> Option<Isometry3<f64>> {
        let last = self.last.as_mut()?;
        for (leg, q_m) in last.legs.iter_mut().zip(q) {
            leg.q_m = *q_m;
        }
        // On failure the solver leaves the state as it was: the last solution, new legs.
        match self.solver.solve(last) {
            Ok(_) => {
                self.counts.warm += 1;
                Some(last.pose)
            }
            Err(_) => {
                self.counts.warm_failed += 1;
                None
            }
        }
    }

    /// A cold solve (homotopy from straight legs at home); its solution is the next warm
    /// start.
    fn solve_cold(&mut self, q: &[f64]) -> Option<Isometry3<f64>> {
        let robot = self.solver.robot();
        let home = Isometry3::translation(0.0, 0.0, robot.params().nominal_length_m);
        let mut knowns = robot.straight_guess(home, q);
        knowns.wrench = self.tip_wrench;
        let (state, _) = self.solver.solve_cold(&knowns).ok()?;
        self.counts.cold += 1;
        let pose = state.pose;
        self.last = Some(state);
        Some(pose)
    }

    /// How the solves went so far.
    pub fn counts(&self) -> SolveCounts {
        self.counts
    }
}

/// The two poses a tracker reports, each its marker's frame in the tracker's frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerPoses {
    /// The base marker.
    pub base: Isometry3<f64>,
    /// The tip marker.
    pub tip: Isometry3<f64>,
}

impl MarkerPoses {
    /// Whether every number is finite (a pose OpenIGTLink can carry).
    fn is_finite(&self) -> bool {
        let finite = |pose: &Isometry3<f64>| {
            pose.translation.vector.iter().all(|v| v.is_finite())
                && pose.rotation.coords.iter().all(|v| v.is_finite())
        };
        finite(&self.base) && finite(&self.tip)
    }
}

/// The exact marker poses for end-effector pose `end_effector` (robot base frame):
/// `T_base` and `T_base · end_effector · T_tip`.
pub fn marker_poses(truth: &TrackerTruth, end_effector: &Isometry3<f64>) -> MarkerPoses {
    MarkerPoses {
        base: truth.base_marker,
        tip: truth.base_marker * end_effector * truth.ee_in_tip.inverse(),
    }
}

/// The tracker's noise on a pose: an isotropic Gaussian position error in the tracker's
/// frame whose length has the stated RMS (each axis `rms / sqrt(3)`), and a rotation in
/// the marker's frame whose angle has the stated RMS (a rotation vector likewise).
#[derive(Debug)]
pub struct MarkerNoise {
    position_sigma_m: f64,
    orientation_sigma_rad: f64,
    rng: XorShiftRng,
}

impl MarkerNoise {
    /// Noise of `noise`'s figures, drawn from its seed.
    pub fn new(noise: &TrackerNoise) -> Self {
        let per_axis = 3f64.sqrt();
        Self {
            position_sigma_m: noise.position_rms_m / per_axis,
            orientation_sigma_rad: noise.orientation_rms_rad / per_axis,
            rng: XorShiftRng::seed_from_u64(noise.seed),
        }
    }

    /// `pose` as the tracker measures it: exactly `pose` when both figures are zero.
    pub fn measure(&mut self, pose: &Isometry3<f64>) -> Isometry3<f64> {
        let position_error = self.gaussian_vector() * self.position_sigma_m;
        let orientation_error = self.gaussian_vector() * self.orientation_sigma_rad;
        Isometry3::from_parts(
            Translation3::from(pose.translation.vector + position_error),
            pose.rotation * UnitQuaternion::from_scaled_axis(orientation_error),
        )
    }

    /// Three independent standard normal draws.
    fn gaussian_vector(&mut self) -> Vector3<f64> {
        Vector3::from_fn(|_, _| standard_normal(&mut self.rng))
    }
}

/// The emulated tracker: the true robot, its markers and the tracker's noise.
#[derive(Debug)]
pub struct EmulatedTracker {
    robot: TrueRobot,
    truth: TrackerTruth,
    noise: MarkerNoise,
}

impl EmulatedTracker {
    /// The tracker on `robot` (the truth's true robot) with the truth's markers and noise.
    pub fn new(robot: TrueRobot, truth: &TrackerTruth) -> Self {
        Self {
            robot,
            truth: truth.clone(),
            noise: MarkerNoise::new(&truth.noise),
        }
    }

    /// One measurement at actuator `positions_m`: both markers with fresh noise, or None
    /// when the true robot does not solve there (a real tracker that loses the marker
    /// sends nothing either).
    pub fn measure(&mut self, positions_m: &[f64]) -> Option<MarkerPoses> {
        let end_effector = self.robot.end_effector(positions_m)?;
        let exact = marker_poses(&self.truth, &end_effector);
        let measured = MarkerPoses {
            base: self.noise.measure(&exact.base),
            tip: self.noise.measure(&exact.tip),
        };
        measured.is_finite().then_some(measured)
    }

    /// How the true robot's solves went so far.
    pub fn solve_counts(&self) -> SolveCounts {
        self.robot.counts()
    }
}
