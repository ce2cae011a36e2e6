#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]
//! Criterion benches: the published inverse benchmark, the gripper teleoperation step, a
//! cold inverse solve, J/C/K/W and the gate's stability margin. Robot parameters from
//! the test fixtures (issue 2 table).

#[path = "../tests/support/mod.rs"]
mod support;

use criterion::{criterion_group, criterion_main, Criterion};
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

criterion_group!(
    benches,
    rod_integration,
    published_ik,
    teleop_step,
    cold_solve,
    matrices,
    stability
);
criterion_main!(benches);
