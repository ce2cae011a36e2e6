//! The daemon against the emulated board over a pseudo-terminal: the scripted demo
//! session, the strain gate at the edge of the workspace, and the faults.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::time::Duration;

use pcr_board::{Command, FaultOptions, LineFaults};
use pcr_e2e::{
    board_port, demo_session, emulator, gripper_config, prepared, probed_emulator,
    run_live_session, run_session, sent, timeline, Collector, ForwardReferee, PlantProbe,
};
use pcr_teleop::teleop::{Event, FaultReason};
use pcr_teleop::{LinkStatus, TeleopState};
use pcrd::daemon::{StopReason, TickReport};
use pcrd::sources::InputSpec;

const STRAIN_LIMIT: f64 = 0.025;
const LEG_STROKE_M: f64 = 0.005;

fn script() -> InputSpec {
    InputSpec::Script("test".into())
}

fn cable_map() -> pcr_teleop::gripper::CableMap {
    let (_, session) = pcr_config::load_session(gripper_config()).unwrap();
    session.teleop.gripper.cable_map()
}

/// Every setpoint sent passes an independent forward solve: strain within the limit
/// in every tube, every leg inside its stroke.
fn assert_every_setpoint_is_safe(ticks: &[TickReport]) {
    let mut referee = ForwardReferee::new();
    let setpoints = sent(ticks);
    assert!(!setpoints.is_empty());
    for s in &setpoints {
        assert!(
            s.legs_m.iter().all(|q| q.abs() <= LEG_STROKE_M),
            "leg outside stroke: {s:?}"
        );
        let (_, strains) = referee.solve(&s.legs_m);
        let worst = strains.iter().copied().fold(0.0, f64::max);
        assert!(worst <= STRAIN_LIMIT + 1e-6, "strain {worst} for {s:?}");
    }
}

/// Setpoints never change on a tick whose command has the deadman released.
fn assert_deadman_release_stops_at_once(ticks: &[TickReport]) {
    let mut previous = None;
    for t in ticks {
        let Some(s) = t.output.setpoints() else {
            continue;
        };
        if let Some(p) = previous.filter(|_| !t.command.enabled) {
            let p: pcr_teleop::Setpoints = p;
            assert_eq!(s.legs_m, p.legs_m, "tick {}: moved without deadman", t.tick);
            assert_eq!(s.cables_m, p.cables_m, "tick {}", t.tick);
        }
        previous = Some(s);
    }
}

fn pair_index(ticks: &[TickReport], report: &TickReport) -> usize {
    (report.tick - ticks[0].tick) as usize
}

/// The plant's own jaw angles (pcr_plant_jaw_angle_rad: the cables' differential
/// relative to their legs, over the pulley diameter, from the start) for true rod
/// positions `rods` (m along each stroke).
fn plant_jaw_angles(map: &pcr_teleop::gripper::CableMap, rods: &[f64]) -> [f64; 2] {
    std::array::from_fn(|jaw| {
        let relative = |k: usize| rods[6 + k] - rods[map.cable_legs[k]];
        let start = 0.025 - 0.005;
        let differential = (relative(2 * jaw) - start) - (relative(2 * jaw + 1) - start);
        differential / map.pulley_diameter_m[jaw]
    })
}

#[test]
fn the_demo_session_moves_the_platform_and_both_jaws_within_every_limit() {
    let probe = PlantProbe::default();
    let board = probed_emulator(FaultOptions::default(), &probe);
    let mut collector = Collector {
        probe: Some(probe),
        ..Collector::default()
    };
    let reason = run_session(
        prepared(script(), Some(demo_session()), None),
        board_port(&board),
        &mut collector,
        Duration::from_secs(60),
    );
    assert_eq!(reason, StopReason::ScriptFinished);
    let ticks = &collector.ticks;
    let rejections: Vec<_> = ticks
        .iter()
        .filter(|t| {
            t.output
                .events
                .iter()
                .any(|e| matches!(e, Event::StepRejected(_)))
        })
        .map(|t| (t.now.as_secs_f64(), t.output.events.clone()))
        .collect();
    assert!(rejections.is_empty(), "{rejections:#?}");
    for t in ticks {
        assert!(
            !matches!(t.output.state, TeleopState::Fault(_)),
            "tick {}: {:?}",
            t.tick,
            t.output.events
        );
        let rejected = t
            .output
            .events
            .iter()
            .any(|e| matches!(e, Event::StepRejected(_)));
        assert!(!rejected, "tick {}: {:?}", t.tick, t.output.events);
    }
    // Translations, rotations and the combined bend all happened.
    let home = ticks[0].output.target;
    let offset = |t: &TickReport| home.inverse() * t.output.target;
    let max_of = |f: &dyn Fn(&TickReport) -> f64| ticks.iter().map(f).fold(0.0, f64::max);
    assert!(max_of(&|t| offset(t).translation.x) > 3.0e-3);
    assert!(max_of(&|t| offset(t).translation.z) > 3.0e-3);
    assert!(max_of(&|t| offset(t).translation.y) > 2.0e-3);
    assert!(max_of(&|t| offset(t).rotation.euler_angles().0) > 12f64.to_radians());
    assert!(max_of(&|t| offset(t).rotation.euler_angles().2) > 18f64.to_radians());
    // Both jaws were worked.
    let setpoints = sent(ticks);
    let max_jaw = |j: usize| setpoints.iter().map(|s| s.jaw_rad[j]).fold(0.0, f64::max);
    assert!((max_jaw(0) - 80f64.to_radians()).abs() < 1e-9);
    assert!((max_jaw(1) - 45f64.to_radians()).abs() < 1e-9);
    assert_every_setpoint_is_safe(ticks);
    assert_deadman_release_stops_at_once(ticks);
    // The actuators followed: measured positions track the setpoints and settle on
    // them during every rest. The setpoints hold the jaws exactly (cables follow their
    // legs); the plant's true jaws stay within 1 deg while only the platform moves (the
    // issue's bound: the board holds each cable relative to its leg).
    let map = cable_map();
    let mut worst_jaw_error: f64 = 0.0;
    let mut rests = 0;
    let mut moved_m: f64 = 0.0;
    let mut jaws_moved = false;
    for pair in ticks.windows(2) {
        let (Some(s), Some(m)) = (pair[0].output.setpoints(), pair[1].link.telemetry) else {
            continue;
        };
        for (cmd, got) in s.legs_m.iter().zip(&m.legs_m) {
            assert!(
                (cmd - got).abs() < 1e-3,
                "tick {}: leg lag {}",
                pair[1].tick,
                cmd - got
            );
            moved_m = moved_m.max(got.abs());
        }
        jaws_moved |= s.jaw_rad != [0.0, 0.0];
        let held = map.jaw_angles(&s.legs_m, &s.cables_m);
        assert!((held[0] - s.jaw_rad[0]).abs() < 1e-9 && (held[1] - s.jaw_rad[1]).abs() < 1e-9);
        if !jaws_moved {
            for rods in &collector.plant[pair_index(ticks, &pair[1])] {
                let [a, b] = plant_jaw_angles(&map, rods);
                worst_jaw_error = worst_jaw_error.max(a.abs()).max(b.abs());
            }
        }
        // The last tick of each 0.4 s rest: everything has settled on its setpoint.
        let rest_ends = !pair[0].command.enabled && pair[1].command.enabled;
        if rest_ends && pair[0].tick > 20 {
            rests += 1;
            let legs = s.legs_m.iter().zip(&m.legs_m);
            assert!(
                legs.clone().all(|(c, g)| (c - g).abs() <= 0.15e-3),
                "{s:?} vs {m:?}"
            );
            let cables = s.cables_m.iter().zip(&m.cables_m);
            assert!(
                cables.clone().all(|(c, g)| (c - g).abs() <= 0.3e-3),
                "{s:?} vs {m:?}"
            );
        }
    }
    assert!(moved_m > 1e-3, "the legs moved {moved_m} m");
    assert!(rests >= 5, "{rests} rests checked");
    assert!(
        worst_jaw_error < 1f64.to_radians(),
        "jaw drifted {} deg while only the platform moved",
        worst_jaw_error.to_degrees()
    );
    // And the jaws reached their commands (jaw 1 at 80 deg, jaw 2 at 45 deg): the
    // cables' true differential over the pulley, in the daemon's convention.
    let at_peak = (0..ticks.len())
        .filter(|&i| {
            ticks[i]
                .output
                .setpoints()
                .is_some_and(|s| (s.jaw_rad[0] - 80f64.to_radians()).abs() < 1e-9)
        })
        .flat_map(|i| collector.plant[i].iter())
        .last()
        .expect("plant samples while jaw 1 is at 80 deg");
    let legs: [f64; 6] = std::array::from_fn(|i| at_peak[i] - 0.005);
    let cables: [f64; 4] = std::array::from_fn(|k| at_peak[6 + k] - 0.025);
    let realised = map.jaw_angles(&legs, &cables).map(f64::to_degrees);
    assert!((realised[0] - 80.0).abs() < 2.0, "{realised:?}");
    assert!((realised[1] - 45.0).abs() < 2.0, "{realised:?}");
}

/// Runs `script` against `board`, injecting `inject` (ticks from the first engaged one).
fn session_on(
    board: &pcr_board::Emulator,
    script_text: &str,
    inject: Vec<(u64, Command)>,
    tick_hz: Option<f64>,
) -> Vec<TickReport> {
    let mut collector = Collector {
        inject,
        emulator: Some(board),
        ..Collector::default()
    };
    let reason = run_session(
        prepared(script(), Some(timeline(script_text)), tick_hz),
        board_port(board),
        &mut collector,
        Duration::from_secs(40),
    );
    assert_eq!(reason, StopReason::ScriptFinished);
    collector.ticks
}

fn first_engaged(ticks: &[TickReport]) -> usize {
    ticks
        .iter()
        .position(|t| t.output.state == TeleopState::Engaged)
        .expect("the operator engaged")
}

const MOVE_X: &str = r#"
end_s = 6.0
[[step]]
at_s = 0.0
deadman = false
[[step]]
at_s = 0.4
deadman = true
linear_mm_s = [1.0, 0.0, 0.0]
[[step]]
at_s = 5.6
deadman = false
"#;

#[test]
fn an_approximate_ik_model_drives_the_robot_and_the_gate_still_checks_the_cosserat_strain() {
    // `[teleop] ik_model = "rigid_18"` (seed eq. 4.8): the leg lengths come from the rigid
    // model, every step is still judged by the Cosserat forward solve of the gate.
    let board = emulator(FaultOptions::default());
    let mut session = prepared(script(), Some(timeline(MOVE_X)), None);
    session.session.teleop.ik_model = pcr_teleop::settings::IkModel::Rigid18;
    let mut collector = Collector {
        emulator: Some(&board),
        ..Collector::default()
    };
    let reason = run_session(
        session,
        board_port(&board),
        &mut collector,
        Duration::from_secs(40),
    );
    assert_eq!(reason, StopReason::ScriptFinished);
    let ticks = &collector.ticks;
    assert_every_setpoint_is_safe(ticks);
    for t in ticks {
        assert!(
            !matches!(t.output.state, TeleopState::Fault(_)),
            "tick {}: {:?}",
            t.tick,
            t.output.events
        );
    }
    let home = ticks[0].output.target;
    let x = ticks
        .iter()
        .map(|t| (home.inverse() * t.output.target).translation.x)
        .fold(0.0, f64::max);
    assert!(x > 3.0e-3, "moved {x} m along x");
    // The rigid model answered: its solves carry their pose error against the Cosserat
    // solution of the legs they chose (the default model's carry none), which grows with
    // the distance from home (about 1.2 mm 4 mm out: docs/approximate-models.md).
    let errors: Vec<f64> = ticks
        .iter()
        .filter_map(|t| t.output.search.as_ref()?.full_outcome.model_error)
        .map(|e| e.position_m)
        .collect();
    assert!(!errors.is_empty(), "no step was solved by the rigid model");
    assert!(errors.iter().all(|e| (0.0..2e-3).contains(e)), "{errors:?}");
    assert!(
        errors.iter().copied().fold(0.0, f64::max) > 5.0 * errors[0],
        "{errors:?}"
    );
}

#[test]
fn driving_far_outside_the_workspace_never_sends_an_over_limit_setpoint_nor_winds_up() {
    let board = emulator(FaultOptions::default());
    let ticks = session_on(
        &board,
        r#"
end_s = 8.0
[[step]]
at_s = 0.0
deadman = false
[[step]]
at_s = 0.4
deadman = true
linear_mm_s = [3.0, 0.0, 2.0]
angular_deg_s = [0.0, 5.0, 0.0]
[[step]]
at_s = 6.4
deadman = true
linear_mm_s = [-3.0, 0.0, -2.0]
angular_deg_s = [0.0, -5.0, 0.0]
[[step]]
at_s = 7.4
deadman = false
"#,
        Vec::new(),
        None,
    );
    assert_every_setpoint_is_safe(&ticks);
    let limited = ticks.iter().flat_map(|t| &t.output.events).any(|e| {
        matches!(
            e,
            Event::StepRejected(
                pcr_teleop::gate::Rejection::StrainLimit { .. }
                    | pcr_teleop::gate::Rejection::LegStroke { .. }
            )
        )
    });
    let reasons: std::collections::BTreeSet<String> = ticks
        .iter()
        .flat_map(|t| &t.output.events)
        .filter_map(|e| match e {
            Event::StepRejected(r) => {
                Some(format!("{r:?}").split(' ').next().unwrap_or("").to_owned())
            }
            _ => None,
        })
        .collect();
    assert!(
        limited,
        "the push never reached the strain or stroke limit: {reasons:?}"
    );
    // Coming back is immediate: the first tick commanding the way back moves back.
    let x = |t: &TickReport| t.output.target.translation.z;
    let back = ticks
        .iter()
        .position(|t| {
            matches!(t.command.motion, pcr_teleop::input::Motion::Velocity(v) if v.linear.z < 0.0)
        })
        .expect("the way back was commanded");
    assert!(x(&ticks[back]) < x(&ticks[back - 1]), "target wound up");
    assert!(x(&ticks[back + 1]) < x(&ticks[back]));
}

#[test]
fn unplugging_stops_motion_and_nothing_moves_after_the_reconnect_until_re_engaged() {
    let board = emulator(FaultOptions::default());
    let ticks = session_on(
        &board,
        r#"
end_s = 9.0
[[step]]
at_s = 0.0
deadman = false
[[step]]
at_s = 0.4
deadman = true
linear_mm_s = [1.0, 0.0, 0.0]
[[step]]
at_s = 6.0
deadman = false
[[step]]
at_s = 6.4
deadman = false
clear_fault = true
[[step]]
at_s = 6.8
deadman = false
[[step]]
at_s = 7.2
deadman = true
linear_mm_s = [1.0, 0.0, 0.0]
[[step]]
at_s = 8.6
deadman = false
"#,
        vec![(
            25,
            Command::Unplug {
                replug_after: Some(Duration::from_secs(1)),
            },
        )],
        None,
    );
    let unplugged = first_engaged(&ticks) + 25;
    let down = (unplugged..ticks.len())
        .find(|&i| ticks[i].link.status != LinkStatus::Up)
        .expect("the loss was seen");
    assert!(
        down - unplugged <= 3,
        "loss seen {} ticks late",
        down - unplugged
    );
    let held = ticks[down - 1]
        .output
        .setpoints()
        .expect("setpoints before the loss");
    let back = (down..ticks.len())
        .find(|&i| ticks[i].link.status == LinkStatus::Up)
        .expect("reconnected");
    assert_eq!(
        ticks[back].output.state,
        TeleopState::Fault(FaultReason::LinkLost)
    );
    let reengaged = (back..ticks.len())
        .find(|&i| ticks[i].output.state == TeleopState::Engaged)
        .expect("re-engaged after clearing");
    // Braked from the reconnect until re-engaged (through the clear and the seed at
    // the measured position, where the board's watchdog stopped the legs short of the
    // last setpoint); the first setpoints then start from there.
    assert!(ticks[back..reengaged]
        .iter()
        .all(|t| t.output.board == Some(pcr_teleop::BoardCommand::Brake)));
    let first = ticks[reengaged].output.setpoints().unwrap();
    for (q, last) in first.legs_m.iter().zip(&held.legs_m) {
        assert!(
            (q - last).abs() < 0.5e-3,
            "first {first:?}, last sent before the loss {held:?}"
        );
    }
    // The deadman was held throughout the reconnect; re-engaging took release, clear
    // and a fresh press, and then the platform moved again.
    assert!(ticks[back].command.enabled);
    let after = ticks.last().unwrap().output.target.translation.x;
    assert!(after > ticks[reengaged].output.target.translation.x + 0.5e-3);
    let counters = ticks.last().unwrap().link.counters;
    assert!(
        counters.losses >= 1 && counters.handshakes >= 2,
        "{counters:?}"
    );
}

#[test]
fn a_board_reset_is_detected_and_handshaken_again() {
    let board = emulator(FaultOptions::default());
    let ticks = session_on(&board, MOVE_X, vec![(25, Command::Reset)], None);
    let counters = ticks.last().unwrap().link.counters;
    assert!(counters.board_resets >= 1, "{counters:?}");
    assert!(counters.handshakes >= 2, "{counters:?}");
    let reset = first_engaged(&ticks) + 25;
    let fault = (reset..ticks.len())
        .find(|&i| ticks[i].output.state == TeleopState::Fault(FaultReason::LinkLost))
        .expect("the reset latched a link fault");
    assert!(ticks[fault..]
        .iter()
        .all(|t| t.output.state != TeleopState::Engaged));
    assert_eq!(ticks.last().unwrap().link.status, LinkStatus::Up);
}

#[test]
fn corrupted_bytes_are_counted_and_dropped_and_the_session_goes_on() {
    let noisy = LineFaults {
        corrupt_rate: 0.0005,
        ..LineFaults::default()
    };
    let board = emulator(FaultOptions {
        seed: 7,
        to_host: noisy.clone(),
        to_board: noisy,
        ..FaultOptions::default()
    });
    let ticks = session_on(&board, MOVE_X, Vec::new(), None);
    let last = ticks.last().unwrap();
    assert!(
        last.link.counters.decode_drops.total() > 0,
        "{:?}",
        last.link.counters
    );
    assert!(ticks
        .iter()
        .all(|t| !matches!(t.output.state, TeleopState::Fault(_))));
    assert_every_setpoint_is_safe(&ticks);
    let moved = last.output.target.translation.x - ticks[0].output.target.translation.x;
    assert!(moved > 4e-3, "moved {moved} m");
}

#[test]
fn stale_telemetry_latches_a_fault_and_brakes() {
    let board = emulator(FaultOptions::default());
    let ticks = session_on(
        &board,
        MOVE_X,
        vec![(25, Command::MuteTelemetry(true))],
        None,
    );
    let muted = first_engaged(&ticks) + 25;
    let fault = (muted..ticks.len())
        .find(|&i| ticks[i].output.state == TeleopState::Fault(FaultReason::TelemetryStale))
        .expect("stale telemetry latched a fault");
    // 120 ms is three ticks; one more for the tick that saw the last sample.
    assert!(
        fault - muted <= 4,
        "fault {} ticks after muting",
        fault - muted
    );
    // Braked from the fault on (the link is declared lost too, later: nothing sent).
    assert!(ticks[fault..]
        .iter()
        .all(|t| matches!(t.output.board, None | Some(pcr_teleop::BoardCommand::Brake))));
}

#[test]
fn the_link_runs_at_100_hz() {
    let board = emulator(FaultOptions::default());
    let ticks = session_on(&board, MOVE_X, Vec::new(), Some(100.0));
    let up: Vec<_> = ticks
        .iter()
        .filter(|t| t.link.status == LinkStatus::Up)
        .collect();
    assert!(up.len() > 500, "{} ticks up", up.len());
    assert!(ticks
        .iter()
        .all(|t| !matches!(t.output.state, TeleopState::Fault(_))));
    let missed = ticks.iter().flat_map(|t| &t.output.events).filter(|e| {
        matches!(
            e,
            Event::StepRejected(pcr_teleop::gate::Rejection::DeadlineMissed)
        )
    });
    assert_eq!(missed.count(), 0);
    let with_telemetry = up.iter().filter(|t| t.link.telemetry.is_some()).count();
    assert!(
        with_telemetry * 10 >= up.len() * 9,
        "{with_telemetry} of {}",
        up.len()
    );
    let moved =
        ticks.last().unwrap().output.target.translation.x - ticks[0].output.target.translation.x;
    assert!((moved - 5.2e-3).abs() < 0.1e-3, "moved {moved} m");
}

#[test]
fn losing_the_pose_stream_stops_the_robot_at_once() {
    use std::io::Write;
    let board = emulator(FaultOptions::default());
    let addr = {
        let probe = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        probe.local_addr().unwrap()
    };
    // A stylus: clutch up for a while, then clutch held moving +x 1 mm/s in the device
    // frame, then the connection drops.
    let device = std::thread::spawn(move || {
        let started = std::time::Instant::now();
        let mut stream = loop {
            match std::net::TcpStream::connect(addr) {
                Ok(stream) => break stream,
                Err(_) if started.elapsed() < Duration::from_secs(10) => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => panic!("pcrd's pose port: {e}"),
            }
        };
        for k in 0..150 {
            let t_s = 0.02 * f64::from(k);
            let clutch = k >= 50;
            let x = if clutch { 1e-3 * (t_s - 1.0) } else { 0.0 };
            let line = format!(
                "{{\"t_s\":{t_s},\"position_m\":[{x},0.0,0.0],\"orientation_xyzw\":[0.0,0.0,0.0,1.0],\"clutch\":{clutch}}}\n"
            );
            stream.write_all(line.as_bytes()).unwrap();
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    let input = InputSpec::Pose(pcrd::sources::PoseAddr::Tcp(addr));
    let ticks = &run_live_session(&board, prepared(input, None, None), Duration::from_secs(6));
    device.join().unwrap();
    let engaged = first_engaged(ticks);
    let lost = (engaged..ticks.len())
        .find(|&i| {
            ticks[i]
                .inputs
                .iter()
                .any(|e| matches!(e, pcrd::sources::RawInput::Lost))
        })
        .expect("the stream loss was seen");
    assert!(ticks[lost].output.target.translation.x > ticks[engaged].output.target.translation.x);
    assert!(
        !ticks[lost].command.enabled,
        "stop on the tick the stream was lost"
    );
    assert_ne!(ticks[lost].output.state, TeleopState::Engaged);
    let held = ticks[lost].output.setpoints().unwrap();
    assert!(ticks[lost..]
        .iter()
        .all(|t| t.output.setpoints().unwrap().legs_m == held.legs_m));
}
