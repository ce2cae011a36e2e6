//! The sensing bounds of seed Sec. 5.1 on its force-sensing PCR (config/sensing-145.toml).
#![allow(clippy::unwrap_used)]

use pcr_analysis::sensing::{sampled_qtau_range, wrench_bounds, InputRanges, Sensing};
use pcr_model::{scenario::cold_forward, KinetostaticMatrices, MatrixWorkspace, Robot, RobotState};

fn nominal() -> (Robot, RobotState) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/sensing-145.toml");
    let robot = Robot::new(pcr_config::load(path).unwrap().robot.params).unwrap();
    let (state, _) = cold_forward(&robot, &[0.0; 6]).unwrap();
    (robot, state)
}

fn nominal_matrices() -> KinetostaticMatrices {
    let (robot, state) = nominal();
    MatrixWorkspace::new(robot).compute(&state).unwrap()
}

#[test]
fn sampling_the_nonlinear_model_agrees_with_the_linear_bound_of_eq_5_2() {
    // The seed's inputs (0.1 N on tau, 0.5 mm on q) drawn 2000 times and each solved with
    // F_qtau: the spread of the sensed wrench is the linearised range to within the
    // sampling error of a standard deviation (1/sqrt(2 n) = 1.6 %) and the model's
    // curvature over half a millimetre.
    let (robot, state) = nominal();
    let inputs = InputRanges::default();
    let linear = &wrench_bounds(&nominal_matrices(), &inputs)[0];
    let sampled = sampled_qtau_range(&robot, &state, &inputs, 2000, 5);
    assert_eq!((sampled.samples, sampled.failed), (2000, 0));
    for k in 0..6 {
        let ratio = sampled.range[k] / linear.range[k];
        assert!(
            (ratio - 1.0).abs() < 0.06,
            "component {k}: {sampled:?} vs {linear:?}"
        );
    }
    // Without errors the sensed wrench does not spread; a run replays.
    let none = InputRanges {
        tau_n: 0.0,
        q_m: 0.0,
        ..inputs
    };
    let still = sampled_qtau_range(&robot, &state, &none, 10, 5);
    assert!(still.range.iter().all(|r| *r < 1e-9), "{still:?}");
    assert_eq!(
        sampled_qtau_range(&robot, &state, &inputs, 50, 9),
        sampled_qtau_range(&robot, &state, &inputs, 50, 9)
    );
}

#[test]
fn a_vertical_force_is_the_sum_of_the_actuator_forces_so_its_range_adds_theirs() {
    // At nominal the wires stand straight up: a tip force Fz is carried as the sum of the
    // six actuator forces, so six independent 0.1 N ranges give sqrt(6) x 0.1 N, whatever
    // the positions' uncertainty (they only load the wires laterally here).
    for q_m in [0.5e-3, 1e-3] {
        let inputs = InputRanges {
            q_m,
            ..InputRanges::default()
        };
        let bounds = wrench_bounds(&nominal_matrices(), &inputs);
        let qtau = &bounds[0];
        assert_eq!(qtau.sensing, Sensing::ActuationQTau);
        let sum_of_six = 0.1 * 6f64.sqrt();
        assert!(
            (qtau.range[2] - sum_of_six).abs() < 0.01 * sum_of_six,
            "{qtau:?}"
        );
    }
}

#[test]
fn deflection_based_sensing_from_pose_and_positions_is_the_ill_conditioned_one() {
    // Seed Sec. 5.1: with 0.2 mm on the pose and 1 mm on q, F_gq's range is enormous (C is
    // nearly singular); the actuation-based F_qtau is the well-conditioned one.
    let inputs = InputRanges {
        q_m: 1e-3,
        ..InputRanges::default()
    };
    let bounds = wrench_bounds(&nominal_matrices(), &inputs);
    let (qtau, gq) = (&bounds[0], &bounds[1]);
    assert_eq!(gq.sensing, Sensing::DeflectionGQ);
    assert!(
        gq.max_force_n > 100.0 * qtau.max_force_n,
        "{gq:?} vs {qtau:?}"
    );
    assert!(
        gq.max_moment_nm > 10.0 * qtau.max_moment_nm,
        "{gq:?} vs {qtau:?}"
    );
}
