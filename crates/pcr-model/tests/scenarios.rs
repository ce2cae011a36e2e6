//! The benchmark scenarios converge to their stated accuracy (correctness, not speed).
#![allow(clippy::unwrap_used)]
mod support;

use pcr_model::scenario::{published_ik_target, Scenario, PUBLISHED_IK_SOLVES};

#[test]
fn published_benchmark_path_shape() {
    let mm = |k: usize| {
        let p = published_ik_target(k).translation.vector;
        ((p.y - 0.020) * 1e3, (p.z - 0.480) * 1e3)
    };
    let close = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9;
    assert!(close(mm(0), (1.0, 1.0)));
    assert!(close(mm(99), (100.0, 100.0)));
    assert!(close(mm(100), (99.0, 99.0)));
    assert!(close(mm(199), (0.0, 0.0)));
    assert!(close(mm(200), (1.0, 1.0)));
}

#[test]
fn published_benchmark_reaches_its_accuracy() {
    let mut scenario = Scenario::published_ik(support::prototype_406()).unwrap();
    // All 50 000 solves of the published benchmark.
    let summary = scenario.run(PUBLISHED_IK_SOLVES);
    assert_eq!(summary.failures, 0, "{summary:?}");
    assert!(summary.worst_tip_error_m <= 1e-6 && summary.worst_force_balance_n <= 1e-6);
}

#[test]
fn gripper_teleop_reaches_its_accuracy() {
    let mut scenario = Scenario::gripper_teleop(support::gripper_pcr()).unwrap();
    let summary = scenario.run(2000);
    assert_eq!(summary.failures, 0, "{summary:?}");
    assert!(summary.worst_tip_error_m <= 1e-6 && summary.worst_force_balance_n <= 1e-6);
}

/// Started from the previous solution alone (no predictor), as the published code
/// starts: the same accuracy, and more Newton iterations per solve than with it.
#[test]
fn the_published_benchmark_without_the_predictor_reaches_its_accuracy() {
    let solves = 2000;
    let plain = Scenario::published_ik(support::prototype_406())
        .unwrap()
        .without_predictor()
        .run(solves);
    let predicted = Scenario::published_ik(support::prototype_406())
        .unwrap()
        .run(solves);
    assert_eq!(plain.failures, 0, "{plain:?}");
    assert!(plain.worst_tip_error_m <= 1e-6 && plain.worst_force_balance_n <= 1e-6);
    assert!(
        plain.iterations > predicted.iterations,
        "{plain:?} {predicted:?}"
    );
}
