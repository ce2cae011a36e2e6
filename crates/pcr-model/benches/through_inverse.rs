#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]
//! Criterion benches: forward problems of the gripper PCR started from the inverse
//! solution of another pose (the IK thread's state), solved through the inverse
//! (`pcr_model::ThroughInverse`), where the direct solve stops at its iteration cap.

#[path = "../tests/support/mod.rs"]
mod support;

use criterion::{criterion_group, criterion_main, Criterion};
use pcr_model::{Robot, SolverOptions, ThroughInverse};
use std::hint::black_box;

fn forward_from_inverse(c: &mut Criterion) {
    let robot = Robot::new(support::gripper_pcr()).unwrap();
    let (_, start) = support::home_and_inverse_at(&robot, 0.8);
    let mut through = ThroughInverse::new(robot, SolverOptions::default());
    c.bench_function("gripper_forward_from_inverse_state_0p8mm", |b| {
        b.iter(|| {
            let mut state = start.clone();
            black_box(through.solve_forward(&mut state, &[0.0; 6]).unwrap())
        })
    });
}

fn sensing_from_inverse(c: &mut Criterion) {
    let robot = Robot::new(support::gripper_pcr()).unwrap();
    let (home, start) = support::home_and_inverse_at(&robot, 1.0);
    let (_, q, tau) = support::loaded_near(&robot, &home);
    let mut through = ThroughInverse::new(robot, SolverOptions::default());
    c.bench_function("gripper_sensing_from_inverse_state_1mm", |b| {
        b.iter(|| {
            let mut state = start.clone();
            black_box(through.solve_sensing(&mut state, &q, &tau).unwrap())
        })
    });
}

criterion_group!(benches, forward_from_inverse, sensing_from_inverse);
criterion_main!(benches);
