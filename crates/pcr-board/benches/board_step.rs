//! How fast the native emulated board runs: one second of board time (the
//! firmware's PI loop at 250 Hz, plant steps at 2 kHz, idle telemetry) per
//! iteration, so the median is the wall time per board second.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use pcr_board::{BoardOptions, EmulatedBoard, FaultOptions, PlantConfig};

fn one_board_second(c: &mut Criterion) {
    let options = BoardOptions {
        plant: PlantConfig::shipped().unwrap(),
        baud: 115_200,
        faults: FaultOptions::default(),
        load_cell_period_s: 0.01,
    };
    let mut board = EmulatedBoard::new(&options, None).unwrap();
    c.bench_function("emulated board: 1 s of board time", |b| {
        b.iter(|| {
            let end = board.time_s() + 1.0;
            board.run_until(end).unwrap();
            board.host_read().len()
        })
    });
}

criterion_group!(benches, one_board_second);
criterion_main!(benches);
