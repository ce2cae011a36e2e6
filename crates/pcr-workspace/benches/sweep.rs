//! A representative workspace sweep: prototype-406 (the seed's published robot, whose
//! forward solves are well conditioned) at 4 positions per leg over +-15 mm of stroke
//! (4^6 = 4096 forward solves in 16 blocks, each pose's stability included), unloaded
//! and under a 1 N +x tip load. The gripper PCR's full 8^6 sweep is measured by the
//! command itself (docs/workspace.md, Speed).
#![allow(clippy::unwrap_used, missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector6;
use pcr_model::{Robot, StrokeLimits};
use pcr_workspace::{Shard, SweepSpec};

fn spec(wrench: Vector6<f64>) -> SweepSpec {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/prototype-406.toml"
    );
    let mut params = pcr_config::load(path).unwrap().robot.params;
    for leg in &mut params.legs {
        leg.stroke = StrokeLimits {
            min_m: -15e-3,
            max_m: 15e-3,
        };
    }
    let mut spec = SweepSpec::new("prototype-406", Robot::new(params).unwrap(), 4);
    spec.wrench = wrench;
    spec
}

fn sweep(c: &mut Criterion) {
    let mut group = c.benchmark_group("workspace");
    group.sample_size(10);
    for (name, wrench) in [
        ("prototype_4^6_unloaded", Vector6::zeros()),
        (
            "prototype_4^6_1N_x",
            Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        ),
    ] {
        let spec = spec(wrench);
        group.bench_function(name, |b| {
            b.iter(|| {
                spec.run(Shard::WHOLE, false, &|_| {})
                    .unwrap()
                    .summary
                    .converged
            })
        });
    }
    group.finish();
}

criterion_group!(benches, sweep);
criterion_main!(benches);
