//! A representative workspace sweep: gripper-pcr at 4 positions per leg (4^6 = 4096
//! forward solves, one block per 512 samples as in a small sharded run), unloaded and
//! under the seed's 1 N +x tip load.
#![allow(clippy::unwrap_used, missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector6;
use pcr_model::Robot;
use pcr_workspace::{Shard, SweepSpec};

fn spec(wrench: Vector6<f64>) -> SweepSpec {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/gripper-pcr.toml");
    let config = pcr_config::load(path).unwrap();
    let mut spec = SweepSpec::new("gripper-pcr", Robot::new(config.robot.params).unwrap(), 4);
    spec.block_len = 512;
    spec.wrench = wrench;
    spec
}

fn sweep(c: &mut Criterion) {
    let mut group = c.benchmark_group("workspace");
    group.sample_size(10);
    for (name, wrench) in [
        ("gripper_4^6_unloaded", Vector6::zeros()),
        (
            "gripper_4^6_1N_x",
            Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        ),
    ] {
        let spec = spec(wrench);
        group.bench_function(name, |b| {
            b.iter(|| spec.run(Shard::WHOLE, false, &|_| {}).summary.converged)
        });
    }
    group.finish();
}

criterion_group!(benches, sweep);
criterion_main!(benches);
