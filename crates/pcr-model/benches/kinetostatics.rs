#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]
//! Criterion benches: the published inverse benchmark, the gripper teleoperation step, a
//! cold inverse solve, J/C/K/W, the gate's stability margin and the inverse of a Jacobian.
//! Robot parameters from the test fixtures (issue 2 table).

#[path = "../tests/support/mod.rs"]
mod support;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::DMatrix;
use pcr_model::arrowhead::ArrowheadInverse;
use pcr_model::linalg::PseudoInverse;
use pcr_model::residual;
use pcr_model::scenario::{benchmark_options, cold_inverse, published_ik_start, Scenario};
use pcr_model::{stability_margin, Formulation, MatrixWorkspace, Robot, Solver};
use std::hint::black_box;

fn published_ik(c: &mut Criterion) {
    let mut scenario = Scenario::published_ik(support::prototype_406()).unwrap();
    c.bench_function("published_ik_warm_solve", |b| {
        b.iter(|| black_box(scenario.step().unwrap()))
    });
}

fn teleop_step(c: &mut Criterion) {
    let mut scenario = Scenario::gripper_teleop(support::gripper_pcr()).unwrap();
    c.bench_function("gripper_teleop_step", |b| {
        b.iter(|| black_box(scenario.step().unwrap()))
    });
}

fn cold_solve(c: &mut Criterion) {
    let robot = Robot::new(support::prototype_406()).unwrap();
    let mut solver = Solver::new(robot, Formulation::InverseGW, benchmark_options());
    c.bench_function("cold_inverse_prototype", |b| {
        b.iter(|| black_box(cold_inverse(&mut solver, published_ik_start()).unwrap()))
    });
    let robot = Robot::new(support::gripper_pcr()).unwrap();
    let mut solver = Solver::new(robot, Formulation::InverseGW, benchmark_options());
    let target = support::pose([0.001, -0.0005, 0.041], [0.02, 0.0, 0.05]);
    c.bench_function("cold_inverse_gripper", |b| {
        b.iter(|| black_box(cold_inverse(&mut solver, target).unwrap()))
    });
}

fn matrices(c: &mut Criterion) {
    let robot = Robot::new(support::prototype_406()).unwrap();
    let state = support::solve_home(&robot);
    let mut workspace = MatrixWorkspace::new(robot);
    c.bench_function("matrices_prototype", |b| {
        b.iter(|| black_box(workspace.compute(&state).unwrap()))
    });
}

/// The teleoperation gate's stability margin: the compliance alone and its eigenvalues,
/// at the gripper's home (once per candidate step).
fn stability(c: &mut Criterion) {
    let robot = Robot::new(support::gripper_pcr()).unwrap();
    let state = support::solve_home(&robot);
    let mut workspace = MatrixWorkspace::new(robot);
    c.bench_function("stability_margin_gripper", |b| {
        b.iter(|| {
            let compliance = workspace.compliance(&state).unwrap();
            black_box(stability_margin(&compliance, &state.pose.rotation))
        })
    });
}

fn rod_integration(c: &mut Criterion) {
    let robot = Robot::new(support::prototype_406()).unwrap();
    let state = support::solve_home(&robot);
    c.bench_function("rod_integration_prototype", |b| {
        b.iter(|| black_box(robot.rod_tip(0, black_box(&state.legs[0]))))
    });
}

/// The inverse of the gripper's `F_qw` Jacobian at home (42 x 42), the solver's work after
/// each fresh Jacobian: by the Schur complement of the arrowhead, and by the dense LU
/// it replaces.
fn jacobian_inverse(c: &mut Criterion) {
    let robot = Robot::new(support::gripper_pcr()).unwrap();
    let state = support::solve_home(&robot);
    let vars = Formulation::ForwardQW.unknowns(&robot);
    let n = residual::residual_len(&robot);
    let mut tips = vec![robot.rod_tip(0, &state.legs[0]); robot.leg_count()];
    residual::integrate_all(&robot, &state, &mut tips);
    let mut j = DMatrix::zeros(n, n);
    let (mut plus, mut minus) = (vec![0.0; n], vec![0.0; robot.rows_per_rod()]);
    residual::jacobian(&robot, &state, &tips, &vars, &mut j, &mut plus, &mut minus);
    let mut h = DMatrix::zeros(n, n);
    let layout = residual::jacobian_layout(&robot, &vars).unwrap();
    let mut arrowhead = ArrowheadInverse::new(layout);
    c.bench_function("jacobian_inverse_gripper_arrowhead", |b| {
        b.iter(|| black_box(arrowhead.compute(black_box(&j), &mut h)))
    });
    let mut dense = PseudoInverse::new(n, n);
    c.bench_function("jacobian_inverse_gripper_dense", |b| {
        b.iter(|| black_box(dense.compute_minimum_norm(black_box(&j), &mut h)))
    });
}

criterion_group!(
    benches,
    rod_integration,
    jacobian_inverse,
    published_ik,
    teleop_step,
    cold_solve,
    matrices,
    stability
);
criterion_main!(benches);
