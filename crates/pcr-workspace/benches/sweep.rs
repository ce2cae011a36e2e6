//! Representative workspace sweeps: prototype-406 (the seed's published robot, whose
//! forward solves are well conditioned) at 4 positions per leg over +-15 mm of stroke
//! (4^6 = 4096 forward solves in 16 blocks, each pose's stability included), unloaded
//! and under a 1 N +x tip load; and the gripper PCR's full 8^6 sweep cut to its first two
//! blocks of 64 (shard 0/32: 8,192 solves, one block a core on two cores). The whole
//! 8^6 sweep is measured by the command itself (docs/workspace.md, Speed).
#![allow(clippy::unwrap_used, missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector6;
use pcr_model::{Robot, StrokeLimits};
use pcr_workspace::{Shard, SweepSpec};

fn params(config: &str) -> pcr_model::RobotParams {
    let path = format!("{}/../../config/{config}.toml", env!("CARGO_MANIFEST_DIR"));
    pcr_config::load(&path).unwrap().robot.params
}

fn spec(wrench: Vector6<f64>) -> SweepSpec {
    let mut params = params("prototype-406");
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
    let gripper = SweepSpec::new("gripper-pcr", Robot::new(params("gripper-pcr")).unwrap(), 8);
    let first_two_blocks = Shard {
        index: 0,
        count: 32,
    };
    group.bench_function("gripper_8^6_blocks_0_1", |b| {
        b.iter(|| {
            gripper
                .run(first_two_blocks, false, &|_| {})
                .unwrap()
                .summary
                .converged
        })
    });
    group.finish();
}

criterion_group!(benches, sweep);
criterion_main!(benches);
