//! Cost of one core tick with the daemon's Cosserat solver (`ModelIk`) on the gripper
//! PCR of `config/gripper-pcr.toml`: the step's inverse solve, its stability margin, and
//! the forward follow of its legs from the commanded configuration that the gate judges
//! before the step is sent. The plant reaches every setpoint at once.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use pcr_teleop::board::{BoardCommand, LinkStatus, Telemetry, CABLES};
use pcr_teleop::ik::LEGS;
use pcr_teleop::input::{JawCommand, Motion, OperatorCommand};
use pcr_teleop::motion::Twist;
use pcr_teleop::teleop::{Teleop, TickInput};
use pcrd::ik::ModelIk;

/// The core, the solver and a plant at the last setpoints.
struct Bench {
    core: Teleop,
    solver: ModelIk,
    now: Duration,
    link: LinkStatus,
    legs_m: [f64; LEGS],
    cables_m: [f64; CABLES],
}

impl Bench {
    fn gripper() -> Self {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
        let (config, session) = pcr_config::load_session(path).unwrap();
        let (solver, home) =
            ModelIk::at_home_with(config.robot.params, session.teleop.ik_model).unwrap();
        let core = Teleop::new(session.teleop, home).unwrap();
        let mut bench = Self {
            core,
            solver,
            now: Duration::from_secs(10),
            link: LinkStatus::Handshaking,
            legs_m: [0.0; LEGS],
            cables_m: [0.0; CABLES],
        };
        bench.tick(OperatorCommand::stop());
        bench.link = LinkStatus::Up;
        // Seeded from the plant, then a press and release of the deadman: armed.
        for command in [OperatorCommand::stop(), drive(0.0), OperatorCommand::stop()] {
            bench.tick(command);
        }
        bench
    }

    fn tick(&mut self, command: OperatorCommand) -> Option<BoardCommand> {
        self.now += Duration::from_millis(40);
        let telemetry = (self.link == LinkStatus::Up).then_some(Telemetry {
            leg_forces_n: None,
            received_at: self.now,
            legs_m: self.legs_m,
            cables_m: self.cables_m,
            fault_flags: 0,
            driving: true,
        });
        let input = TickInput {
            sensed: None,
            command,
            link: self.link,
            link_session: 1,
            telemetry,
        };
        let out = self.core.step(self.now, &input, &mut self.solver);
        if let Some(BoardCommand::Drive(setpoints)) = out.board {
            self.legs_m = setpoints.legs_m;
            self.cables_m = setpoints.cables_m;
        }
        out.board
    }
}

/// The deadman held, moving along x at `speed_m_s` (and turning about z at 25 rad per m
/// of it: 0.05 rad/s at 2 mm/s).
fn drive(speed_m_s: f64) -> OperatorCommand {
    let turn_rad_s = 25.0 * speed_m_s;
    OperatorCommand {
        zero_forces: false,
        toggle_stiffness: false,
        enabled: true,
        motion: Motion::Velocity(Twist::from_components([
            speed_m_s, 0.0, 0.0, 0.0, 0.0, turn_rad_s,
        ])),
        jaws: [JawCommand::Hold; 2],
        clear_fault: false,
        go_home: false,
    }
}

fn ticks(c: &mut Criterion) {
    let mut bench = Bench::gripper();
    let before = bench.legs_m;
    bench.tick(drive(0.002));
    assert_ne!(bench.legs_m, before, "the step passes and is sent");
    // Back and forth at 2 mm/s, 2 s each way: every tick a 0.08 mm step that passes.
    let mut count = 0u32;
    c.bench_function("tick_cosserat_gripper_step_followed", |b| {
        b.iter(|| {
            count += 1;
            let sign = if (count / 50).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            black_box(bench.tick(drive(sign * 0.002)))
        })
    });
}

criterion_group!(benches, ticks);
criterion_main!(benches);
