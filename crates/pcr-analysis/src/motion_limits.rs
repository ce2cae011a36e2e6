//! Isolated motion limits (seed Sec. 3.8.3): how far the end effector goes from home in a
//! pure translation along x, y or z, a pure rotation about x, y or z, or a bend (rotation
//! about x or y combined with the translation of a constant-curvature arc), with every
//! tube within the strain limit.
//!
//! Each motion is a ray of poses from home, `s >= 0` (m for translations, rad for
//! rotations and bends). The ray is followed by inverse solves (`F_gw`) in steps of
//! [`LimitSettings::step_m`] or [`LimitSettings::step_rad`], each warm-started from the
//! previous one; the first step that does not converge, leaves an actuator's stroke, puts
//! a tube over the strain limit or reaches an equilibrium that is not stable with the
//! actuators held ends the ray, and the last good value is refined by bisection to a
//! sixteenth of a step. The limit reported is that last good value and what stopped it.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pcr_model::scenario::benchmark_options;
use pcr_model::{Formulation, MatrixWorkspace, Robot, RobotState, Solver};
use serde::Serialize;

/// A motion from home, in the base frame's axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// Pure translation along an axis (0 x, 1 y, 2 z).
    Translate(usize),
    /// Pure rotation about an axis through the end-effector centroid (0 x, 1 y, 2 z).
    Rotate(usize),
    /// Bending towards an axis (0 x, 1 y): the end effector rotated by `s` as the tip of
    /// a constant-curvature arc of home's length from the base centre, tilting its z axis
    /// towards that axis.
    Bend(usize),
}

impl Motion {
    /// The motions of the seed's list: translations, rotations, bends.
    pub const ALL: [Motion; 8] = [
        Motion::Translate(0),
        Motion::Translate(1),
        Motion::Translate(2),
        Motion::Rotate(0),
        Motion::Rotate(1),
        Motion::Rotate(2),
        Motion::Bend(0),
        Motion::Bend(1),
    ];

    /// Whether the ray's parameter is an angle (rad) rather than a length (m).
    pub fn is_angular(self) -> bool {
        !matches!(self, Motion::Translate(_))
    }

    /// A name for reports: `translate_x`, `rotate_z`, `bend_y`, ...
    pub fn name(self) -> String {
        let axis = |a: usize| ["x", "y", "z"].get(a).copied().unwrap_or("?");
        match self {
            Motion::Translate(a) => format!("translate_{}", axis(a)),
            Motion::Rotate(a) => format!("rotate_{}", axis(a)),
            Motion::Bend(a) => format!("bend_{}", axis(a)),
        }
    }

    /// The pose at `s` along this motion in direction `sign` (+1 or -1) from `home`.
    pub fn pose(self, home: &Isometry3<f64>, sign: f64, s: f64) -> Isometry3<f64> {
        let signed = sign * s;
        match self {
            Motion::Translate(a) => Isometry3::from_parts(
                Translation3::from(home.translation.vector + axis(a) * signed),
                home.rotation,
            ),
            Motion::Rotate(a) => {
                let turn = UnitQuaternion::from_scaled_axis(axis(a) * signed);
                Isometry3::from_parts(home.translation, home.rotation * turn)
            }
            Motion::Bend(a) => bend(home, a, signed),
        }
    }
}

/// The unit vector of axis `a`.
fn axis(a: usize) -> Vector3<f64> {
    let mut v = Vector3::zeros();
    v[a.min(2)] = 1.0;
    v
}

/// The tip of a constant-curvature arc of home's height, bent by `theta` towards axis
/// `a` (0 x, 1 y): position `L ((1 - cos t) / t, sin t / t)` in the bending plane, the
/// frame rotated so its z axis is the arc's tangent.
fn bend(home: &Isometry3<f64>, a: usize, theta: f64) -> Isometry3<f64> {
    let length = home.translation.vector.z;
    let (lateral, height) = if theta.abs() < 1e-9 {
        (length * theta / 2.0, length)
    } else {
        (
            length * (1.0 - theta.cos()) / theta,
            length * theta.sin() / theta,
        )
    };
    let toward = axis(a.min(1));
    // Tilting z towards +x is a rotation about +y; towards +y, about -x.
    let about = Vector3::z().cross(&toward);
    let turn = UnitQuaternion::from_scaled_axis(about * theta);
    let position = toward * lateral + Vector3::z() * height;
    Isometry3::from_parts(Translation3::from(position), turn * home.rotation)
}

/// The most steps a ray takes: a finer step than `max / MAX_STEPS_PER_RAY` is taken as
/// that (so a ray always ends; at this many steps one already takes about a minute).
pub const MAX_STEPS_PER_RAY: u32 = 10_000;

/// How the rays are followed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitSettings {
    /// The largest bending strain any tube may reach (a fraction: 0.025 = 2.5 %).
    pub strain_limit: f64,
    /// Step of the translations, m.
    pub step_m: f64,
    /// Step of the rotations and bends, rad.
    pub step_rad: f64,
    /// Where a translation ray ends if nothing stops it first, m.
    pub max_m: f64,
    /// Where a rotation or bend ray ends if nothing stops it first, rad.
    pub max_rad: f64,
}

impl LimitSettings {
    /// Steps of 1/200 of the nominal length and 0.5 deg, rays up to one nominal length and
    /// 180 deg, at `strain_limit`.
    pub fn for_robot(robot: &Robot, strain_limit: f64) -> Self {
        let length = robot.params().nominal_length_m;
        LimitSettings {
            strain_limit,
            step_m: length / 200.0,
            step_rad: 0.5_f64.to_radians(),
            max_m: length,
            max_rad: std::f64::consts::PI,
        }
    }
}

/// What ended a ray.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Stop {
    /// A tube would exceed the strain limit.
    Strain {
        /// The leg (0-based) whose strain exceeded it first.
        leg: usize,
    },
    /// An actuator would leave its stroke.
    Stroke {
        /// The leg (0-based).
        leg: usize,
    },
    /// The inverse solve did not converge.
    NotConverged,
    /// The equilibrium would not be stable with the actuators held.
    Unstable,
    /// The ray's end was reached with nothing stopping it.
    RayEnd,
}

/// The limit of one motion in one direction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RayLimit {
    /// The motion.
    pub motion: Motion,
    /// +1 or -1.
    pub sign: f64,
    /// How far the motion goes within every limit: m for translations, rad otherwise.
    pub extent: f64,
    /// What stopped it.
    pub stop: Stop,
    /// The largest tube strain at the limit.
    pub strain: f64,
    /// The actuator displacements at the limit, m.
    pub q_m: Vec<f64>,
    /// Inverse solves taken.
    pub solves: usize,
}

/// The isolated motion limits of a robot.
pub struct MotionLimits {
    robot: Robot,
    solver: Solver,
    matrices: MatrixWorkspace,
    home: RobotState,
    settings: LimitSettings,
    solves: usize,
}

impl MotionLimits {
    /// Limits about `home`, a solved state of `robot` (e.g. `F_qw` at `q = 0`).
    pub fn new(robot: Robot, home: RobotState, settings: LimitSettings) -> Self {
        let solver = Solver::new(robot.clone(), Formulation::InverseGW, benchmark_options());
        MotionLimits {
            matrices: MatrixWorkspace::new(robot.clone()),
            robot,
            solver,
            home,
            settings,
            solves: 0,
        }
    }

    /// Every motion of [`Motion::ALL`] in both directions.
    pub fn all(&mut self) -> Vec<RayLimit> {
        Motion::ALL
            .iter()
            .flat_map(|&m| [(m, 1.0), (m, -1.0)])
            .map(|(m, sign)| self.ray(m, sign))
            .collect()
    }

    /// The limit of `motion` in direction `sign`.
    pub fn ray(&mut self, motion: Motion, sign: f64) -> RayLimit {
        self.solves = 0;
        let (step, max) = match motion.is_angular() {
            true => (self.settings.step_rad, self.settings.max_rad),
            false => (self.settings.step_m, self.settings.max_m),
        };
        let step = step.max(max / f64::from(MAX_STEPS_PER_RAY));
        self.solver.reset();
        let mut good = self.home.clone();
        let mut s = 0.0;
        let mut stop = Stop::RayEnd;
        while s < max {
            let next = (s + step).min(max);
            match self.try_pose(&good, motion.pose(&self.home.pose, sign, next)) {
                Ok(state) => (good, s) = (state, next),
                Err(why) => {
                    stop = why;
                    (good, s) = self.bisect(motion, sign, good, s, next, &mut stop);
                    break;
                }
            }
        }
        RayLimit {
            motion,
            sign,
            extent: s,
            stop,
            strain: self.max_strain(&good).0,
            q_m: good.legs.iter().map(|leg| leg.q_m).collect(),
            solves: self.solves,
        }
    }

    /// Four halvings between the good `s_good` and the failing `s_bad`; the last good
    /// state and parameter, `stop` set to what stopped the last failure.
    fn bisect(
        &mut self,
        motion: Motion,
        sign: f64,
        mut good: RobotState,
        mut s_good: f64,
        mut s_bad: f64,
        stop: &mut Stop,
    ) -> (RobotState, f64) {
        for _ in 0..4 {
            let mid = 0.5 * (s_good + s_bad);
            match self.try_pose(&good, motion.pose(&self.home.pose, sign, mid)) {
                Ok(state) => (good, s_good) = (state, mid),
                Err(why) => (*stop, s_bad) = (why, mid),
            }
        }
        (good, s_good)
    }

    /// The solved state at `pose`, warm-started from `from`, if it keeps every limit.
    fn try_pose(&mut self, from: &RobotState, pose: Isometry3<f64>) -> Result<RobotState, Stop> {
        let mut state = from.clone();
        state.pose = pose;
        self.solver.set_anchor(from);
        self.solves += 1;
        self.solver
            .solve(&mut state)
            .map_err(|_| Stop::NotConverged)?;
        for (leg, (params, solved)) in self.robot.params().legs.iter().zip(&state.legs).enumerate()
        {
            if !(params.stroke.min_m..=params.stroke.max_m).contains(&solved.q_m) {
                return Err(Stop::Stroke { leg });
            }
        }
        let (strain, leg) = self.max_strain(&state);
        if strain > self.settings.strain_limit {
            return Err(Stop::Strain { leg });
        }
        if !self.matrices.stability_margin(&state).is_finite() {
            return Err(Stop::Unstable);
        }
        Ok(state)
    }

    /// The largest tube strain of `state` and its leg.
    fn max_strain(&self, state: &RobotState) -> (f64, usize) {
        (0..self.robot.leg_count())
            .map(|i| (self.robot.leg_strain(i, &state.legs[i], None), i))
            .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn home() -> Isometry3<f64> {
        Isometry3::translation(0.0, 0.0, 0.04)
    }

    #[test]
    fn translations_and_rotations_move_only_along_their_axis() {
        let p = Motion::Translate(1).pose(&home(), -1.0, 0.003);
        assert!((p.translation.vector - Vector3::new(0.0, -0.003, 0.04)).norm() < 1e-15);
        assert!(p.rotation.angle() < 1e-15);
        let r = Motion::Rotate(2).pose(&home(), 1.0, 0.5);
        assert_eq!(r.translation, home().translation);
        assert!((r.rotation.scaled_axis() - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-12);
    }

    /// A bend by 45 deg towards +x tilts the z axis by 45 deg towards +x and puts the end
    /// effector on the arc of the home height: (L (1 - cos t) / t, 0, L sin t / t).
    #[test]
    fn a_bend_follows_a_constant_curvature_arc() {
        let t = 45f64.to_radians();
        let l = 0.04;
        for (a, toward) in [(0, Vector3::x()), (1, Vector3::y())] {
            let b = Motion::Bend(a).pose(&home(), 1.0, t);
            let z = b.rotation * Vector3::z();
            assert!(
                (z - (toward * t.sin() + Vector3::z() * t.cos())).norm() < 1e-12,
                "{a}: {z}"
            );
            let arc = toward * l * (1.0 - t.cos()) / t + Vector3::z() * l * t.sin() / t;
            assert!((b.translation.vector - arc).norm() < 1e-15);
        }
        // The seed's "45 deg with 15 mm": 15.6 mm sideways on the gripper's 41.9 mm.
        let side = 0.04186 * (1.0 - t.cos()) / t;
        assert!((side - 0.0156).abs() < 1e-4, "{side}");
        // Straight at 0, continuous through it.
        let tiny = Motion::Bend(0).pose(&home(), 1.0, 1e-12);
        assert!((tiny.translation.vector - home().translation.vector).norm() < 1e-12);
    }
}
