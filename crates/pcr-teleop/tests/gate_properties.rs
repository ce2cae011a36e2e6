//! Laws of the gate over random sessions: whatever the operator does, no setpoint
//! leaves a stroke, moves faster than an actuator can, exceeds the strain limit or
//! breaks a jaw limit, and nothing moves unless the deadman is held.

mod common;

use common::{Bench, StewartGough};
use pcr_teleop::board::{BoardCommand, LinkStatus};
use pcr_teleop::input::{JawCommand, Motion, OperatorCommand};
use pcr_teleop::motion::Twist;
use pcr_teleop::teleop::TeleopState;
use proptest::prelude::*;

fn jaw_command() -> impl Strategy<Value = JawCommand> {
    prop_oneof![
        Just(JawCommand::Hold),
        (-5.0..5.0f64).prop_map(JawCommand::Rate),
        (-3.0..3.0f64).prop_map(JawCommand::Angle),
    ]
}

fn command() -> impl Strategy<Value = (OperatorCommand, u8)> {
    let linear = prop::array::uniform3(-0.03..0.03f64);
    let angular = prop::array::uniform3(-1.5..1.5f64);
    (
        any::<bool>(),
        linear,
        angular,
        prop::array::uniform2(jaw_command()),
        1..15u8,
    )
        .prop_map(|(enabled, v, w, jaws, repeat)| {
            let twist = Twist::from_components([v[0], v[1], v[2], w[0], w[1], w[2]]);
            (
                OperatorCommand {
                    zero_forces: false,
                    toggle_stiffness: false,
                    enabled,
                    motion: Motion::Velocity(twist),
                    jaws,
                    clear_fault: false,
                    go_home: false,
                },
                repeat,
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn no_session_sends_a_setpoint_the_gate_would_refuse(
        commands in prop::collection::vec(command(), 1..25),
    ) {
        let mut bench = Bench::new(StewartGough::new());
        bench.connect();
        let limits = *bench.core.limits();
        let jaw_limits = common::gripper().jaw_limits();
        let referee = StewartGough::new();
        for (command, repeat) in commands {
            for _ in 0..repeat {
                // What the board holds: the last setpoints, or the measured positions
                // it rests at (braked) until the first engagement.
                let before = bench
                    .last
                    .map_or((bench.plant_legs_m, bench.plant_cables_m), |s| (s.legs_m, s.cables_m));
                let out = bench.tick(command);
                let Some(sent) = out.setpoints() else {
                    prop_assert_eq!(out.board, Some(BoardCommand::Brake));
                    prop_assert_eq!(out.state, TeleopState::Idle);
                    prop_assert!(bench.last.is_none(), "braked only before the first engagement");
                    continue;
                };
                prop_assert!(referee.strain(&out.target).iter().all(|e| *e <= limits.strain_limit));
                prop_assert_eq!(sent.legs_m, referee.q(&out.target));
                for i in 0..6 {
                    prop_assert!(limits.leg_range.contains(sent.legs_m[i]));
                    prop_assert!((sent.legs_m[i] - before.0[i]).abs() <= limits.leg_step_m);
                }
                for k in 0..4 {
                    prop_assert!(limits.cable_range.contains(sent.cables_m[k]));
                    prop_assert!((sent.cables_m[k] - before.1[k]).abs() <= limits.cable_step_m + 1e-15);
                }
                for j in 0..2 {
                    let [lo, hi] = jaw_limits.range_rad[j];
                    prop_assert!(sent.jaw_rad[j] >= lo && sent.jaw_rad[j] <= hi);
                }
                prop_assert!(sent.jaw_rad[0] + sent.jaw_rad[1] >= jaw_limits.min_gap_rad - 1e-12);
                if out.state != TeleopState::Engaged {
                    prop_assert_eq!((sent.legs_m, sent.cables_m), before);
                }
            }
        }
    }

    #[test]
    fn with_the_link_down_nothing_is_ever_sent(
        commands in prop::collection::vec(command(), 1..10),
    ) {
        let mut bench = Bench::new(StewartGough::new());
        bench.connect();
        bench.link = LinkStatus::Down;
        for (command, repeat) in commands {
            for _ in 0..repeat {
                prop_assert_eq!(bench.tick(command).setpoints(), None);
            }
        }
    }
}
