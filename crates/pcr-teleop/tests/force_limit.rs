//! The force limit of `[teleop.sensing]`: a sensed force over it latches a fault; after
//! the clear, while it is still over, motion goes only with the force; moving without a
//! sensed force latches another fault; a session without a source ignores forces.

mod common;

use common::{clear, drive, gripper, Bench, StewartGough};
use nalgebra::Vector3;
use pcr_teleop::input::{JawCommand, OperatorCommand};
use pcr_teleop::sensing::{LoadCellSource, SensingSettings};
use pcr_teleop::teleop::{Event, FaultReason, TeleopState, RELIEF_GROWTH_N};
use pcr_teleop::{BoardCommand, TeleopSettings};

const LIMIT_N: f64 = 2.0;

/// A connected, armed bench whose load cells are read from the board, a force of `f`
/// along +x sensed.
fn sensing_bench(force_x_n: f64) -> Bench<StewartGough> {
    let mut settings = TeleopSettings::with_gripper(gripper());
    settings.sensing = SensingSettings {
        source: LoadCellSource::Board,
        force_limit_n: LIMIT_N,
        ..SensingSettings::default()
    };
    let mut bench = Bench::with_settings(settings, StewartGough::new());
    bench.sensed_force_n = Some(Vector3::new(force_x_n, 0.0, 0.0));
    bench.connect();
    bench
}

/// The target's x after `ticks` ticks of driving at `vx` m/s.
fn drive_x(bench: &mut Bench<StewartGough>, vx: f64, ticks: usize) -> f64 {
    for _ in 0..ticks {
        bench.tick(drive([vx, 0.0, 0.0, 0.0, 0.0, 0.0]));
    }
    bench.core.target().translation.x
}

#[test]
fn a_force_over_the_limit_brakes_and_latches_a_fault_naming_it() {
    let mut bench = sensing_bench(1.0);
    let x0 = bench.core.target().translation.x;
    assert!(
        drive_x(&mut bench, 1e-3, 5) > x0,
        "under the limit the robot moves"
    );
    bench.sensed_force_n = Some(Vector3::new(2.5, 0.0, 0.0));
    let out = bench.tick(drive([1e-3, 0.0, 0.0, 0.0, 0.0, 0.0]));
    let fault = FaultReason::ForceLimit {
        force_n: 2.5,
        limit_n: LIMIT_N,
    };
    assert_eq!(out.state, TeleopState::Fault(fault));
    assert!(out.events.contains(&Event::FaultLatched(fault)));
    assert_eq!(out.board, Some(BoardCommand::Brake));
    assert!(fault
        .to_string()
        .contains("2.50 N exceeded the 2.00 N force limit"));
    // A load growing while the robot only holds is reported too.
    let mut resting = sensing_bench(0.5);
    resting.sensed_force_n = Some(Vector3::new(0.0, 0.0, -3.0));
    let out = resting.tick(OperatorCommand::stop());
    assert!(matches!(
        out.state,
        TeleopState::Fault(FaultReason::ForceLimit { .. })
    ));
}

#[test]
fn after_the_clear_motion_goes_only_with_the_force_until_it_is_below_the_limit() {
    let mut bench = sensing_bench(2.5);
    assert!(matches!(
        bench.tick(OperatorCommand::stop()).state,
        TeleopState::Fault(FaultReason::ForceLimit { .. })
    ));
    // The clear is accepted with the force still over the limit.
    for _ in 0..3 {
        bench.tick(clear());
    }
    bench.tick(OperatorCommand::stop());
    assert_eq!(bench.core.state(), TeleopState::Idle);
    let x0 = bench.core.target().translation.x;
    // Against the force (-x): nothing of it is taken; along y: free.
    bench.tick(drive([-1e-3, 1e-3, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(bench.core.state(), TeleopState::Engaged, "no new latch");
    for _ in 0..5 {
        bench.tick(drive([-1e-3, 1e-3, 0.0, 0.0, 0.0, 0.0]));
    }
    let target = bench.core.target().translation;
    assert!(
        (target.x - x0).abs() < 1e-9,
        "nothing against the force: {}",
        target.x - x0
    );
    assert!(target.y > 1e-4, "sideways is free: {}", target.y);
    // With the force (+x): moves.
    assert!(drive_x(&mut bench, 1e-3, 5) > x0 + 1e-4);
    // Relieved below the limit, every direction is free again; over it again, a latch.
    bench.sensed_force_n = Some(Vector3::new(1.5, 0.0, 0.0));
    let x1 = bench.core.target().translation.x;
    assert!(drive_x(&mut bench, -1e-3, 5) < x1 - 1e-4);
    bench.sensed_force_n = Some(Vector3::new(2.5, 0.0, 0.0));
    let out = bench.tick(drive([-1e-3, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(matches!(
        out.state,
        TeleopState::Fault(FaultReason::ForceLimit { .. })
    ));
}

#[test]
fn moving_without_a_sensed_force_latches_and_holding_without_one_does_not() {
    let mut bench = sensing_bench(0.5);
    bench.sensed_force_n = None;
    let out = bench.tick(OperatorCommand::stop());
    assert_eq!(out.state, TeleopState::Idle, "holding needs no estimate");
    let out = bench.tick(drive([1e-3, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Fault(FaultReason::ForceUnsensed));
    assert_eq!(out.board, Some(BoardCommand::Brake));
    // A non-finite estimate is none.
    let mut bench = sensing_bench(0.5);
    bench.sensed_force_n = Some(Vector3::new(f64::NAN, 0.0, 0.0));
    let out = bench.tick(drive([1e-3, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Fault(FaultReason::ForceUnsensed));
}

#[test]
fn without_a_load_cell_source_sensed_forces_are_ignored() {
    let mut bench = Bench::new(StewartGough::new());
    bench.sensed_force_n = Some(Vector3::new(100.0, 0.0, 0.0));
    bench.connect();
    let x0 = bench.core.target().translation.x;
    assert!(drive_x(&mut bench, 1e-3, 5) > x0);
    assert_eq!(bench.core.state(), TeleopState::Engaged);
}

/// A bench whose force-limit fault (2.5 N along +x) was just cleared: relieving.
fn relieving_bench() -> Bench<StewartGough> {
    let mut bench = sensing_bench(2.5);
    bench.tick(OperatorCommand::stop());
    for _ in 0..3 {
        bench.tick(clear());
    }
    bench.tick(OperatorCommand::stop());
    assert!(bench.core.relieving());
    bench
}

#[test]
fn while_relieving_a_growing_force_latches_again_and_nothing_turns_or_grips() {
    // Rotating would swing the jaws against the pull: the orientation is held.
    let mut bench = relieving_bench();
    let before = bench.core.target();
    for _ in 0..5 {
        bench.tick(drive([1e-3, 0.0, 0.0, 0.0, 0.0, 0.2]));
    }
    let after = bench.core.target();
    assert!(
        after.translation.x > before.translation.x,
        "with the force: moves"
    );
    assert!(after.rotation.angle_to(&before.rotation) < 1e-12, "no turn");
    // A jaw may open (let go), never close.
    let jaws = bench.core.jaw_angles();
    for _ in 0..5 {
        bench.tick(common::jaws([
            JawCommand::Rate(-0.5),
            JawCommand::Rate(0.5),
        ]));
    }
    let now = bench.core.jaw_angles();
    assert_eq!(now[0], jaws[0], "closing refused");
    assert!(now[1] > jaws[1], "opening allowed");
    // The pull growing while relieved (sideways drag in contact): latched again.
    bench.sensed_force_n = Some(Vector3::new(2.5 + RELIEF_GROWTH_N * 0.5, 0.0, 0.0));
    assert_eq!(
        bench.tick(drive([0.0; 6])).state,
        TeleopState::Engaged,
        "within the margin"
    );
    bench.sensed_force_n = Some(Vector3::new(2.5 + RELIEF_GROWTH_N * 1.5, 0.0, 0.0));
    let out = bench.tick(drive([0.0; 6]));
    assert!(matches!(
        out.state,
        TeleopState::Fault(FaultReason::ForceLimit { .. })
    ));
    assert!(!bench.core.relieving(), "a new fault, a new clear");
}

#[test]
fn an_old_estimate_is_no_estimate() {
    let mut bench = sensing_bench(0.5);
    // The daemon hands the core an estimate of telemetry 200 ms old (the age allows 120).
    bench.sensed_age = std::time::Duration::from_millis(200);
    let out = bench.tick(drive([1e-3, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert_eq!(out.state, TeleopState::Fault(FaultReason::ForceUnsensed));
}
