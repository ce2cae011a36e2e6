//! The daemon against the real firmware (the Mega 2560 ELF of `make -C firmware`) in
//! simavr: a second daemon holds the robot where the first one left it with nobody
//! engaged, and a board reset mid-motion is latched as a link loss after which
//! nothing is driven. Measured on the board's own telemetry (the simulated plant runs
//! inside the simavr host). Without the ELF or the host the tests skip with a notice,
//! except under CI=true, where they fail.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::PathBuf;
use std::time::Duration;

use pcr_board::{SimavrBoard, SimavrError, SimavrOptions};
use pcr_e2e::{gripper_config, prepared, run_session, safety_script, timeline, Collector};
use pcr_teleop::teleop::{Event, FaultReason};
use pcr_teleop::{BoardCommand, TeleopState};
use pcrd::app::BoardPort;
use pcrd::daemon::{StopReason, TickReport};
use pcrd::sources::InputSpec;

/// How far a measured position may wander on an actuator that does not move, m: the
/// averaged pot reading of a cable (about 50 um per ADC count) swings by up to about
/// +-40 um, a leg's by a few um. A daemon driving the robot home would move it mm.
const MEASURED_AT_REST_M: f64 = 100e-6;

/// One simulated AVR at a time: each takes a good part of a core.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn start(name: &str) -> Option<SimavrBoard> {
    let firmware = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../firmware");
    let (_, session) = pcr_config::load_session(gripper_config()).unwrap();
    let plant = pcr_board::emulate::plant_for(&session.teleop.gripper).unwrap();
    let link = std::env::temp_dir().join(format!("pcr-e2e-simavr-{name}-{}", std::process::id()));
    match SimavrBoard::start(&SimavrOptions::in_firmware_dir(
        &firmware,
        plant,
        Some(link),
    )) {
        Ok(board) => Some(board),
        Err(e @ SimavrError::Missing { .. }) if std::env::var("CI").as_deref() != Ok("true") => {
            eprintln!("SKIPPED (not in CI): {e}");
            None
        }
        Err(e) => panic!("cannot run the firmware in simavr: {e}"),
    }
}

fn run(board: &SimavrBoard, script: &str) -> Vec<TickReport> {
    let mut collector = Collector::default();
    let input = InputSpec::Script("simavr".into());
    let port = BoardPort::Port(Some(board.link_path().display().to_string()));
    let reason = run_session(
        prepared(input, Some(timeline(script)), None),
        port,
        &mut collector,
        Duration::from_secs(30),
    );
    assert_eq!(reason, StopReason::ScriptFinished);
    collector.ticks
}

fn measured(ticks: &[TickReport]) -> Vec<[f64; 10]> {
    ticks
        .iter()
        .filter_map(|t| t.link.telemetry)
        .map(|m| {
            let mut all = [0.0; 10];
            all[..6].copy_from_slice(&m.legs_m);
            all[6..].copy_from_slice(&m.cables_m);
            all
        })
        .collect()
}

#[test]
fn simavr_a_second_daemon_holds_the_robot_where_the_first_left_it() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(board) = start("restart") else {
        return;
    };
    let first = measured(&run(&board, &safety_script("climb.toml")));
    let left = *first.last().unwrap();
    assert!(left[0] - first[0][0] > 1.5e-3, "the first session climbed");
    let second = run(&board, &safety_script("hands-off.toml"));
    let seeded = second
        .iter()
        .position(|t| t.output.events.contains(&Event::Seeded))
        .expect("the second daemon seeded");
    assert!(second[..seeded]
        .iter()
        .all(|t| matches!(t.output.board, None | Some(BoardCommand::Brake))));
    // Measured from the second daemon's first sample: the first one's last hold may
    // still have been settling when it stopped.
    let second_measured = measured(&second);
    let found = second_measured[0];
    assert!((found[0] - left[0]).abs() < 0.2e-3, "the robot stayed up");
    let strayed = second_measured
        .iter()
        .flat_map(|m| m.iter().zip(&found).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    assert!(
        strayed <= MEASURED_AT_REST_M,
        "measured {:.1} um away with nobody engaged",
        strayed * 1e6
    );
    board.stop().unwrap();
}

#[test]
fn simavr_a_reset_mid_motion_is_a_link_loss_and_nothing_is_driven_after_it() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(board) = start("reset") else {
        return;
    };
    let mut collector = Collector::default();
    let input = InputSpec::Script("simavr".into());
    let port = BoardPort::Port(Some(board.link_path().display().to_string()));
    struct ResetWhenEngaged<'a>(&'a SimavrBoard, u32);
    impl pcrd::daemon::TickObserver for ResetWhenEngaged<'_> {
        fn observe(&mut self, report: &TickReport) {
            if report.output.state == TeleopState::Engaged {
                self.1 += 1;
                if self.1 == 20 {
                    self.0.reset().unwrap();
                }
            }
        }
    }
    let mut resetter = ResetWhenEngaged(&board, 0);
    let reason = pcr_e2e::run_observed(
        prepared(input, Some(timeline(&safety_script("climb.toml"))), None),
        port,
        &mut [&mut collector, &mut resetter],
        Duration::from_secs(30),
    );
    assert_eq!(reason, StopReason::ScriptFinished);
    let ticks = collector.ticks;
    let lost = ticks
        .iter()
        .position(|t| {
            t.output
                .events
                .contains(&Event::FaultLatched(FaultReason::LinkLost))
        })
        .expect("the reset latched a link loss");
    assert!(ticks[lost + 1..]
        .iter()
        .all(|t| t.output.setpoints().is_none()));
    board.stop().unwrap();
}
