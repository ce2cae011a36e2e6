//! Nothing moves unless the operator is engaged: a session starts braked and then holds
//! the measured state, a fault brakes, a new link session is a fault, the board's
//! faults are acknowledged only once the core's own cause is gone, and the explicit
//! move home runs only while it is held.

mod common;

use approx::assert_relative_eq;
use common::{clear, drive, home, Bench, NeverConverges, StewartGough};
use nalgebra::{Isometry3, Vector3};
use pcr_teleop::board::LinkStatus;
use pcr_teleop::gate::Rejection;
use pcr_teleop::ik::{ForwardOutcome, IkOutcome, InverseKinetostatics, LEGS};
use pcr_teleop::input::{JawCommand, OperatorCommand};
use pcr_teleop::teleop::{Event, FaultReason, TeleopState};
use pcr_teleop::BoardCommand;

/// A pose away from home: 1 mm along x, 0.5 mm up, 3 deg about y.
fn away() -> Isometry3<f64> {
    home()
        * Isometry3::new(
            Vector3::new(0.001, 0.0, 0.0005),
            Vector3::new(0.0, 3f64.to_radians(), 0.0),
        )
}

/// A bench whose plant stands at `away()` with jaw 1 at 0.2 rad, jaw 2 at -0.1 rad and
/// 30 um of slack on both ends of jaw 1's cable.
fn bench_away() -> Bench<StewartGough> {
    let mut bench = Bench::new(StewartGough::new());
    bench.plant_legs_m = bench.solver.q(&away());
    let map = common::gripper().cable_map();
    bench.plant_cables_m = map.cables(&bench.plant_legs_m, &[0.2, -0.1]);
    bench.plant_cables_m[0] += 3e-5;
    bench.plant_cables_m[1] += 3e-5;
    bench
}

fn press_home() -> OperatorCommand {
    OperatorCommand {
        go_home: true,
        ..drive([0.0; 6])
    }
}

#[test]
fn a_session_starts_braked_and_then_holds_exactly_what_was_measured() {
    let mut bench = bench_away();
    bench.link = LinkStatus::Handshaking;
    bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    // Up, but no telemetry yet: BRAKE, never SETPOINTS, whatever the operator holds.
    bench.link = LinkStatus::Up;
    bench.session = 1;
    bench.telemetry_on = false;
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Starting);
    assert_eq!(out.board, Some(BoardCommand::Brake));
    // The first telemetry seeds the commanded state: the target is the measured
    // legs' pose; the board rests braked there.
    bench.telemetry_on = true;
    let measured = (bench.plant_legs_m, bench.plant_cables_m);
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(out.events.contains(&Event::Seeded), "{:?}", out.events);
    assert_eq!(out.state, TeleopState::Idle, "the held deadman is no press");
    assert_eq!(out.board, Some(BoardCommand::Brake));
    assert_relative_eq!(bench.core.target(), away(), epsilon = 1e-9);
    for _ in 0..3 {
        let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(out.state, TeleopState::Idle);
        assert_eq!(out.board, Some(BoardCommand::Brake));
    }
    // A release, then a press without motion: the first setpoints are exactly what was
    // measured (legs, cables with their slack, jaw angles).
    bench.tick(OperatorCommand::stop());
    let out = bench.tick(drive([0.0; 6]));
    assert_eq!(out.state, TeleopState::Engaged);
    let hold = out.setpoints().expect("engaged: setpoints");
    assert_eq!(hold.legs_m, measured.0);
    for (sent, was) in hold.cables_m.iter().zip(&measured.1) {
        assert_relative_eq!(*sent, *was, epsilon = 1e-15);
    }
    assert_relative_eq!(hold.jaw_rad[0], 0.2, epsilon = 1e-12);
    assert_relative_eq!(hold.jaw_rad[1], -0.1, epsilon = 1e-12);
    // Moving on from there, without a jump; released, it holds with the loop.
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Engaged);
    let moved = bench.core.target().translation.vector - away().translation.vector;
    assert!(moved.norm() < 1e-4, "no jump: {moved:?}");
    let out = bench.tick(OperatorCommand::stop());
    assert_eq!(out.state, TeleopState::Idle);
    assert!(out.setpoints().is_some(), "after an engagement idle holds");
}

#[test]
fn a_start_outside_a_stroke_is_refused_in_words_and_stays_braked() {
    let mut bench = Bench::new(StewartGough::new());
    // 6 mm up: every leg beyond its +5 mm stroke.
    let high = Isometry3::translation(0.0, 0.0, 0.006) * home();
    bench.plant_legs_m = bench.solver.q(&high);
    bench.link = LinkStatus::Up;
    bench.session = 1;
    let mut said = vec![];
    for k in 0..6 {
        let command = if k % 2 == 0 {
            OperatorCommand::stop()
        } else {
            drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])
        };
        let out = bench.tick(command);
        assert_eq!(out.state, TeleopState::Starting);
        assert_eq!(out.board, Some(BoardCommand::Brake));
        said.extend(out.events.iter().filter_map(|e| match e {
            Event::StartRefused(r) => Some(r.to_string()),
            _ => None,
        }));
    }
    assert!(bench.sent.iter().all(|c| *c == BoardCommand::Brake));
    // Said once, not every tick, in millimetres with the leg counted from 1.
    let q_mm = bench.plant_legs_m[0] * 1e3;
    assert!(q_mm > 5.0);
    assert_eq!(
        said,
        [format!(
            "leg 1 at +{q_mm:.2} mm from home, outside its stroke"
        )]
    );
}

/// A leg parked on its stroke end by the gate reads a hair beyond it (the board's loop
/// stops anywhere within its deadband): the start seeds it onto the end instead of
/// refusing every tick (the soak's lock-out with a leg at +5.004 mm); a leg further out
/// is still refused.
#[test]
fn a_leg_measured_a_hair_beyond_its_stroke_seeds_onto_it_and_further_out_is_refused() {
    let start_at = |beyond_m: f64| {
        let mut bench = Bench::new(StewartGough::new());
        // Lifted 4.9 mm (every leg near its +5 mm end), leg 6 then just beyond it.
        let lifted = Isometry3::translation(0.0, 0.0, 0.0049) * home();
        bench.plant_legs_m = bench.solver.q(&lifted);
        bench.plant_legs_m[5] = 0.005 + beyond_m;
        bench.link = LinkStatus::Up;
        bench.session = 1;
        let out = bench.tick(OperatorCommand::stop());
        (bench, out)
    };
    // The soak's 4 um; the tolerance is the largest deadband a board may have, 100 um.
    let (mut bench, out) = start_at(4e-6);
    assert!(out.events.contains(&Event::Seeded), "{:?}", out.events);
    assert_eq!(
        out.board,
        Some(BoardCommand::Brake),
        "resting: braked where it is"
    );
    // Engaged and still, the leg is held on its stroke end, not beyond it.
    bench.tick(OperatorCommand::stop());
    let out = bench.tick(drive([0.0; 6]));
    let setpoints = out
        .setpoints()
        .expect("engaged, the board holds the setpoints");
    assert_eq!(setpoints.legs_m[5], 0.005);

    let (_, out) = start_at(300e-6);
    assert_eq!(out.state, TeleopState::Starting);
    assert!(out
        .events
        .iter()
        .any(|e| matches!(e, Event::StartRefused(Rejection::LegStroke { leg: 5, .. }))));
}

#[test]
fn a_start_that_does_not_converge_is_refused() {
    let mut bench = Bench::new(NeverConverges);
    bench.plant_legs_m[0] = 0.001;
    bench.link = LinkStatus::Up;
    bench.session = 1;
    let out = bench.tick(OperatorCommand::stop());
    assert!(out
        .events
        .iter()
        .any(|e| matches!(e, Event::StartRefused(Rejection::NotConverged(_)))));
    assert_eq!(out.board, Some(BoardCommand::Brake));
}

#[test]
fn a_new_link_session_while_up_is_a_link_loss_however_short() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    // The board reset and the link handshook again between two ticks: still up.
    bench.session += 1;
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(out
        .events
        .contains(&Event::FaultLatched(FaultReason::LinkLost)));
    assert_eq!(out.state, TeleopState::Fault(FaultReason::LinkLost));
    assert_eq!(out.board, Some(BoardCommand::Brake));
}

#[test]
fn a_fault_brakes_until_cleared_and_the_clear_seeds_again_from_the_measured_state() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    for _ in 0..5 {
        bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    }
    bench.telemetry_on = false;
    let sent_before = bench.sent.len();
    for _ in 0..4 {
        bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    }
    // Stale on the third unanswered tick: from then on BRAKE only.
    assert_eq!(
        &bench.sent[sent_before + 2..],
        &[BoardCommand::Brake, BoardCommand::Brake]
    );
    // While braked the plant was pushed 0.3 mm on leg 2 (by hand, say): the clear
    // seeds from there instead of driving it back.
    bench.plant_legs_m[2] += 3e-4;
    let pushed = bench.plant_legs_m;
    bench.telemetry_on = true;
    bench.tick(OperatorCommand::stop());
    let out = bench.tick(clear());
    assert!(out
        .events
        .contains(&Event::FaultCleared(FaultReason::TelemetryStale)));
    assert!(out.events.contains(&Event::Seeded));
    assert_eq!(out.board, Some(BoardCommand::Brake));
    let out = bench.tick(drive([0.0; 6]));
    assert_eq!(out.setpoints().map(|s| s.legs_m), Some(pushed));
}

#[test]
fn the_board_is_acknowledged_only_once_it_has_braked() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    bench.fault_flags = 0b10;
    bench.tick(OperatorCommand::stop());
    // A board that has not braked yet (its telemetry says it drives): no FAULT_ACK.
    bench.driving = true;
    let out = bench.tick(clear());
    assert!(!out.acknowledge_board_faults);
    assert!(out.events.is_empty(), "{:?}", out.events);
    // It has braked now: the same request acknowledges it.
    let out = bench.tick(OperatorCommand::stop());
    assert!(out.acknowledge_board_faults);
    assert_eq!(
        out.events,
        vec![Event::BoardFaultsAcknowledged { flags: 2 }]
    );
}

#[test]
fn the_move_home_runs_at_the_jog_speed_only_while_held_with_the_deadman() {
    let mut bench = bench_away();
    bench.connect();
    let start = (bench.core.target().translation.vector - home().translation.vector).norm();
    // The go-home control without the deadman moves nothing.
    let idle = OperatorCommand {
        enabled: false,
        ..press_home()
    };
    for _ in 0..5 {
        assert_eq!(bench.tick(idle).state, TeleopState::Idle);
    }
    assert_relative_eq!(bench.core.target(), away(), epsilon = 1e-9);
    // Held: 1 mm/s at 25 Hz is 40 um a tick (the rotation, 3 deg at 5 deg/s, is not
    // the slower of the two here).
    for _ in 0..10 {
        assert_eq!(bench.tick(press_home()).state, TeleopState::Engaged);
    }
    let left = (bench.core.target().translation.vector - home().translation.vector).norm();
    assert_relative_eq!(start - left, 10.0 * 4e-5, epsilon = 1e-9);
    // Let go of the control (deadman still held, no twist): it stops.
    bench.tick(drive([0.0; 6]));
    let stopped = bench.core.target();
    bench.tick(drive([0.0; 6]));
    assert_eq!(bench.core.target(), stopped);
    // Held long enough it arrives and stays.
    for _ in 0..40 {
        bench.tick(press_home());
    }
    assert_relative_eq!(bench.core.target(), home(), epsilon = 1e-12);
}

/// Jaws parked on their minimum gap read a hair inside it: the start seeds them onto
/// the gap instead of refusing every tick (the soak's start-up lock-out). Jaws further
/// inside (a stalled leg's cable dragged them there, in the session-7 soak) seed where
/// they stand, and from there the gap may only grow: closing is cut, opening is followed.
#[test]
fn jaws_measured_inside_their_gap_seed_where_they_stand_and_may_only_open() {
    let map = common::gripper().cable_map();
    let limits = common::gripper().jaw_limits();
    let hair = 0.3 * pcr_teleop::gripper::JAW_MEASUREMENT_TOLERANCE_RAD;
    let closed = limits.min_gap_rad / 2.0 - hair;
    let mut bench = Bench::new(StewartGough::new());
    bench.plant_cables_m = map.cables(&bench.plant_legs_m, &[closed, closed]);
    bench.link = LinkStatus::Up;
    bench.session = 1;
    let out = bench.tick(OperatorCommand::stop());
    assert!(out.events.contains(&Event::Seeded), "{:?}", out.events);
    let jaws = bench.core.jaw_angles();
    assert!(limits.violation(&jaws).is_none(), "{jaws:?}");

    let mut far = Bench::new(StewartGough::new());
    let squeezed = limits.min_gap_rad / 2.0 - 10.0 * hair;
    far.plant_cables_m = map.cables(&far.plant_legs_m, &[squeezed, squeezed]);
    far.link = LinkStatus::Up;
    far.session = 1;
    let out = far.tick(OperatorCommand::stop());
    assert!(out.events.contains(&Event::Seeded), "{:?}", out.events);
    let seeded = far.core.jaw_angles();
    assert_relative_eq!(seeded[0], squeezed, epsilon = 1e-9);
    assert_relative_eq!(seeded[1], squeezed, epsilon = 1e-9);
    let gap = |b: &Bench<StewartGough>| b.core.jaw_angles().iter().sum::<f64>();
    let start = gap(&far);
    let close = [JawCommand::Rate(-1.0), JawCommand::Rate(-1.0)];
    for _ in 0..10 {
        far.tick(common::jaws(close));
        assert!(
            gap(&far) >= start - 1e-12,
            "closed further: {:?}",
            far.core.jaw_angles()
        );
    }
    let open = [JawCommand::Rate(1.0), JawCommand::Rate(1.0)];
    for _ in 0..10 {
        far.tick(common::jaws(open));
    }
    assert!(
        gap(&far) > start + 0.1,
        "opened: {:?}",
        far.core.jaw_angles()
    );
}

/// A robot measured over the strain limit (a jammed leg left it there in the session-7
/// soak: every start was refused for the rest of the hour) seeds where it stands; from
/// there a step passes only if it lowers the worst strain: it is driven back, never
/// further out, and nothing over the strain it stood at is ever sent.
#[test]
fn a_robot_measured_over_the_strain_limit_seeds_and_may_only_be_driven_back() {
    let over = home() * Isometry3::translation(0.0063, 0.0, 0.0);
    let mut bench = Bench::new(StewartGough::new());
    let start_strain = bench
        .solver
        .strain(&over)
        .iter()
        .copied()
        .fold(0.0, f64::max);
    assert!(start_strain > 0.025, "over the 2.5 % limit: {start_strain}");
    bench.plant_legs_m = bench.solver.q(&over);
    let map = common::gripper().cable_map();
    bench.plant_cables_m = map.cables(&bench.plant_legs_m, &[0.0, 0.0]);
    bench.link = LinkStatus::Up;
    bench.session = 1;
    let out = bench.tick(OperatorCommand::stop());
    assert!(out.events.contains(&Event::Seeded), "{:?}", out.events);
    bench.tick(OperatorCommand::stop());
    let x = |b: &Bench<StewartGough>| (home().inverse() * b.core.target()).translation.x;
    let seeded_x = x(&bench);
    let mut sent_strain = 0.0_f64;
    for _ in 0..10 {
        let out = bench.tick(drive([0.002, 0.0, 0.0, 0.0, 0.0, 0.0]));
        if let Some(s) = out.setpoints() {
            let pose = bench
                .solver
                .pose_of(&s.legs_m)
                .expect("the sent legs solve");
            let worst = bench
                .solver
                .strain(&pose)
                .iter()
                .copied()
                .fold(0.0, f64::max);
            sent_strain = sent_strain.max(worst);
        }
    }
    assert!(
        x(&bench) <= seeded_x + 1e-9,
        "driven further out: {}",
        x(&bench)
    );
    assert!(
        sent_strain <= start_strain + 1e-9,
        "{sent_strain} > {start_strain}"
    );
    bench.tick(OperatorCommand::stop());
    for _ in 0..10 {
        bench.tick(drive([-0.002, 0.0, 0.0, 0.0, 0.0, 0.0]));
    }
    assert!(
        x(&bench) < seeded_x - 1e-4,
        "not driven back: {}",
        x(&bench)
    );
}

/// A jaw measured beyond its range (a jammed leg dragged its cable in the session-7 soak:
/// every start was refused for the rest of the hour) seeds where it stands and may only
/// come back, without a jump.
#[test]
fn a_jaw_measured_beyond_its_range_seeds_where_it_stands_and_may_only_come_back() {
    let map = common::gripper().cable_map();
    let limits = common::gripper().jaw_limits();
    let beyond = limits.range_rad[0][1] + 0.2;
    let mut bench = Bench::new(StewartGough::new());
    bench.plant_cables_m = map.cables(&bench.plant_legs_m, &[beyond, 0.0]);
    bench.link = LinkStatus::Up;
    bench.session = 1;
    let out = bench.tick(OperatorCommand::stop());
    assert!(out.events.contains(&Event::Seeded), "{:?}", out.events);
    assert_relative_eq!(bench.core.jaw_angles()[0], beyond, epsilon = 1e-9);
    bench.tick(OperatorCommand::stop());
    for _ in 0..5 {
        bench.tick(common::jaws([JawCommand::Rate(1.0), JawCommand::Hold]));
        assert!(bench.core.jaw_angles()[0] <= beyond + 1e-12, "further out");
    }
    for _ in 0..5 {
        bench.tick(common::jaws([JawCommand::Rate(-1.0), JawCommand::Hold]));
    }
    let back = bench.core.jaw_angles()[0];
    assert!(
        back < beyond - 0.1 && back > limits.range_rad[0][1] - 0.2,
        "{back}"
    );
}

/// [`NeverConverges`] (no seed but at home succeeds), counting its forward solves.
#[derive(Default)]
struct CountingSeeds {
    forwards: usize,
}

impl InverseKinetostatics for CountingSeeds {
    fn solve(&mut self, target: &Isometry3<f64>) -> IkOutcome {
        NeverConverges.solve(target)
    }

    fn follow(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        self.forward(legs_m)
    }

    fn forward(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        self.forwards += 1;
        NeverConverges.forward(legs_m)
    }
}

/// A start the solver refuses is not solved again every tick (the hour's soak: a jammed
/// leg left the robot where no seed converged, each tick ran the failing cold homotopy and
/// the tick fell to 3 Hz): only once the actuators have moved beyond the pots' noise, or
/// when the operator clears a fault, is it tried again.
#[test]
fn a_refused_start_is_tried_again_only_after_a_move_or_a_clear() {
    let mut bench = Bench::new(CountingSeeds::default());
    bench.plant_legs_m = [0.001; LEGS];
    bench.link = LinkStatus::Up;
    bench.session = 1;
    let out = bench.tick(OperatorCommand::stop());
    assert!(
        out.events
            .iter()
            .any(|e| matches!(e, Event::StartRefused(Rejection::NotConverged(_)))),
        "{:?}",
        out.events
    );
    assert_eq!(bench.solver.forwards, 1);
    for _ in 0..50 {
        bench.tick(OperatorCommand::stop());
    }
    bench.plant_legs_m[2] += 50e-6; // the averaged pots' noise
    bench.tick(OperatorCommand::stop());
    assert_eq!(bench.solver.forwards, 1, "not solved again in place");
    bench.plant_legs_m[2] += 100e-6;
    bench.tick(OperatorCommand::stop());
    assert_eq!(bench.solver.forwards, 2, "tried again after a move");
    bench.tick(OperatorCommand::stop());
    assert_eq!(bench.solver.forwards, 2);
    // The board reset (a new session while up): a fault; the clear tries again at once.
    bench.session = 2;
    let out = bench.tick(OperatorCommand::stop());
    assert_eq!(out.state, TeleopState::Fault(FaultReason::LinkLost));
    bench.tick(OperatorCommand::stop());
    let before = bench.solver.forwards;
    let mut cleared = false;
    for _ in 0..5 {
        let out = bench.tick(clear());
        cleared |= out
            .events
            .contains(&Event::FaultCleared(FaultReason::LinkLost));
    }
    assert!(cleared);
    assert_eq!(bench.solver.forwards, before + 1, "one try after the clear");
    assert!(
        !bench
            .sent
            .iter()
            .any(|c| matches!(c, BoardCommand::Drive(_))),
        "nothing moved"
    );
}
