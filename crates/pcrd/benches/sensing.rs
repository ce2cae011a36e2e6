//! Cost of one sensing step of the daemon's sensing thread (`ForceEstimator`) on the
//! gripper PCR of `config/gripper-pcr.toml`, beside the tick's IK step (`--bench tick`):
//! `F_qtau` warm from the previous estimate plus the eq. 5.2 bound at its pose, for load
//! cells reading a 1 N tip load while the legs move back and forth 0.08 mm a tick (the
//! tick benchmark's 2 mm/s).
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Isometry3;
use nalgebra::Vector6;
use pcr_model::{Formulation, Robot, Solver, SolverOptions};
use pcr_teleop::ik::LEGS;
use pcr_teleop::sensing::{LoadCellSource, SensingSample, SensingSettings};
use pcrd::sensing::ForceEstimator;

/// The legs of sample `k`: leg 0 and leg 3 moving in opposition, 0.08 mm a sample, 50
/// samples each way.
fn legs(k: usize) -> [f64; LEGS] {
    let phase = (k % 100) as f64;
    let q = 0.08e-3 * if phase < 50.0 { phase } else { 100.0 - phase };
    [q, 0.0, 0.0, -q, 0.0, 0.0]
}

/// What exact load cells read at `legs_m` under `wrench`: the model's actuator forces.
fn readings(robot: &Robot, legs_m: &[f64; LEGS], wrench: Vector6<f64>) -> [f64; LEGS] {
    let z = robot.params().nominal_length_m;
    let mut knowns = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), legs_m);
    knowns.wrench = wrench;
    let mut forward = Solver::new(
        robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    let (state, _) = forward.solve_cold(&knowns).expect("the model converges");
    std::array::from_fn(|i| state.legs[i].tau_n)
}

fn sensing(c: &mut Criterion) {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
    let (config, _) = pcr_config::load_session(path).unwrap();
    let params = config.robot.params;
    let robot = Robot::new(params.clone()).unwrap();
    let settings = SensingSettings {
        source: LoadCellSource::Board,
        ..SensingSettings::default()
    };
    let mut estimator = ForceEstimator::new(params.clone(), &settings).unwrap();
    let zero = SensingSample {
        measured_at: Duration::ZERO,
        legs_m: [0.0; LEGS],
        readings_n: readings(&robot, &[0.0; LEGS], Vector6::zeros()),
    };
    estimator.zero(&zero).unwrap();
    let load = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let samples: Vec<SensingSample> = (0..100)
        .map(|k| SensingSample {
            measured_at: Duration::from_millis(40 * k as u64),
            legs_m: legs(k),
            readings_n: readings(&robot, &legs(k), load),
        })
        .collect();
    let first = estimator.estimate(&samples[0]).unwrap();
    assert!(
        (first.wrench.force_n.x - 1.0).abs() < 1e-3,
        "{:?}",
        first.wrench
    );
    let mut k = 0;
    c.bench_function("sensing_qtau_gripper_step_with_bound", |b| {
        b.iter(|| {
            k = (k + 1) % samples.len();
            black_box(estimator.estimate(&samples[k]).expect("converges"))
        })
    });
}

criterion_group!(benches, sensing);
criterion_main!(benches);
