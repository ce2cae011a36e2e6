//! Load cells that read what the kinetostatics model says the rods carry.
//!
//! The force-sensing robot of seed Sec. 5.1 has a load cell between each leg actuator and
//! its rod, measuring the rod's axial force at its base. The emulated board computes that
//! reading with the project's one solver: for the legs' current positions and an applied
//! tip wrench it solves the forward problem `F_qw` (warm-started from the previous sample)
//! and reports each leg's actuator force `tau_i = -n_iz(0)`. A positive force is a rod in
//! compression, pushing back against the actuator's extension, which is the sign the
//! plant's load input takes.

use nalgebra::{Isometry3, Vector6};
use pcr_model::{Formulation, ParamError, Robot, RobotParams, RobotState, Solver, SolverOptions};

use crate::board::LoadCells;

/// Load cells on the first `n` actuators (the legs) of a robot, in leg order.
#[derive(Debug)]
pub struct KinetostaticLoadCells {
    solver: Solver,
    state: RobotState,
    /// Actuator position (from the retracted end) at which each leg's `q` is zero, m.
    home_m: Vec<f64>,
}

impl KinetostaticLoadCells {
    /// Load cells for the robot `params` carrying `tip_wrench` (`[F; M]` in N and N*m,
    /// global frame, at the end-effector centroid). Home of each leg is where its stroke
    /// puts `q = 0` (`-stroke.min_m` from the retracted end).
    pub fn new(params: RobotParams, tip_wrench: Vector6<f64>) -> Result<Self, ParamError> {
        let home_m = params.legs.iter().map(|leg| -leg.stroke.min_m).collect();
        let robot = Robot::new(params)?;
        let home_pose = Isometry3::translation(0.0, 0.0, robot.params().nominal_length_m);
        let mut state = robot.straight_guess(home_pose, &[]);
        state.wrench = tip_wrench;
        let solver = Solver::new(robot, Formulation::ForwardQW, SolverOptions::default());
        Ok(Self {
            solver,
            state,
            home_m,
        })
    }
}

impl LoadCells for KinetostaticLoadCells {
    /// Leg forces for actuator `positions_m`; `None` for the cable actuators, and for every
    /// leg when the model does not converge at these positions (a load cell with no
    /// reading, rather than a made-up one).
    fn forces_n(&mut self, positions_m: &[f64]) -> Vec<Option<f64>> {
        let legs = self.home_m.len();
        let mut forces = vec![None; positions_m.len()];
        if positions_m.len() < legs {
            return forces;
        }
        for ((leg, position), home) in self
            .state
            .legs
            .iter_mut()
            .zip(positions_m)
            .zip(&self.home_m)
        {
            leg.q_m = position - home;
        }
        if self.solver.solve(&mut self.state).is_ok() {
            for (force, leg) in forces.iter_mut().zip(&self.state.legs) {
                *force = Some(leg.tau_n);
            }
        }
        forces
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pcr_model::{
        BaseConfig, CrossSection, JointKind, LegGeometry, Material, RodParams, ShearSpec,
        StrokeLimits,
    };

    /// A symmetric three-legged robot: under a central vertical load each leg carries a third.
    fn tripod() -> RobotParams {
        let stroke = StrokeLimits {
            min_m: -0.005,
            max_m: 0.005,
        };
        let legs = (0..3)
            .map(|i| {
                let angle = f64::from(i) * 2.0 * std::f64::consts::PI / 3.0;
                LegGeometry::on_circles(0.03, angle, 0.03, angle, stroke)
            })
            .collect();
        RobotParams {
            rod: RodParams {
                material: Material {
                    youngs_modulus_pa: 200e9,
                    shear: ShearSpec::PoissonRatio(0.3),
                },
                section: CrossSection::SolidWire { radius_m: 0.5e-3 },
            },
            legs,
            nominal_length_m: 0.1,
            base: BaseConfig::NoBasePlate,
            proximal_joint: JointKind::Fixed,
            distal_joint: JointKind::Fixed,
            distributed_load: None,
            integration_steps: pcr_model::DEFAULT_INTEGRATION_STEPS,
        }
    }

    #[test]
    fn a_central_load_is_shared_equally_and_cables_read_nothing() {
        let weight_n = 3.0;
        let mut cells =
            KinetostaticLoadCells::new(tripod(), Vector6::new(0.0, 0.0, -weight_n, 0.0, 0.0, 0.0))
                .unwrap();
        let home = [0.005, 0.005, 0.005, 0.025];
        let forces = cells.forces_n(&home);
        assert_eq!(forces[3], None);
        for force in &forces[..3] {
            let force = force.expect("converged at home");
            assert!((force - weight_n / 3.0).abs() < 1e-9, "{force}");
        }
    }

    #[test]
    fn forces_follow_the_legs() {
        let mut cells = KinetostaticLoadCells::new(tripod(), Vector6::zeros()).unwrap();
        let unloaded = cells.forces_n(&[0.005, 0.005, 0.005]);
        assert!(
            unloaded.iter().all(|f| f.is_some_and(|f| f.abs() < 1e-9)),
            "{unloaded:?}"
        );
        // Extending one leg of fixed-fixed rods pushes the platform up and tilts it: that leg
        // is compressed, the others pulled.
        let moved = cells.forces_n(&[0.006, 0.005, 0.005]);
        let f: Vec<f64> = moved.iter().map(|f| f.expect("converged")).collect();
        assert!(f[0] > 0.0 && f[1] < 0.0 && f[2] < 0.0, "{f:?}");
        assert!(
            (f[0] + f[1] + f[2]).abs() < 1e-6,
            "no external load: forces balance, {f:?}"
        );
    }
}
