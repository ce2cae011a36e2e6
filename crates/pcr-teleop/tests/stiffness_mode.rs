//! The passive stiffness mode in the core (`[teleop.stiffness]`): switched on at start-up
//! or by the operator's switch, the legs follow the sensed leg forces by the loop while
//! engaged, within their offset and rate limits; releasing the deadman freezes them; a
//! stale force estimate brakes and switches the mode off; a refused gain keeps it off.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::time::Duration;

use common::{drive, Bench, StewartGough};
use nalgebra::{Isometry3, Vector3};
use pcr_teleop::board::BoardCommand;
use pcr_teleop::gate::Rejection;
use pcr_teleop::ik::{ForwardOutcome, IkOutcome, InverseKinetostatics, LEGS};
use pcr_teleop::sensing::{LoadCellSource, SensingSettings};
use pcr_teleop::stiffness::{Damping, StiffnessGain, StiffnessRefusal, StiffnessSettings};
use pcr_teleop::teleop::{Event, FaultReason, StiffnessMode, StiffnessOff, TeleopState};
use pcr_teleop::{OperatorCommand, TeleopSettings};

/// `K_p^-1` of the fake gain: 1 mm per N on each leg's own force.
const K_P_INV_M_PER_N: f64 = 1e-3;
/// `tau_d` of the fake gain, N.
const TAU_D_N: f64 = 1.0;

/// The Stewart-Gough fake with a gain designer: `q_d` its legs at the pose, a diagonal
/// `K_p^-1`, or a refusal.
struct Compliant {
    fake: StewartGough,
    refuse: bool,
}

impl InverseKinetostatics for Compliant {
    fn solve(&mut self, target: &Isometry3<f64>) -> IkOutcome {
        self.fake.solve(target)
    }
    fn forward(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        self.fake.forward(legs_m)
    }
    fn follow(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        self.fake.follow(legs_m)
    }
    fn stiffness_gain(&mut self, pose: &Isometry3<f64>) -> Result<StiffnessGain, StiffnessRefusal> {
        if self.refuse {
            return Err(StiffnessRefusal::Unstable {
                radius: 1.2,
                alpha: 1.0,
            });
        }
        Ok(StiffnessGain {
            pose: *pose,
            q_d_m: self.fake.q(pose),
            tau_d_n: [TAU_D_N; LEGS],
            k_p_inv_m_per_n: std::array::from_fn(|r| {
                std::array::from_fn(|c| if r == c { K_P_INV_M_PER_N } else { 0.0 })
            }),
            alpha: 1.0,
            loop_radius: 0.5,
        })
    }
}

/// Sensing from the board, and the mode with `max_offset_mm` and 0.5 mm/s.
fn settings(start_on: bool, max_offset_mm: f64) -> TeleopSettings {
    let mut settings = TeleopSettings::with_gripper(common::gripper());
    settings.sensing = SensingSettings {
        source: LoadCellSource::Board,
        ..SensingSettings::default()
    };
    settings.stiffness = Some(StiffnessSettings {
        compliance_scale: Some(3.0),
        compliance_matrix_si: None,
        damping: Damping::default(),
        max_offset_mm,
        max_offset_rate_mm_s: 0.5,
        start_on,
    });
    settings
}

/// A sensing bench with the mode (1 mm, 0.5 mm/s: 20 um a tick), the force sensed
/// unloaded and every leg at `tau_d`.
fn bench(start_on: bool, refuse: bool) -> Bench<Compliant> {
    bench_with(settings(start_on, 1.0), refuse)
}

/// [`bench`] with these settings.
fn bench_with(settings: TeleopSettings, refuse: bool) -> Bench<Compliant> {
    let solver = Compliant {
        fake: StewartGough::new(),
        refuse,
    };
    let mut bench = Bench::with_settings(settings, solver);
    bench.sensed_force_n = Some(Vector3::zeros());
    bench.sensed_tau_n = [TAU_D_N; LEGS];
    bench
}

fn toggle(enabled: bool) -> OperatorCommand {
    let base = match enabled {
        true => drive([0.0; 6]),
        false => OperatorCommand::stop(),
    };
    OperatorCommand {
        toggle_stiffness: true,
        ..base
    }
}

fn is_on(bench: &Bench<Compliant>) -> bool {
    matches!(bench.core.stiffness_mode(), Some(StiffnessMode::On(_)))
}

fn legs(out: &pcr_teleop::TickOutput) -> [f64; LEGS] {
    out.setpoints().expect("driven").legs_m
}

#[test]
fn the_legs_follow_the_sensed_forces_to_the_law_within_their_rate_and_offset() {
    let mut bench = bench(true, false);
    bench.connect();
    assert!(is_on(&bench), "start_on: on after the seed");
    // Leg 2 carries 0.5 N more than tau_d: the law puts it 0.5 mm short of q_d, reached
    // at 20 um a tick; the others stay.
    bench.sensed_tau_n[2] = TAU_D_N + 0.5;
    let mut trace = Vec::new();
    for _ in 0..40 {
        let out = bench.tick(drive([0.0; 6]));
        assert_eq!(out.state, TeleopState::Engaged);
        trace.push(legs(&out));
    }
    for pair in trace.windows(2) {
        assert!((pair[1][2] - pair[0][2]).abs() <= 20e-6 + 1e-12, "{pair:?}");
    }
    assert!((trace[0][2] + 20e-6).abs() < 1e-12, "{:?}", trace[0]);
    let last = trace[39];
    assert!((last[2] + 0.5e-3).abs() < 1e-12, "{last:?}");
    assert!(last
        .iter()
        .enumerate()
        .all(|(i, q)| i == 2 || q.abs() < 1e-12));
    let offsets = bench.core.stiffness_offsets_m().unwrap();
    assert!((offsets[2] + 0.5e-3).abs() < 1e-12);
    // 5 N more on leg 4 asks for 5 mm: the fake's strain limit stops the loop first (its
    // setpoints pass the same gate as a step), well inside the 1 mm offset limit.
    bench.sensed_tau_n[4] = TAU_D_N - 5.0;
    let mut refused = false;
    for _ in 0..80 {
        let out = bench.tick(drive([0.0; 6]));
        refused |= out
            .events
            .iter()
            .any(|e| matches!(e, Event::StepRejected(Rejection::StrainLimit { .. })));
        assert!(legs(&out).iter().all(|q| q.abs() <= 1e-3 + 1e-12));
    }
    assert!(refused);
    let stopped = legs(&bench.tick(drive([0.0; 6])))[4];
    assert!(stopped > 0.5e-3 && stopped < 1e-3, "{stopped}");
}

#[test]
fn a_leg_is_cut_to_its_offset_limit() {
    let mut bench = bench_with(settings(true, 0.3), false);
    bench.connect();
    assert!(is_on(&bench));
    // 5 N asks for 5 mm: cut to 0.3 mm, said by the steps.
    bench.sensed_tau_n[4] = TAU_D_N - 5.0;
    let mut clamped = false;
    for _ in 0..40 {
        let out = bench.tick(drive([0.0; 6]));
        clamped |= out
            .events
            .iter()
            .any(|e| matches!(e, Event::StiffnessStep { clamped: true, .. }));
        assert!(legs(&out).iter().all(|q| q.abs() <= 0.3e-3 + 1e-12));
    }
    assert!(clamped);
    let out = bench.tick(drive([0.0; 6]));
    assert!((legs(&out)[4] - 0.3e-3).abs() < 1e-12, "{:?}", out.events);
}

#[test]
fn releasing_the_deadman_freezes_the_legs_and_a_press_resumes_the_loop() {
    let mut bench = bench(true, false);
    bench.connect();
    bench.sensed_tau_n[0] = TAU_D_N + 0.3;
    for _ in 0..5 {
        bench.tick(drive([0.0; 6]));
    }
    let held = bench.tick(OperatorCommand::stop());
    assert_eq!(held.state, TeleopState::Idle);
    let frozen = legs(&held);
    bench.sensed_tau_n[0] = TAU_D_N + 0.9;
    for _ in 0..10 {
        let out = bench.tick(OperatorCommand::stop());
        assert_eq!(legs(&out), frozen, "held where they were");
    }
    assert!(is_on(&bench), "the mode waits");
    let resumed = bench.tick(drive([0.0; 6]));
    assert!(legs(&resumed)[0] < frozen[0]);
}

#[test]
fn a_stale_force_brakes_and_switches_the_mode_off_until_the_operator_switches_it() {
    let mut bench = bench(true, false);
    bench.connect();
    bench.tick(drive([0.0; 6]));
    bench.sensed_age = Duration::from_secs(1);
    let out = bench.tick(drive([0.0; 6]));
    assert_eq!(out.state, TeleopState::Fault(FaultReason::ForceUnsensed));
    assert_eq!(out.board, Some(BoardCommand::Brake));
    assert!(out
        .events
        .contains(&Event::StiffnessOff(StiffnessOff::Fault)));
    assert_eq!(bench.core.stiffness_mode(), Some(StiffnessMode::Off));
    // Cleared and re-engaged, the mode stays off: the operator's motion moves the robot.
    bench.sensed_age = Duration::ZERO;
    for _ in 0..3 {
        bench.tick(common::clear());
    }
    bench.tick(OperatorCommand::stop());
    assert_eq!(bench.core.stiffness_mode(), Some(StiffnessMode::Off));
    let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Engaged);
    assert!(out
        .events
        .iter()
        .any(|e| matches!(e, Event::StepAccepted { .. })));
    // A press switches it on again (its gain at the accepted pose), another off.
    bench.tick(toggle(true));
    assert!(is_on(&bench));
    bench.tick(drive([0.0; 6]));
    let out = bench.tick(toggle(true));
    assert!(out
        .events
        .contains(&Event::StiffnessOff(StiffnessOff::Operator)));
    assert_eq!(bench.core.stiffness_mode(), Some(StiffnessMode::Off));
}

#[test]
fn a_refused_gain_keeps_the_mode_off_with_its_reason() {
    let mut bench = bench(false, true);
    bench.connect();
    assert_eq!(bench.core.stiffness_mode(), Some(StiffnessMode::Off));
    let out = bench.tick(toggle(false));
    assert!(
        out.events.iter().any(|e| matches!(
            e,
            Event::StiffnessRefused(StiffnessRefusal::Unstable { radius, .. }) if *radius == 1.2
        )),
        "{:?}",
        out.events
    );
    assert_eq!(bench.core.stiffness_mode(), Some(StiffnessMode::Off));
    // Without [teleop.stiffness] a press is refused as not configured.
    let mut plain = Bench::new(StewartGough::new());
    plain.connect();
    let out = plain.tick(toggle(false));
    assert!(out
        .events
        .contains(&Event::StiffnessRefused(StiffnessRefusal::NotConfigured)));
    assert_eq!(plain.core.stiffness_mode(), None);
}
