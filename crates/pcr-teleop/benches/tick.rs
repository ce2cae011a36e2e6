//! Cost of one core tick on the tick thread, with the Stewart-Gough fake standing in
//! for the solver (so the numbers are the core's own overhead plus trivial solves).
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use common::{drive, Bench, StewartGough};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn ticks(c: &mut Criterion) {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    c.bench_function("tick_engaged_free_motion", |b| {
        let mut sign = 1.0;
        b.iter(|| {
            sign = -sign;
            black_box(bench.tick(drive([sign * 0.002, 0.0, 0.0, 0.0, 0.0, 0.1])))
        })
    });

    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    for _ in 0..100 {
        bench.tick(drive([0.010, 0.0, 0.0, 0.0, 0.0, 0.0]));
    }
    c.bench_function("tick_engaged_at_strain_limit_with_search", |b| {
        b.iter(|| black_box(bench.tick(drive([0.010, 0.002, 0.0, 0.0, 0.0, 0.0]))))
    });
}

criterion_group!(benches, ticks);
criterion_main!(benches);
