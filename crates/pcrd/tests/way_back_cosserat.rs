//! Finding 23 of the hour's soak replayed on the teleop core with the daemon's Cosserat
//! solver: the robot held at the last commanded legs (2.39 % strain), a board fault,
//! and the legs found where a jam left them, past a fold where the model has no
//! equilibrium. The start is refused; the operator's deadman drives the way back along
//! the line to the last commanded legs; the model finds the robot again on the way and
//! the daemon can be driven again.

#![allow(clippy::unwrap_used)] // test setup: the shipped session must load

use std::time::Duration;

use pcr_teleop::board::{BoardCommand, LinkStatus, Telemetry, CABLES};
use pcr_teleop::gate::Rejection;
use pcr_teleop::input::{JawCommand, Motion, OperatorCommand};
use pcr_teleop::motion::Twist;
use pcr_teleop::teleop::{Event, TeleopState, TickInput};
use pcr_teleop::{Teleop, TickOutput};
use pcrd::ik::ModelIk;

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
    legs_m: [f64; LEGS],
    cables_m: [f64; CABLES],
    driving: bool,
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
            cables_m: map.cables(&legs_m, &map.jaw_home_rad),
            core: Teleop::new(session.teleop, home).unwrap(),
            solver,
            now: Duration::from_secs(1),
            session: 1,
            legs_m,
            driving: false,
        }
    }

    fn tick(&mut self, command: OperatorCommand) -> TickOutput {
        self.now += TICK;
        let input = TickInput {
            sensed: None,
            command,
            link: LinkStatus::Up,
            link_session: self.session,
            telemetry: Some(Telemetry {
                leg_forces_n: None,
                received_at: self.now,
                legs_m: self.legs_m,
                cables_m: self.cables_m,
                fault_flags: 0,
                driving: self.driving,
            }),
        };
        let out = self.core.step(self.now, &input, &mut self.solver);
        match out.board {
            Some(BoardCommand::Drive(setpoints)) => {
                self.driving = true;
                self.legs_m = setpoints.legs_m;
                self.cables_m = setpoints.cables_m;
            }
            Some(BoardCommand::Brake) => self.driving = false,
            None => {}
        }
        out
    }
}

fn deadman(twist: [f64; 6]) -> OperatorCommand {
    OperatorCommand {
        zero_forces: false,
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
    rig.legs_m = measured;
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
    let at = share(&rig.legs_m);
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
