//! measurement (temporary)
#![allow(clippy::expect_used, clippy::unwrap_used, missing_docs)]

use std::time::Duration;

use pcr_board::{FaultOptions, LineFaults};
use pcr_e2e::{board_port, emulator, prepared, run_session, timeline, Collector};
use pcr_teleop::TeleopState;
use pcrd::sources::InputSpec;

fn back_and_forth(seconds: u32) -> String {
    let mut text = format!(
        "end_s = {}.0\n[[step]]\nat_s = 0.0\ndeadman = false\n",
        seconds + 1
    );
    let mut t = 0.4;
    let mut sign = 1.0;
    while t < f64::from(seconds) {
        text += &format!(
            "[[step]]\nat_s = {t}\ndeadman = true\nlinear_mm_s = [{}, 0.0, 0.0]\n",
            sign
        );
        t += 2.0;
        sign = -sign;
    }
    text += &format!("[[step]]\nat_s = {}.0\ndeadman = false\n", seconds);
    text
}

#[test]
fn measure() {
    let rate: f64 = std::env::var("RATE")
        .map(|s| s.parse().unwrap())
        .unwrap_or(0.001);
    let secs: u32 = std::env::var("SECS")
        .map(|s| s.parse().unwrap())
        .unwrap_or(30);
    let noisy = LineFaults {
        corrupt_rate: rate,
        ..LineFaults::default()
    };
    let board = emulator(FaultOptions {
        seed: std::env::var("SEED")
            .map(|s| s.parse().unwrap())
            .unwrap_or(7),
        to_host: noisy.clone(),
        to_board: noisy,
        ..FaultOptions::default()
    });
    let mut collector = Collector {
        emulator: Some(&board),
        ..Collector::default()
    };
    let mut prep = prepared(
        InputSpec::Script("t".into()),
        Some(timeline(&back_and_forth(secs))),
        None,
    );
    if let Ok(ms) = std::env::var("IDLE") {
        prep.session.board.idle_telemetry_ms = ms.parse().unwrap();
    }
    let _ = run_session(
        prep,
        board_port(&board),
        &mut collector,
        Duration::from_secs(u64::from(secs) + 20),
    );
    let ticks = &collector.ticks;
    let mut prev = None;
    let mut gap = 0;
    let mut max_gap = 0;
    for t in ticks {
        if t.link.telemetry.is_some() {
            gap = 0
        } else {
            gap += 1;
            max_gap = max_gap.max(gap)
        }
        let s = (t.output.state, t.link.status);
        if Some(s) != prev {
            eprintln!(
                "{:7.2}s {:?} {:?} {:?}",
                t.now.as_secs_f64(),
                t.output.state,
                t.link.status,
                t.link.last_error
            );
            prev = Some(s);
        }
    }
    eprintln!("max ticks without telemetry {max_gap}");
    eprintln!("{:?}", ticks.last().unwrap().link.counters);
    let faults = ticks
        .windows(2)
        .filter(|w| {
            !matches!(w[0].output.state, TeleopState::Fault(_))
                && matches!(w[1].output.state, TeleopState::Fault(_))
        })
        .count();
    eprintln!("faults {faults}");
}
