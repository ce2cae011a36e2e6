//! Tick-side cost of recording one tick on every channel (build the messages,
//! serialise, enqueue; the writer thread does the rest, here with no file so that its
//! compression does not compete for the two cores), and the file size of one minute
//! at 25 Hz.
//!
//! `cargo bench -p pcr-record --bench record -- --warm-up-time 1 --measurement-time 3`

#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use pcr_record::{Recorder, RecorderConfig};

fn record_one_tick(c: &mut Criterion) {
    let rec = Recorder::start(RecorderConfig {
        queue_capacity: 1 << 20,
        ..RecorderConfig::default()
    })
    .unwrap();
    let mut tick = 0;
    c.bench_function("record_tick_all_channels", |b| {
        b.iter(|| {
            common::record_tick(&rec, tick);
            tick += 1;
        })
    });
    let stats = rec.finish().unwrap();
    println!(
        "written {} messages, dropped {}",
        stats.total_written(),
        stats.dropped
    );
}

/// One minute at 25 Hz, a chunk about every 40 ticks as with the 1 s flush.
fn one_minute_file_size(_: &mut Criterion) {
    let (_dir, path) = common::temp_path("minute.mcap");
    let ticks = 25 * 60;
    let stats = common::record_session(
        &path,
        ticks,
        Duration::from_millis(1),
        Duration::from_millis(40),
    );
    let bytes = std::fs::metadata(&path).unwrap().len();
    println!(
        "one minute at 25 Hz: {} messages, {:.1} KiB ({:.0} B/tick)",
        stats.total_written(),
        bytes as f64 / 1024.0,
        bytes as f64 / ticks as f64
    );
}

criterion_group!(benches, record_one_tick, one_minute_file_size);
criterion_main!(benches);
