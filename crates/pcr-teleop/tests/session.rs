//! Whole sessions of the core against the Stewart-Gough fake and a perfect plant.

mod common;

use approx::assert_relative_eq;
use common::{
    clear, drive, gripper, home, jaws, Bench, EdgeAtOneMillimetre, NeverConverges, StewartGough,
    TICK,
};
use nalgebra::{Isometry3, Vector3};
use pcr_teleop::board::LinkStatus;
use pcr_teleop::gate::Rejection;
use pcr_teleop::input::{JawCommand, Motion, OperatorCommand};
use pcr_teleop::search::{Answer, Job};
use pcr_teleop::teleop::{Actuator, Event, FaultReason, TeleopState, TickInput, TickOutput};
use pcr_teleop::{BoardCommand, Setpoints, TeleopSettings};
use std::time::Duration;

#[test]
fn connecting_goes_through_handshake_to_idle_and_engaging_needs_a_deadman_press() {
    let mut bench = Bench::new(StewartGough::new());
    assert_eq!(bench.tick(drive([0.0; 6])).state, TeleopState::Disconnected);
    bench.link = LinkStatus::Handshaking;
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Handshaking);
    assert_eq!(
        out.setpoints(),
        None,
        "nothing is sent before the handshake"
    );
    bench.link = LinkStatus::Up;
    bench.session = 1;
    // The deadman was already held when the link came up: that is not a press. The
    // board rests braked where it was measured.
    let out = common::assert_only_a_fresh_press_engages(&mut bench);
    assert!(out.events.contains(&Event::StateChanged {
        from: TeleopState::Idle,
        to: TeleopState::Engaged
    }));
}

#[test]
fn a_held_twist_moves_the_target_and_the_legs_follow_the_solver() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    for _ in 0..25 {
        bench.tick(drive([0.002, 0.0, 0.001, 0.0, 0.0, 0.0]));
    }
    let target = bench.core.target();
    // One second at 2 mm/s along x and 1 mm/s along z.
    assert_relative_eq!(
        target.translation.vector,
        Vector3::new(0.002, 0.0, 0.043),
        epsilon = 1e-12
    );
    let sent = bench.last.unwrap();
    assert_eq!(sent.legs_m, StewartGough::new().q(&target));
    let last = bench.tick(OperatorCommand::stop());
    assert_eq!(last.search, None, "no search without motion");
    let moved = bench.tick(drive([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(
        moved.search, None,
        "re-engaging with zero twist solves nothing"
    );
    let moved = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    let search = moved.search.unwrap();
    assert_eq!(
        search.accepted.map(|a| a.outcome.q_m),
        moved.setpoints().map(|s| s.legs_m)
    );
    assert_eq!(
        sent.seq, 27,
        "one setpoint per tick since the first engagement (the two of connect)"
    );
    assert_eq!(bench.last.unwrap().seq, 30);
}

#[test]
fn releasing_the_deadman_holds_on_the_next_tick() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    for _ in 0..5 {
        bench.tick(drive([0.0, 0.002, 0.0, 0.0, 0.0, 0.1]));
    }
    let moving = bench.last.unwrap();
    let out = bench.tick(OperatorCommand::stop());
    assert_eq!(out.state, TeleopState::Idle);
    let held = out.setpoints().unwrap();
    assert_eq!(
        (held.legs_m, held.cables_m),
        (moving.legs_m, moving.cables_m)
    );
}

/// Pushes hard in `direction` for `ticks`, checking every setpoint on the way.
#[allow(clippy::unwrap_used)] // a test helper: a missing setpoint fails the test
fn push_and_check(bench: &mut Bench<StewartGough>, direction: [f64; 6], ticks: usize) {
    let limits = *bench.core.limits();
    let referee = StewartGough::new();
    for _ in 0..ticks {
        let before = bench.last.unwrap();
        let out = bench.tick(drive(direction));
        let sent = out.setpoints().unwrap();
        let strain = referee.strain(&out.target);
        assert!(
            strain.iter().all(|e| *e <= limits.strain_limit),
            "strain {strain:?}"
        );
        assert_eq!(
            sent.legs_m,
            referee.q(&out.target),
            "setpoints belong to the accepted target"
        );
        for i in 0..6 {
            assert!(limits.leg_range.contains(sent.legs_m[i]));
            assert!((sent.legs_m[i] - before.legs_m[i]).abs() <= limits.leg_step_m);
        }
        for k in 0..4 {
            assert!(limits.cable_range.contains(sent.cables_m[k]));
            assert!((sent.cables_m[k] - before.cables_m[k]).abs() <= limits.cable_step_m);
        }
    }
}

#[test]
fn driving_far_outside_never_sends_an_overlimit_setpoint_and_coming_back_is_immediate() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    // 10 mm/s along x for 4 s would be 40 mm; the fake's strain limit is near 6 mm.
    push_and_check(&mut bench, [0.010, 0.0, 0.0, 0.0, 0.0, 0.0], 100);
    let at_limit = bench.core.target().translation.x;
    assert!(
        at_limit > 0.0055 && at_limit <= 0.006,
        "stopped near the limit, at {at_limit}"
    );
    let out = bench.tick(drive([-0.002, 0.0, 0.0, 0.0, 0.0, 0.0]));
    let back = out.target.translation.x;
    assert_relative_eq!(back, at_limit - 0.002 * 0.04, epsilon = 1e-12);
    assert!(out
        .events
        .iter()
        .any(|e| matches!(e, Event::StepAccepted { fraction, .. } if *fraction == 1.0)));
}

#[test]
fn the_stroke_limit_holds_along_z() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    // Up at 4 mm/s (legs 0.16 mm per tick, inside the 0.2 mm step): stroke ends at 5 mm.
    push_and_check(&mut bench, [0.0, 0.0, 0.004, 0.0, 0.0, 0.0], 60);
    let legs = bench.last.unwrap().legs_m;
    assert!(
        legs.iter().all(|q| *q > 0.0049 && *q <= 0.005),
        "at the stroke end: {legs:?}"
    );
    let z_top = bench.core.target().translation.z;
    push_and_check(&mut bench, [0.0, 0.0, 0.004, 0.0, 0.0, 0.0], 5);
    assert!(
        bench.core.target().translation.z - z_top < 1e-4,
        "no further than the stroke allows"
    );
}

#[test]
fn pushing_diagonally_into_the_strain_limit_slides_along_it() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    push_and_check(&mut bench, [0.010, 0.0, 0.0, 0.0, 0.0, 0.0], 100);
    let at_limit = bench.core.target().translation;
    // Push on into the limit and up: z carries on, x stays at the limit.
    push_and_check(&mut bench, [0.010, 0.0, 0.002, 0.0, 0.0, 0.0], 10);
    let slid = bench.core.target().translation;
    assert_relative_eq!(slid.z, at_limit.z + 10.0 * 0.002 * 0.04, epsilon = 1e-9);
    assert!(slid.x <= at_limit.x + 1e-4);
}

#[test]
fn rejections_carry_their_reason() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let events: Vec<Event> = (0..100)
        .flat_map(|_| bench.tick(drive([0.010, 0.0, 0.0, 0.0, 0.0, 0.0])).events)
        .collect();
    assert!(events
        .iter()
        .any(|e| matches!(e, Event::StepRejected(Rejection::StrainLimit { .. }))));
    assert!(events.contains(&Event::TargetClamped) || bench.core.target().translation.x < 0.012);
}

#[test]
fn stale_telemetry_latches_a_fault_and_a_clear_waits_the_telemetry_timeout_for_it() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    bench.telemetry_on = false;
    let mut states = vec![];
    for _ in 0..4 {
        states.push(bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])).state);
    }
    // Telemetry last arrived at tick 0: the setpoints of ticks 0, 1 and 2 go
    // unanswered, and the third (120 ms worth at 25 Hz) makes tick 3 stale.
    assert_eq!(states[..2], [TeleopState::Engaged, TeleopState::Engaged]);
    assert_eq!(
        states[2..],
        [TeleopState::Fault(FaultReason::TelemetryStale); 2]
    );
    let held = bench.last.unwrap();
    // A press while the telemetry stays away: refused once the 120 ms wait is over.
    let waits: Vec<_> = (0..4)
        .map(|k| {
            bench.tick(if k == 0 {
                clear()
            } else {
                OperatorCommand::stop()
            })
        })
        .collect();
    assert!(
        !waits[0].acknowledge_board_faults,
        "no board fault to acknowledge"
    );
    for out in &waits[..3] {
        assert!(out.events.is_empty(), "{:?}", out.events);
        assert_eq!(out.board, Some(BoardCommand::Brake), "a fault brakes");
    }
    assert!(waits[3]
        .events
        .contains(&Event::ClearRefused(FaultReason::TelemetryStale)));
    // Another single press: the telemetry is back within the wait, and the fault
    // clears without a second press.
    bench.tick(clear());
    bench.telemetry_on = true;
    let out = bench.tick(OperatorCommand::stop());
    assert_cleared_holding_then_engages(&mut bench, &out, FaultReason::TelemetryStale, &held);
}

#[test]
fn a_late_tick_is_not_held_against_a_board_that_answered_everything() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let mut tick_at = |now: Duration, answered_at: Option<Duration>| {
        let mut input = drive_x_with_fresh_telemetry(now);
        input.telemetry = answered_at
            .zip(input.telemetry)
            .map(|(at, t)| pcr_teleop::Telemetry {
                received_at: at,
                ..t
            });
        bench.core.step(now, &input, &mut bench.solver).state
    };
    let t0 = bench.now + TICK;
    assert_eq!(
        tick_at(t0, Some(t0 - Duration::from_millis(28))),
        TeleopState::Engaged
    );
    // The daemon stalls for 300 ms: its next tick is late. The board answered the
    // setpoints it was sent 12 ms after they went out, so it owes nothing, however
    // old that answer is by now.
    let late = t0 + Duration::from_millis(300);
    let answer = Some(t0 + Duration::from_millis(12));
    assert_eq!(tick_at(late, answer), TeleopState::Engaged);
    // A board that stops answering is still caught on the third frame it leaves
    // unanswered (120 ms worth at 25 Hz).
    let states: Vec<_> = (1..=3).map(|k| tick_at(late + TICK * k, None)).collect();
    assert_eq!(states[..2], [TeleopState::Engaged; 2]);
    assert_eq!(states[2], TeleopState::Fault(FaultReason::TelemetryStale));
}

/// `out` cleared the fault `reason`, seeded again at `held` (where the plant stopped)
/// and rests braked there; nothing moved, and the operator can engage again.
#[allow(clippy::expect_used)] // a test helper: missing setpoints fail the test
fn assert_cleared_holding_then_engages(
    bench: &mut Bench<StewartGough>,
    out: &TickOutput,
    reason: FaultReason,
    held: &Setpoints,
) {
    assert!(out.events.contains(&Event::FaultCleared(reason)));
    assert!(out.events.contains(&Event::Seeded));
    assert_eq!(out.state, TeleopState::Idle);
    assert_eq!(out.board, Some(BoardCommand::Brake));
    let engaged = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(engaged.state, TeleopState::Engaged);
    let first = engaged.setpoints().expect("engaged: setpoints");
    for (q, h) in first.legs_m.iter().zip(&held.legs_m) {
        assert!(
            (q - h).abs() <= 0.2e-3,
            "one tick of travel from {held:?}: {first:?}"
        );
    }
}

#[test]
fn link_loss_faults_and_after_reconnect_nothing_moves_until_cleared_and_re_engaged() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    bench.link = LinkStatus::Down;
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Disconnected);
    assert!(out
        .events
        .contains(&Event::FaultLatched(FaultReason::LinkLost)));
    assert_eq!(out.setpoints(), None);
    let target = bench.core.target();
    bench.link = LinkStatus::Handshaking;
    bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    bench.link = LinkStatus::Up;
    for _ in 0..3 {
        let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(out.state, TeleopState::Fault(FaultReason::LinkLost));
        assert_eq!(out.target, target);
    }
    bench.tick(clear());
    assert_eq!(bench.tick(OperatorCommand::stop()).state, TeleopState::Idle);
    assert_eq!(
        bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])).state,
        TeleopState::Engaged
    );
    assert!(bench.core.target().translation.x > target.translation.x);
}

#[test]
fn a_board_reset_mid_session_is_a_link_loss() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    bench.link = LinkStatus::Handshaking;
    let out = bench.tick(OperatorCommand::stop());
    assert!(out
        .events
        .contains(&Event::FaultLatched(FaultReason::LinkLost)));
    assert_eq!(out.state, TeleopState::Handshaking);
}

#[test]
fn a_firmware_fault_brakes_and_clears_with_one_press_once_the_board_confirms() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let held = bench.last.unwrap();
    bench.fault_flags = 0b100;
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(
        out.state,
        TeleopState::Fault(FaultReason::FirmwareFault { flags: 4 })
    );
    assert_eq!(
        out.board,
        Some(BoardCommand::Brake),
        "the fault brakes at once"
    );
    assert_eq!(
        bench.tick(OperatorCommand::stop()).board,
        Some(BoardCommand::Brake)
    );
    // One press: the core's own cause is gone (the board answers and has braked), the
    // board still reports its fault: FAULT_ACK goes out now and the core waits.
    let out = bench.tick(clear());
    assert_eq!(
        out.state,
        TeleopState::Fault(FaultReason::FirmwareFault { flags: 4 })
    );
    assert_eq!(
        out.events,
        vec![Event::BoardFaultsAcknowledged { flags: 4 }]
    );
    assert!(
        out.acknowledge_board_faults,
        "the board is acknowledged at once"
    );
    assert_eq!(out.board, Some(BoardCommand::Brake));
    // The board's next telemetry has the flags cleared: the fault clears, and the
    // robot still holds until the operator engages again.
    bench.fault_flags = 0;
    let out = bench.tick(OperatorCommand::stop());
    assert!(!out.acknowledge_board_faults, "acknowledged once");
    assert_cleared_holding_then_engages(
        &mut bench,
        &out,
        FaultReason::FirmwareFault { flags: 4 },
        &held,
    );
}

#[test]
fn a_firmware_fault_still_flagged_after_the_wait_is_refused_and_stays_latched() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    bench.fault_flags = 0b1;
    bench.tick(OperatorCommand::stop());
    let refused = Event::ClearRefused(FaultReason::FirmwareFault { flags: 1 });
    let events: Vec<Event> = (0..5)
        .flat_map(|k| {
            bench
                .tick(if k == 0 {
                    clear()
                } else {
                    OperatorCommand::stop()
                })
                .events
        })
        .collect();
    assert_eq!(
        events,
        vec![Event::BoardFaultsAcknowledged { flags: 1 }, refused]
    );
    // Flags that clear after the refusal do not clear the fault by themselves.
    bench.fault_flags = 0;
    for _ in 0..3 {
        assert_eq!(
            bench.tick(OperatorCommand::stop()).state,
            TeleopState::Fault(FaultReason::FirmwareFault { flags: 1 })
        );
    }
}

#[test]
fn holding_the_deadman_cancels_a_pending_clear() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    bench.fault_flags = 0b10;
    bench.tick(OperatorCommand::stop());
    bench.tick(clear());
    bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    bench.fault_flags = 0;
    for _ in 0..3 {
        let out = bench.tick(OperatorCommand::stop());
        assert_eq!(
            out.state,
            TeleopState::Fault(FaultReason::FirmwareFault { flags: 2 })
        );
    }
}

#[test]
fn an_actuator_that_does_not_follow_is_a_tracking_fault_after_three_samples() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    bench.leg0_offset_m = 0.0011;
    // The plant lags leg 0 from the next setpoints on: strikes on ticks 1, 2 and 3.
    let outs: Vec<TickOutput> = (0..4)
        .map(|_| bench.tick(OperatorCommand::stop()))
        .collect();
    assert_eq!(outs[2].state, TeleopState::Idle);
    assert_eq!(outs[3].board, Some(BoardCommand::Brake), "the fault brakes");
    match outs[3].state {
        TeleopState::Fault(FaultReason::TrackingError {
            actuator: Actuator::Leg(0),
            error_m,
        }) => {
            assert_relative_eq!(error_m, 0.0011, epsilon = 1e-15);
        }
        other => panic!("expected a tracking fault, got {other:?}"),
    }
}

/// Pushing against the edge of what the solver reaches holds there like any other
/// limit: the last pose still solves, so it is no solver failure and no fault.
#[test]
fn pushing_past_the_solvers_reach_holds_at_the_edge_without_a_fault() {
    let mut bench = Bench::new(EdgeAtOneMillimetre(StewartGough::new()));
    bench.connect();
    bench.tick(OperatorCommand::stop());
    // 2 mm/s along x for 4 s: the edge is reached after half a second.
    for _ in 0..100 {
        let out = bench.tick(drive([0.002, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(out.state, TeleopState::Engaged);
    }
    let x = bench.core.target().translation.x;
    assert!(x <= 0.001 && x > 0.0009, "held at the edge: {x}");
    // Back off: it moves at once.
    let out = bench.tick(drive([-0.002, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(out.target.translation.x < x);
}

#[test]
fn repeated_ik_failure_faults_and_nothing_moves_meanwhile() {
    let mut bench = Bench::new(NeverConverges);
    bench.connect();
    let mut outs = vec![];
    for _ in 0..5 {
        outs.push(bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])));
    }
    assert!(outs[..4]
        .iter()
        .all(|o| o.state == TeleopState::Engaged && o.setpoints().unwrap().legs_m == [0.0; 6]));
    assert_eq!(outs[4].board, Some(BoardCommand::Brake));
    assert!(outs[0]
        .events
        .contains(&Event::StepRejected(Rejection::NotConverged(
            pcr_teleop::IkStatus::NotConverged
        ))));
    assert_eq!(
        outs[4].state,
        TeleopState::Fault(FaultReason::IkFailures { consecutive: 5 })
    );
    assert_eq!(bench.core.target(), home());
}

/// A +x drive at 1 mm/s over an up link (the session of the first `Bench::connect`)
/// with telemetry (all lengths zero) received at `now`, for tests that call
/// `plan`/`complete` by hand instead of `Bench::tick`.
fn drive_x_with_fresh_telemetry(now: Duration) -> TickInput {
    TickInput {
        sensed: None,
        command: drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]),
        link: LinkStatus::Up,
        link_session: 1,
        telemetry: Some(pcr_teleop::Telemetry {
            leg_forces_n: None,
            received_at: now,
            legs_m: [0.0; 6],
            cables_m: [0.0; 4],
            fault_flags: 0,
            driving: true,
        }),
    }
}

#[test]
fn a_missed_deadline_holds_and_counts_as_a_failure() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let mut now = bench.now;
    let mut fault = None;
    for k in 0..5 {
        now += TICK;
        let plan = bench.core.plan(now, &drive_x_with_fresh_telemetry(now));
        assert!(plan.job.is_some());
        let out = bench.core.complete(plan.pending, None);
        assert!(out
            .events
            .contains(&Event::StepRejected(Rejection::DeadlineMissed)));
        match k {
            4 => assert_eq!(out.board, Some(BoardCommand::Brake)),
            _ => assert_eq!(out.setpoints().unwrap().legs_m, [0.0; 6]),
        }
        fault = Some(out.state);
    }
    assert_eq!(
        fault,
        Some(TeleopState::Fault(FaultReason::IkFailures {
            consecutive: 5
        }))
    );
}

#[test]
fn a_result_for_another_job_is_not_used() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let now = bench.now + TICK;
    let plan = bench.core.plan(now, &drive_x_with_fresh_telemetry(now));
    let Some(Job::Step(mut job)) = plan.job else {
        panic!("an engaged drive plans a step");
    };
    job.id += 1;
    let stale = Answer::Step(pcr_teleop::search::search_step(&mut bench.solver, &job));
    let out = bench.core.complete(plan.pending, Some(stale));
    assert!(out
        .events
        .contains(&Event::StepRejected(Rejection::DeadlineMissed)));
    assert_eq!(out.target, home());
}

#[test]
fn jaws_turn_by_opposite_cable_motion_and_hold_while_the_platform_moves() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    // Open jaw 1 to 30 deg and jaw 2 to 20 deg at the 90 deg/s limit: 3.6 deg per tick.
    let target = [30f64.to_radians(), 20f64.to_radians()];
    for _ in 0..10 {
        bench.tick(jaws([
            JawCommand::Angle(target[0]),
            JawCommand::Angle(target[1]),
        ]));
    }
    let opened = bench.last.unwrap();
    assert_relative_eq!(opened.jaw_rad[0], target[0], epsilon = 1e-12);
    let wrap = 0.002 * target[0];
    assert_relative_eq!(opened.cables_m[0], wrap, epsilon = 1e-12);
    assert_relative_eq!(opened.cables_m[1], -wrap, epsilon = 1e-12);
    assert_eq!(opened.legs_m, [0.0; 6]);
    let map = common::gripper().cable_map();
    for _ in 0..30 {
        let out = bench.tick(drive([0.001, -0.001, 0.0005, 0.05, 0.0, 0.2]));
        let s = out.setpoints().unwrap();
        let seen = map.jaw_angles(&s.legs_m, &s.cables_m);
        assert_relative_eq!(seen[0], target[0], epsilon = 1e-12);
        assert_relative_eq!(seen[1], target[1], epsilon = 1e-12);
        for k in 0..4 {
            let leg = map.cable_legs[k];
            assert_relative_eq!(
                s.cables_m[k] - s.legs_m[leg],
                opened.cables_m[k] - opened.legs_m[leg],
                epsilon = 1e-12
            );
        }
    }
    assert!(
        bench.last.unwrap().legs_m.iter().any(|q| q.abs() > 1e-4),
        "the platform did move"
    );
}

#[test]
fn jaws_stop_at_the_minimum_gap() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let events: Vec<Event> = (0..60)
        .flat_map(|_| {
            bench
                .tick(jaws([JawCommand::Rate(-1.0), JawCommand::Rate(-1.0)]))
                .events
        })
        .collect();
    let j = bench.core.jaw_angles();
    assert!(j[0] + j[1] >= -1e-12);
    assert!(events.iter().any(|e| matches!(e, Event::JawLimited { .. })));
}

#[test]
fn a_pose_device_engages_without_a_jump_and_moves_scaled() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let device = |x: f64| OperatorCommand {
        zero_forces: false,
        toggle_stiffness: false,
        enabled: true,
        motion: Motion::DevicePose(Isometry3::translation(0.3 + x, 0.1, 0.2)),
        jaws: [JawCommand::Hold; 2],
        clear_fault: false,
        go_home: false,
    };
    let out = bench.tick(device(0.0));
    assert_eq!(out.state, TeleopState::Engaged);
    assert_eq!(out.target, home(), "engaging never jumps");
    for i in 1..=10 {
        bench.tick(device(0.0004 * f64::from(i)));
    }
    // 4 mm of stylus at the default 0.25 scale.
    assert_relative_eq!(bench.core.target().translation.x, 0.001, epsilon = 1e-12);
    // Re-clutching somewhere else continues from where the robot is.
    bench.tick(OperatorCommand::stop());
    let out = bench.tick(device(-0.05));
    assert_relative_eq!(out.target.translation.x, 0.001, epsilon = 1e-12);
}

#[test]
fn decisions_serialize_to_json_for_the_record() {
    let rejected = Event::StepRejected(Rejection::StrainLimit {
        tube: 4,
        strain: 0.03,
    });
    assert_eq!(
        serde_json::to_string(&rejected).unwrap(),
        r#"{"step_rejected":{"strain_limit":{"tube":4,"strain":0.03}}}"#
    );
    let state = TeleopState::Fault(FaultReason::TrackingError {
        actuator: Actuator::Cable(2),
        error_m: 0.003,
    });
    assert_eq!(
        serde_json::to_string(&state).unwrap(),
        r#"{"fault":{"tracking_error":{"actuator":{"cable":2},"error_m":0.003}}}"#
    );
    assert_eq!(
        serde_json::to_string(&TeleopState::Engaged).unwrap(),
        r#""engaged""#
    );
}

#[test]
fn a_non_finite_device_pose_moves_nothing() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let device = device_at_x;
    bench.tick(device(0.0));
    let out = bench.tick(device(f64::NAN));
    assert_eq!((out.target, out.search), (home(), None));
}

#[test]
fn a_device_faster_than_the_legs_is_followed_without_wind_up() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let device = device_at_x;
    bench.tick(device(0.0));
    // 8 mm of stylus a tick is 2 mm of target a tick: far faster than the legs.
    for i in 1..=10 {
        bench.tick(device(0.008 * f64::from(i)));
    }
    let reached = bench.core.target().translation.x;
    assert!(
        reached > 0.0 && reached < 0.02,
        "the robot moved, slower than the device: {reached}"
    );
    // The device stops: so does the robot, at once (no backlog to catch up on).
    for _ in 0..10 {
        let out = bench.tick(device(0.08));
        assert_eq!(out.search, None, "a still device asks for no step");
        assert_relative_eq!(out.target.translation.x, reached, epsilon = 1e-15);
    }
    // Backing off moves the robot back at once, by the device's motion scaled.
    let out = bench.tick(device(0.0796));
    assert_relative_eq!(out.target.translation.x, reached - 0.0001, epsilon = 1e-12);
}

/// A clutched pose-stream device at `x` (m) on the x axis, orientation fixed.
fn device_at_x(x: f64) -> OperatorCommand {
    OperatorCommand {
        zero_forces: false,
        toggle_stiffness: false,
        enabled: true,
        motion: Motion::DevicePose(Isometry3::translation(x, 0.0, 0.0)),
        jaws: [JawCommand::Hold; 2],
        clear_fault: false,
        go_home: false,
    }
}

/// A playlist's move towards `x` (m) on the x axis at `speed` (m/s).
fn toward_x(x: f64, speed_m_s: f64) -> OperatorCommand {
    OperatorCommand {
        zero_forces: false,
        toggle_stiffness: false,
        enabled: true,
        motion: Motion::Toward {
            pose: home() * Isometry3::translation(x, 0.0, 0.0),
            linear_m_s: speed_m_s,
            angular_rad_s: 0.1,
        },
        jaws: [JawCommand::Hold; 2],
        clear_fault: false,
        go_home: false,
    }
}

#[test]
fn a_move_toward_a_pose_goes_at_most_the_jog_speed_and_stops_there() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let settings = TeleopSettings::with_gripper(gripper());
    let jog_m_s = settings.jog_speed_mm_s * 1e-3;
    let dt = 1.0 / settings.tick_hz;
    // Asked for 100 times the jog speed: the core caps it.
    let out = bench.tick(toward_x(0.001, 100.0 * jog_m_s));
    let moved = out.target.translation.x - home().translation.x;
    assert_relative_eq!(moved, jog_m_s * dt, epsilon = 1e-12);
    // Asked for half the jog speed: half as far a tick.
    let out = bench.tick(toward_x(0.001, 0.5 * jog_m_s));
    let step = out.target.translation.x - home().translation.x - moved;
    assert_relative_eq!(step, 0.5 * jog_m_s * dt, epsilon = 1e-12);
    for _ in 0..100 {
        bench.tick(toward_x(0.001, jog_m_s));
    }
    let there = bench.core.target().translation.x - home().translation.x;
    assert_relative_eq!(there, 0.001, epsilon = 1e-12);
    let out = bench.tick(toward_x(0.001, jog_m_s));
    assert_eq!(out.search, None, "at the pose, nothing more to solve");
}

#[test]
fn a_move_toward_a_pose_at_a_speed_that_is_not_a_number_moves_nothing() {
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    for speed in [f64::NAN, f64::INFINITY, -1.0] {
        let out = bench.tick(toward_x(0.001, speed));
        assert_eq!((out.target, out.search), (home(), None), "speed {speed}");
    }
    // A pose that is not a number moves nothing either.
    let out = bench.tick(toward_x(f64::NAN, 1e-3));
    assert_eq!((out.target, out.search), (home(), None));
}
