//! The sensing thread's solves (`pcrd::sensing::ForceEstimator`) when the legs have moved
//! far since the last solution (a pause, a zero taken elsewhere): where the warm solve
//! stops at its cap, the estimator goes through the inverse from the same warm state
//! (`pcr_model::ThroughInverse`), never cold.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use nalgebra::{Isometry3, Vector6};
use pcr_model::{Formulation, Robot, Solver, SolverOptions};
use pcr_teleop::ik::LEGS;
use pcr_teleop::sensing::{LoadCellSource, SensingSample, SensingSettings};
use pcrd::sensing::ForceEstimator;

/// Legs in the gripper's twist pattern, `mm` each way: a soft mode, far for a warm solve.
fn twisted(mm: f64) -> [f64; LEGS] {
    std::array::from_fn(|i| if i % 2 == 0 { mm * 1e-3 } else { -mm * 1e-3 })
}

/// The gripper, exact load cells at `legs_m` under `wrench` (the model's actuator forces,
/// solved cold), and the sample they make.
fn sample(robot: &Robot, legs_m: [f64; LEGS], wrench: Vector6<f64>, ms: u64) -> SensingSample {
    let z = robot.params().nominal_length_m;
    let mut knowns = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), &legs_m);
    knowns.wrench = wrench;
    let mut forward = Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    let (state, _) = forward.solve_cold(&knowns).unwrap();
    SensingSample {
        measured_at: Duration::from_millis(ms),
        legs_m,
        readings_n: std::array::from_fn(|i| state.legs[i].tau_n),
    }
}

fn estimator() -> (Robot, ForceEstimator) {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
    let (config, _) = pcr_config::load_session(path).unwrap();
    let settings = SensingSettings {
        source: LoadCellSource::Board,
        ..SensingSettings::default()
    };
    let params = config.robot.params;
    let estimator = ForceEstimator::new(params.clone(), &settings).unwrap();
    (Robot::new(params).unwrap(), estimator)
}

#[test]
fn a_zero_and_an_estimate_far_from_the_last_solution_are_solved_warm() {
    let (robot, mut estimator) = estimator();
    // The warm forward solve from home to the legs twisted 1 mm each way, as the sensing
    // thread solves (the benchmark's tolerances, a teleoperation step's coarse
    // continuation, anchored at the last solution), fails: what the estimator must not
    // answer with a cold solve.
    let z = robot.params().nominal_length_m;
    let mut home = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), &[0.0; LEGS]);
    let options = SolverOptions {
        min_continuation_step: pcrd::ik::STEP_MIN_CONTINUATION,
        ..pcr_model::scenario::benchmark_options()
    };
    let mut forward = Solver::new(robot.clone(), Formulation::ForwardQW, options);
    forward.solve(&mut home).unwrap();
    let mut far = home.clone();
    for (leg, q) in far.legs.iter_mut().zip(twisted(1.0)) {
        leg.q_m = q;
    }
    forward.set_anchor(&home);
    let direct = forward.solve(&mut far);
    assert!(direct.is_err(), "the warm solve converges: no test");
    // A zero there, from the estimator's home solution.
    let zero = sample(&robot, twisted(1.0), Vector6::zeros(), 0);
    let offsets = estimator.zero(&zero).expect("the zero is taken");
    // The cells read the model exactly: offsets within the solves' tolerances (the
    // sensing thread's are the benchmark's, 1 um and 1e-6 N), far under any cell's noise.
    assert!(offsets.iter().all(|o| o.abs() < 1e-4), "{offsets:?}");
    // Then 2.94 N along +z with the legs back at home: the estimate from the twisted
    // state, the same distance away.
    let load = Vector6::new(0.0, 0.0, 2.94, 0.0, 0.0, 0.0);
    let estimate = estimator
        .estimate(&sample(&robot, [0.0; LEGS], load, 40))
        .expect("the estimate converges");
    let force = estimate.wrench.force_n;
    assert!(
        (force.z - 2.94).abs() < 1e-3 && force.xy().norm() < 1e-3,
        "{force}"
    );
}
