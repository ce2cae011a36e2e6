//! Shared helpers of the integration tests and benches: the three seed robots as loaded
//! from `config/*.toml` by `pcr-config` (one source of truth for their parameters), poses,
//! and a home solve.
#![allow(dead_code, clippy::unwrap_used)]

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pcr_model::RobotParams;

/// The robot parameters of `config/<name>.toml`, loaded and validated by `pcr-config`.
pub fn config_robot(name: &str) -> RobotParams {
    let path = format!("{}/../../config/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    pcr_config::load(&path)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .robot
        .params
}

/// Sec. 3.7.1: 1.3 mm music wire, holes on 87 mm, 406 mm, base plate, torsionless ends.
pub fn prototype_406() -> RobotParams {
    config_robot("prototype-406")
}

/// Sec. 3.8.1: NiTi tube 0.597/0.495 mm, 5 mm radius, 12 deg offset, 42 mm, fixed ends.
pub fn gripper_pcr() -> RobotParams {
    config_robot("gripper-pcr")
}

/// Sec. 5.1.1: 1.04 mm AISI 302/304 wire, 32.9 mm radius, 8 deg, 145 mm, no base plate,
/// fixed at both ends.
pub fn sensing_145() -> RobotParams {
    config_robot("sensing-145")
}

/// Every seed robot with its name.
pub fn all_robots() -> Vec<(&'static str, RobotParams)> {
    vec![
        ("prototype-406", prototype_406()),
        ("gripper-pcr", gripper_pcr()),
        ("sensing-145", sensing_145()),
    ]
}

/// Pose from a position (m) and a rotation vector (rad).
pub fn pose(position_m: [f64; 3], rotation_vector: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(position_m[0], position_m[1], position_m[2]),
        UnitQuaternion::from_scaled_axis(Vector3::from(rotation_vector)),
    )
}

use pcr_model::{Formulation, Robot, RobotState, Solver, SolverOptions};

/// Solve `F_qw` at home (all `q = 0`, no load) from the straight guess.
pub fn solve_home(robot: &Robot) -> RobotState {
    let n = robot.leg_count();
    let z = robot.params().nominal_length_m;
    let mut state = robot.straight_guess(pose([0.0, 0.0, z], [0.0; 3]), &vec![0.0; n]);
    Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    )
    .solve(&mut state)
    .unwrap();
    state
}

#[allow(unused_imports)]
pub use pcr_model::body_twist;

/// `robot`'s home solution and the inverse (`F_gw`) solution `mm` away along x, as
/// the IK thread would hold it.
pub fn home_and_inverse_at(robot: &Robot, mm: f64) -> (RobotState, RobotState) {
    let home = solve_home(robot);
    let mut inverse = Solver::new(
        robot.clone(),
        Formulation::InverseGW,
        SolverOptions::default(),
    );
    let mut moved = home.clone();
    // In steps of at most 0.25 mm: the inverse solve too has a basin.
    let steps = (mm.abs() / 0.25).ceil();
    for k in 1..=steps as usize {
        let x = mm * 1e-3 * k as f64 / steps;
        moved.pose = pcr_model::retract_pose(
            &home.pose,
            &nalgebra::Vector6::new(x, 0.0, 0.0, 0.0, 0.0, 0.0),
        );
        inverse.solve(&mut moved).unwrap();
    }
    (home, moved)
}

/// The gripper carrying 1 N along -z and 2 mN m about z at a pose 0.5 mm off `home` along
/// y (an inverse solve): the state, and its legs' actuations and forces, what load cells
/// would read for `F_qtau`.
pub fn loaded_near(robot: &Robot, home: &RobotState) -> (RobotState, Vec<f64>, Vec<f64>) {
    let mut loaded = home.clone();
    let offset = nalgebra::Vector6::new(0.0, 0.5e-3, 0.0, 0.0, 0.0, 0.0);
    loaded.pose = pcr_model::retract_pose(&home.pose, &offset);
    loaded.wrench = nalgebra::Vector6::new(0.0, 0.0, -1.0, 0.0, 0.0, 2e-3);
    let mut inverse = Solver::new(
        robot.clone(),
        Formulation::InverseGW,
        SolverOptions::default(),
    );
    inverse.solve(&mut loaded).unwrap();
    let q = loaded.legs.iter().map(|l| l.q_m).collect();
    let tau = loaded.legs.iter().map(|l| l.tau_n).collect();
    (loaded, q, tau)
}
