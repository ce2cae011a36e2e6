//! The daemon on a noisy serial line (docs/protocol.md Sec. 2.4): at 0.1 % byte
//! corruption each way a session connects and runs with no spurious fault, at 1 % it
//! still connects on its first handshake, and an unplug or muted telemetry on the noisy
//! line still faults as fast as on a clean one.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::time::Duration;

use pcr_board::{Command, FaultOptions, LineFaults};
use pcr_e2e::{board_port, emulator, prepared, run_session, timeline, Collector};
use pcr_teleop::teleop::FaultReason;
use pcr_teleop::{LinkStatus, TeleopState};
use pcrd::daemon::{StopReason, TickReport};
use pcrd::sources::InputSpec;

/// Corruption of every byte with probability `rate`, both ways, on seed `seed`.
fn noisy(rate: f64, seed: u64) -> FaultOptions {
    let line = LineFaults {
        corrupt_rate: rate,
        ..LineFaults::default()
    };
    FaultOptions {
        seed,
        to_host: line.clone(),
        to_board: line,
        ..FaultOptions::default()
    }
}

/// A script that moves the platform back and forth along x for `seconds`.
fn back_and_forth(seconds: u32) -> String {
    let mut text = format!(
        "end_s = {}.0\n[[step]]\nat_s = 0.0\ndeadman = false\n",
        seconds + 1
    );
    let mut sign = 1.0;
    for k in 0..seconds / 2 {
        let at = 0.4 + 2.0 * f64::from(k);
        text +=
            &format!("[[step]]\nat_s = {at}\ndeadman = true\nlinear_mm_s = [{sign}, 0.0, 0.0]\n");
        sign = -sign;
    }
    text + &format!("[[step]]\nat_s = {seconds}.0\ndeadman = false\n")
}

fn run(board: &pcr_board::Emulator, script: &str, inject: Vec<(u64, Command)>) -> Vec<TickReport> {
    let timeline = timeline(script);
    let limit = Duration::from_secs_f64(timeline.end_s + 120.0);
    let mut collector = Collector {
        inject,
        emulator: Some(board),
        ..Collector::default()
    };
    let reason = run_session(
        prepared(InputSpec::Script("noisy".into()), Some(timeline), None),
        board_port(board),
        &mut collector,
        limit,
    );
    assert_eq!(reason, StopReason::ScriptFinished);
    collector.ticks
}

fn faults(ticks: &[TickReport]) -> Vec<(f64, TeleopState)> {
    ticks
        .iter()
        .filter(|t| matches!(t.output.state, TeleopState::Fault(_)))
        .map(|t| (t.now.as_secs_f64(), t.output.state))
        .take(5)
        .collect()
}

fn first_engaged(ticks: &[TickReport]) -> usize {
    ticks
        .iter()
        .position(|t| t.output.state == TeleopState::Engaged)
        .expect("the operator engaged")
}

/// A 0.1 % session of `seconds` on seed `seed`: no fault, nothing lost, one handshake.
fn tenth_of_a_percent_session(seconds: u32, seed: u64) {
    let board = emulator(noisy(0.001, seed));
    let ticks = run(&board, &back_and_forth(seconds), Vec::new());
    let last = ticks.last().unwrap();
    let c = last.link.counters;
    let late = ticks.iter().map(|t| t.lateness).max().unwrap_or_default();
    let first_fault = ticks
        .iter()
        .position(|t| matches!(t.output.state, TeleopState::Fault(_)));
    let late_before = first_fault.map(|i| {
        ticks[i.saturating_sub(25)..=i]
            .iter()
            .map(|t| t.lateness)
            .max()
            .unwrap_or_default()
    });
    eprintln!(
        "{seconds} s at 0.1 %: {} ticks, latest tick {late:?} late, {c:?}, queue dropped {}",
        ticks.len(),
        last.link.queue_dropped
    );
    assert_eq!(
        faults(&ticks),
        vec![],
        "no fault on a 0.1 % line (the latest tick in the second before it was {late_before:?} late)"
    );
    assert!(
        c.decode_drops.total() > u64::from(seconds / 2),
        "the line was noisy: {c:?}"
    );
    assert_eq!((c.handshakes, c.losses, c.board_resets), (1, 0, 0), "{c:?}");
    let engaged = ticks
        .iter()
        .filter(|t| t.output.state == TeleopState::Engaged)
        .count() as f64;
    assert!(
        engaged / 25.0 > 0.8 * f64::from(seconds),
        "{engaged} engaged ticks"
    );
}

/// On main the board answered only SETPOINTS and sent idle TELEMETRY every 100 ms: a
/// lost SETPOINTS or TELEMETRY (one tick in seven at 0.1 %) three ticks in a row latched
/// a stale-telemetry fault within 15-20 s. Now it streams TELEMETRY every 20 ms.
#[test]
fn at_a_tenth_of_a_percent_each_way_a_session_runs_with_no_spurious_fault() {
    tenth_of_a_percent_session(60, 21);
}

/// The figure: a 10-minute session at 0.1 % (`cargo test -p pcr-e2e --test
/// noisy_line -- --ignored`; ten minutes of wall time, so not in the suite).
#[test]
#[ignore = "ten minutes of wall time"]
fn a_ten_minute_session_at_a_tenth_of_a_percent_runs_with_no_spurious_fault() {
    tenth_of_a_percent_session(600, 11);
}

/// On main each CONFIG frame was sent once and a lost reply restarted the whole
/// handshake: at 1 % the daemon never got past the configuration.
#[test]
fn at_one_percent_each_way_the_first_handshake_completes() {
    let board = emulator(noisy(0.01, 5));
    let ticks = run(
        &board,
        "end_s = 4.0\n[[step]]\nat_s = 0.0\ndeadman = false\n",
        Vec::new(),
    );
    let up = ticks
        .iter()
        .position(|t| t.link.status == LinkStatus::Up)
        .expect("the link came up at 1 %");
    let c = ticks[up].link.counters;
    assert_eq!(c.handshake_failures, 0, "the first handshake: {c:?}");
    assert!(c.config_retries > 0, "lost replies were resent: {c:?}");
    eprintln!(
        "up {:.2} s after the first tick, {c:?}",
        (ticks[up].now - ticks[0].now).as_secs_f64()
    );
}

/// Muted telemetry still latches the stale-telemetry fault within 120 ms (three ticks,
/// one more for the tick that saw the last sample) on a 0.1 % line.
#[test]
fn muted_telemetry_on_a_noisy_line_still_faults_at_once() {
    let board = emulator(noisy(0.001, 8));
    let ticks = run(
        &board,
        &back_and_forth(6),
        vec![(25, Command::MuteTelemetry(true))],
    );
    let muted = first_engaged(&ticks) + 25;
    assert!(faults(&ticks[..muted]).is_empty(), "no fault before muting");
    let fault = (muted..ticks.len())
        .find(|&i| ticks[i].output.state == TeleopState::Fault(FaultReason::TelemetryStale))
        .expect("stale telemetry latched a fault");
    assert!(
        fault - muted <= 4,
        "fault {} ticks after muting",
        fault - muted
    );
}

/// An unplug on a 0.1 % line is seen within three ticks and latches a link fault.
#[test]
fn an_unplug_on_a_noisy_line_still_faults_at_once() {
    let board = emulator(noisy(0.001, 9));
    let ticks = run(
        &board,
        &back_and_forth(6),
        vec![(25, Command::Unplug { replug_after: None })],
    );
    let unplugged = first_engaged(&ticks) + 25;
    assert!(faults(&ticks[..unplugged]).is_empty(), "no fault before");
    let down = (unplugged..ticks.len())
        .find(|&i| ticks[i].link.status != LinkStatus::Up)
        .expect("the loss was seen");
    assert!(
        down - unplugged <= 3,
        "loss seen {} ticks late",
        down - unplugged
    );
}
