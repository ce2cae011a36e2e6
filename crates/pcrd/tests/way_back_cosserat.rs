//! Finding 23 of the hour's soak replayed on the teleop core with the daemon's Cosserat
//! solver: the robot held at the last commanded legs (2.39 % strain), a board fault,
//! and the legs found where a jam left them, past a fold where the model has no
//! equilibrium. The start is refused; the operator's deadman drives the way back along
//! the line to the last commanded legs; the model finds the robot again on the way and
//! the daemon can be driven again.

#![allow(clippy::unwrap_used)] // test setup: the shipped session must load

use std::time::Duration;

use pcr_teleop::board::LinkStatus;
use pcr_teleop::gate::Rejection;
use pcr_teleop::input::{JawCommand, Motion, OperatorCommand};
use pcr_teleop::motion::Twist;
use pcr_teleop::teleop::{Event, TeleopState, TickInput};
use pcr_teleop::{Teleop, TickOutput};
use pcrd::ik::ModelIk;

mod common;
use common::Plant;

const LEGS: usize = 6;
const TICK: Duration = Duration::from_millis(40);

/// The legs last commanded before the jam and those measured after it, mm (docs/soak.md,
/// finding 23).
const COMMANDED_MM: [f64; LEGS] = [-1.076, -2.184, 3.891, -1.251, -2.202, -0.917];
const MEASURED_MM: [f64; LEGS] = [-0.078, -2.207, 3.518, -1.295, -2.226, -0.950];

/// The core and the Cosserat solver on a plant that reaches every setpoint at once.
struct Rig {
    core: Teleop,
    solver: ModelIk,
    now: Duration,
    session: u64,
    plant: Plant,
}

impl Rig {
    /// The shipped bench session, the plant standing at `legs_m` with the jaws at home.
    fn standing_at(legs_m: [f64; LEGS]) -> Self {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
        let (config, session) = pcr_config::load_session(path).unwrap();
        let (solver, home) = ModelIk::at_home(config.robot.params).unwrap();
        let map = session.teleop.gripper.cable_map();
        Self {
            plant: Plant {
                cables_m: map.cables(&legs_m, &map.jaw_home_rad),
                legs_m,
                driving: false,
            },
            core: Teleop::new(session.teleop, home).unwrap(),
            solver,
            now: Duration::from_secs(1),
            session: 1,
        }
    }

    fn tick(&mut self, command: OperatorCommand) -> TickOutput {
        self.now += TICK;
        let input = TickInput {
            sensed: None,
            command,
            link: LinkStatus::Up,
            link_session: self.session,
            telemetry: Some(self.plant.telemetry(self.now)),
        };
        let out = self.core.step(self.now, &input, &mut self.solver);
        self.plant.obey(out.board);
        out
    }
}

fn deadman(twist: [f64; 6]) -> OperatorCommand {
    OperatorCommand {
        zero_forces: false,
        toggle_stiffness: false,
        enabled: true,
        motion: Motion::Velocity(Twist::from_components(twist)),
        jaws: [JawCommand::Hold; 2],
        clear_fault: false,
        go_home: false,
    }
}

fn clear() -> OperatorCommand {
    OperatorCommand {
        clear_fault: true,
        ..OperatorCommand::stop()
    }
}

fn has(out: &TickOutput, wanted: impl Fn(&Event) -> bool) -> bool {
    out.events.iter().any(wanted)
}

#[test]
fn the_soaks_jammed_robot_is_brought_back_by_the_way_back_and_driven_again() {
    let commanded = COMMANDED_MM.map(|q| q * 1e-3);
    let measured = MEASURED_MM.map(|q| q * 1e-3);
    let mut rig = Rig::standing_at(commanded);
    let out = rig.tick(OperatorCommand::stop());
    assert!(has(&out, |e| *e == Event::Seeded), "{:?}", out.events);
    let out = rig.tick(deadman([0.0; 6]));
    assert_eq!(out.state, TeleopState::Engaged);
    assert_eq!(out.setpoints().map(|s| s.legs_m), Some(commanded));

    // The board resets (a fault) and the legs are found where the jam left them.
    rig.session = 2;
    rig.plant.legs_m = measured;
    rig.tick(OperatorCommand::stop());
    let mut refused = false;
    for _ in 0..3 {
        let out = rig.tick(clear());
        refused |= has(&out, |e| {
            matches!(e, Event::StartRefused(Rejection::NotConverged(_)))
        });
    }
    assert!(refused, "past the fold the model finds no equilibrium");
    let out = rig.tick(OperatorCommand::stop());
    assert!(out.way_back_offered);

    let mut outs = Vec::new();
    while outs.len() < 200
        && !outs
            .last()
            .is_some_and(|o: &TickOutput| o.state == TeleopState::Idle)
    {
        outs.push(rig.tick(deadman([0.0; 6])));
    }
    assert_eq!(outs[0].state, TeleopState::WayBack);
    let seeded = &outs[outs.len() - 1];
    assert!(has(seeded, |e| *e == Event::Seeded), "found again");
    let share = |legs: &[f64; LEGS]| (legs[0] - measured[0]) / (commanded[0] - measured[0]);
    let at = share(&rig.plant.legs_m);
    assert!(at > 0.75 && at < 0.95, "seeded on the way, at {at}");

    // A fresh press drives the robot again: home, through the gate.
    rig.tick(OperatorCommand::stop());
    let home = OperatorCommand {
        go_home: true,
        ..deadman([0.0; 6])
    };
    let mut accepted = false;
    for _ in 0..10 {
        let out = rig.tick(home);
        assert_eq!(out.state, TeleopState::Engaged);
        accepted |= has(&out, |e| matches!(e, Event::StepAccepted { .. }));
    }
    assert!(accepted, "the robot moves again");
}
