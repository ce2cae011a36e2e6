//! The core's view of inverse kinetostatics: what it asks and what it gets back.
//!
//! The daemon implements [`InverseKinetostatics`] with the Cosserat-rod solver on its
//! dedicated thread; tests implement it with analytic fakes. The core never calls a
//! solver directly from the tick: see [`crate::search`].

use nalgebra::Isometry3;
use serde::Serialize;

use crate::stiffness::{StiffnessGain, StiffnessRefusal};

/// Number of legs (NiTi tubes) of the platform.
pub const LEGS: usize = 6;

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IkStatus {
    /// The residual met the solver's tolerance.
    Converged,
    /// The iteration budget ran out before convergence.
    NotConverged,
    /// The solve broke down (singular Jacobian, non-finite state).
    Failed,
}

/// The result of one inverse solve for one target pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IkOutcome {
    /// How the solve ended.
    pub status: IkStatus,
    /// Leg actuator displacements from home, m (the `q` of `pcr solve --q-mm`).
    pub q_m: [f64; LEGS],
    /// Axial actuator force at each leg base, N.
    pub tau_n: [f64; LEGS],
    /// Largest bending strain along each tube, `ε = u_max · r` (seed Sec. 3.8.3).
    pub max_strain: [f64; LEGS],
    /// Stability margin with the actuators held: the end effector's largest
    /// translational compliance, m/N (`pcr_model::stability_margin`); infinite when the
    /// equilibrium is not stable (past an elastic limit point) or cannot be linearised.
    pub compliance_m_per_n: f64,
    /// Solver iterations used.
    pub iterations: u32,
    /// Where the Cosserat model puts the end effector for `q_m` against the target,
    /// when an approximate model chose `q_m` (`[teleop] ik_model`); `None` for the
    /// Cosserat inverse, which reaches the target within its tolerance.
    pub model_error: Option<ModelError>,
}

impl IkOutcome {
    /// The largest strain of any tube (0 for none; NaN propagates as no larger).
    pub fn worst_strain(&self) -> f64 {
        self.max_strain.iter().copied().fold(0.0, f64::max)
    }
}

/// How far an approximate model's legs put the end effector from its target, by the
/// Cosserat forward solve of those legs: what the approximation costs the operator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModelError {
    /// Distance of the end-effector origin from the target's, m.
    pub position_m: f64,
    /// Angle of the end-effector rotation from the target's, rad.
    pub angle_rad: f64,
}

/// The result of one forward solve: where the end effector is for measured legs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ForwardOutcome {
    /// How the solve ended.
    pub status: IkStatus,
    /// The end-effector pose (base frame).
    #[serde(skip)]
    pub pose: Isometry3<f64>,
    /// The solve at that pose, in the shape the gate checks: `q_m` the legs solved
    /// for, strain and forces of that configuration.
    pub outcome: IkOutcome,
}

/// Something that solves the kinetostatics of the robot: inverse for every step,
/// forward once per start-up to find the pose of the measured legs.
///
/// Implementations keep their own warm-start state; they are called a few times per
/// tick on nearby targets (a full step and a few bisection points).
pub trait InverseKinetostatics {
    /// Solves for the leg displacements that put the end effector at `target`
    /// (base frame).
    fn solve(&mut self, target: &Isometry3<f64>) -> IkOutcome;

    /// Solves for the end-effector pose of the leg displacements `legs_m` (no tip
    /// load), and makes that configuration the warm start of the next [`solve`]: the
    /// core seeds its commanded state from it at start-up and after a fault.
    ///
    /// [`solve`]: InverseKinetostatics::solve
    fn forward(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome;

    /// Solves forward for `legs_m` (no tip load) from the configuration last kept
    /// ([`keep_accepted`], or the seed of [`forward`]), continuing along the straight
    /// path of the legs from there: the equilibrium the robot reaches when it is sent
    /// these legs from where it stands. The search judges the step it chose here before
    /// it is commanded: a model with more than one equilibrium for some legs (the
    /// Cosserat rods near a fold: the soak found two for the same legs, 2.39 % and
    /// 2.50 % strain) can have its inverse converge on one the robot does not reach.
    /// Unlike [`forward`] it does not make the result the next warm start unless the
    /// search then keeps it.
    ///
    /// [`keep_accepted`]: InverseKinetostatics::keep_accepted
    /// [`forward`]: InverseKinetostatics::forward
    fn follow(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome;

    /// Solves from now on with this external wrench on the end effector, `[F; M]` in N
    /// and N m (base frame, at the end-effector centroid): the tip load the daemon
    /// senses, so that the strain, forces and stability the gate judges are those under
    /// the load the tubes carry. Every job sets it before it solves (zero without
    /// sensing). Default: a solver that models no load ignores it.
    fn set_tip_wrench(&mut self, _wrench: &[f64; 6]) {}

    /// The gate passed the most recent [`follow`]: that configuration is the one
    /// commanded, the start of the next search's [`follow`]. A solver that holds more
    /// than the [`IkOutcome`] (the daemon samples the rod centrelines of the accepted
    /// solution) keeps its copy here. Default: nothing to keep.
    ///
    /// [`follow`]: InverseKinetostatics::follow
    fn keep_accepted(&mut self) {}

    /// Whether a search may start another solve: the daemon's solver says no once the
    /// tick's time for the search is spent, so a step whose bisection would outlast
    /// the deadline is answered with the best fraction found so far (fraction 0, a
    /// hold, is always valid) instead of not at all. The full step is always solved.
    /// Default: always.
    fn may_continue(&self) -> bool {
        true
    }

    /// Designs the passive stiffness mode's gain at the commanded pose `pose`
    /// (`[teleop.stiffness]`): the zero-load inverse solution there (`q_d`, `tau_d`),
    /// `K_p` of eq. 5.11 for the desired compliance, and the damping, refused when the
    /// loop (the forward model at the tick rate with the force filter's lag) would not
    /// settle. It must not move the warm start of the steps. Default: a solver with no
    /// model refuses.
    fn stiffness_gain(
        &mut self,
        _pose: &Isometry3<f64>,
    ) -> Result<StiffnessGain, StiffnessRefusal> {
        Err(StiffnessRefusal::NoModel)
    }
}
