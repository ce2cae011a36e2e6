//! What `pcr solve` checks around the solver: the numbers a robot can take at all (outside
//! them a request is bad input, exit 2, naming the argument) and the limits a converged
//! solution must keep (outside them it is reported with warnings, exit 3).
//!
//! The input domain is geometry, not tuning: with a base plate a leg's `q` must leave the
//! rod a positive free length (`L + q > 0`) and some rod behind the plate (`q < b`, the
//! straight length behind it at home); without one the actuator cannot sit more than one
//! nominal length `L` beyond either end of its stroke. No pose farther from the base frame's
//! origin than a base hole, the longest such leg and an attachment point together can be
//! reached. No actuator force can reach `E A` (the tension that would double a rod's
//! length), nor a tip force `n E A` or a tip moment `n E A` times that reach.

use nalgebra::Vector6;
use pcr_model::{BaseConfig, RobotParams, RobotState};
use pcr_teleop::settings_error::Shown;

use crate::args::{Request, RequestError};

/// One millimetre, m: the unit of length at the command line.
pub(crate) const MM: f64 = 1e-3;

/// The ranges of one robot's inputs, SI.
#[derive(Debug, Clone)]
pub struct Domain {
    /// Per leg, the open interval `q` must lie in, m.
    q_m: Vec<(f64, f64)>,
    /// Why those intervals, for the message.
    q_reason: &'static str,
    /// Largest distance of the end effector from the base frame's origin, m.
    reach_m: f64,
    /// `E A` of one rod, N.
    axial_n: f64,
    /// Number of legs.
    legs: usize,
}

impl Domain {
    /// The domain of the robot `params` describes.
    pub fn of(params: &RobotParams) -> Self {
        let length = params.nominal_length_m;
        let (q_m, q_reason): (Vec<_>, _) = match params.base {
            BaseConfig::BasePlate {
                straight_length_behind_plate_m,
            } => (
                params
                    .legs
                    .iter()
                    .map(|_| (-length, straight_length_behind_plate_m))
                    .collect(),
                "a positive free length L + q and some rod left behind the base plate",
            ),
            BaseConfig::NoBasePlate => (
                params
                    .legs
                    .iter()
                    .map(|leg| (leg.stroke.min_m - length, leg.stroke.max_m + length))
                    .collect(),
                "no more than one nominal length L beyond either end of the stroke",
            ),
        };
        let farthest = |f: &dyn Fn(&pcr_model::LegGeometry) -> f64| {
            params.legs.iter().map(f).fold(0.0, f64::max)
        };
        let longest_q = q_m.iter().map(|(lo, hi)| lo.abs().max(hi.abs()));
        let reach_m = farthest(&|leg| leg.base_position_m.norm())
            + farthest(&|leg| leg.attachment_m.norm())
            + length
            + longest_q.fold(0.0, f64::max);
        Self {
            q_m,
            q_reason,
            reach_m,
            axial_n: params.rod.material.youngs_modulus_pa * params.rod.section.area_m2(),
            legs: params.legs.len(),
        }
    }

    /// Every known of `request` is a number this robot can take (lengths already checked).
    pub fn check(&self, request: &Request) -> Result<(), RequestError> {
        if let Some(q) = &request.q_m {
            self.check_q(q)?;
        }
        if let Some(pose) = &request.pose {
            let distance = pose.translation.vector.norm();
            if distance > self.reach_m {
                return Err(RequestError::new(
                    "pose",
                    format!(
                        "the position is {:.3e} mm from the base frame's origin, beyond the \
                         {:.3} mm any leg of this robot can reach",
                        distance / MM,
                        self.reach_m / MM
                    ),
                ));
            }
        }
        if let Some(tau) = &request.tau_n {
            self.check_tau(tau)?;
        }
        match &request.wrench {
            Some(wrench) => self.check_wrench(wrench),
            None => Ok(()),
        }
    }

    fn check_q(&self, q: &[f64]) -> Result<(), RequestError> {
        for (leg, (&q, &(lo, hi))) in q.iter().zip(&self.q_m).enumerate() {
            if !(q > lo && q < hi) {
                return Err(RequestError::new(
                    "q_mm",
                    format!(
                        "leg {}: {} mm is outside what this robot can take, {:.3} < q < {:.3} \
                         mm ({})",
                        leg + 1,
                        Shown(q / MM),
                        lo / MM,
                        hi / MM,
                        self.q_reason
                    ),
                ));
            }
        }
        Ok(())
    }

    fn check_tau(&self, tau: &[f64]) -> Result<(), RequestError> {
        match tau.iter().position(|t| t.abs() >= self.axial_n) {
            Some(leg) => Err(RequestError::new(
                "tau_n",
                format!(
                    "leg {}: {} N is not below E*A = {:.3e} N, the tension that would double \
                     a rod's length",
                    leg + 1,
                    Shown(tau[leg]),
                    self.axial_n
                ),
            )),
            None => Ok(()),
        }
    }

    /// `Ok` if `wrench` is a tip load the robot can take at all (below `n E A` and `n E A`
    /// times the reach).
    pub fn check_wrench(&self, wrench: &Vector6<f64>) -> Result<(), RequestError> {
        let force = wrench.fixed_rows::<3>(0).norm();
        let moment = wrench.fixed_rows::<3>(3).norm();
        let max_force = self.legs as f64 * self.axial_n;
        let max_moment = max_force * self.reach_m;
        if force < max_force && moment < max_moment {
            return Ok(());
        }
        Err(RequestError::new(
            "wrench",
            format!(
                "|F| = {force:.3e} N and |M| = {moment:.3e} N*m must be below n*E*A = \
                 {max_force:.3e} N and n*E*A times the robot's reach = {max_moment:.3e} N*m"
            ),
        ))
    }
}

/// The limits a solution must keep: each leg's stroke and the strain limit.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Per leg, `[min, max]` of `q`, m.
    pub stroke_m: Vec<(f64, f64)>,
    /// Largest allowed bending strain.
    pub strain_limit: f64,
}

impl Limits {
    /// The strokes of `params` and `strain_limit`.
    pub fn new(params: &RobotParams, strain_limit: f64) -> Self {
        Self {
            stroke_m: params
                .legs
                .iter()
                .map(|leg| (leg.stroke.min_m, leg.stroke.max_m))
                .collect(),
            strain_limit,
        }
    }

    /// One sentence per leg outside its stroke and per leg over the strain limit, saying
    /// by how much; empty when the solution keeps every limit.
    pub fn warnings(&self, state: &RobotState, strain: &[f64]) -> Vec<String> {
        let outside = state.legs.iter().zip(&self.stroke_m).enumerate();
        let stroke = outside.filter_map(|(i, (leg, &(lo, hi)))| {
            let beyond = (lo - leg.q_m).max(leg.q_m - hi);
            (beyond > 0.0).then(|| {
                format!(
                    "leg {}: q = {:.3} mm is {:.3} mm outside its stroke [{:.3}, {:.3}] mm",
                    i + 1,
                    leg.q_m / MM,
                    beyond / MM,
                    lo / MM,
                    hi / MM
                )
            })
        });
        let over = strain
            .iter()
            .enumerate()
            .filter(|&(_, &s)| s > self.strain_limit);
        let over = over.map(|(i, &s)| {
            format!(
                "leg {}: strain {:.3} % is over the strain limit {:.3} % by {:.3} percentage \
                 points",
                i + 1,
                s * 100.0,
                self.strain_limit * 100.0,
                (s - self.strain_limit) * 100.0
            )
        });
        stroke.chain(over).collect()
    }
}
