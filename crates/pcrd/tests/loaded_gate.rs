//! The strain limit under the sensed load (issue 12): the teleop core with the daemon's
//! Cosserat solver solves every step under the tip wrench the load cells sense (grown by
//! its bound), so a pose it accepts unloaded is refused when the load would bend the
//! tubes past the limit.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test setup: the shipped session must load

use std::time::Duration;

use nalgebra::{Isometry3, Translation3, Vector3};
use pcr_teleop::board::LinkStatus;
use pcr_teleop::gate::Rejection;
use pcr_teleop::input::{JawCommand, Motion, OperatorCommand};
use pcr_teleop::sensing::{LoadCellSource, SensedWrench};
use pcr_teleop::teleop::{Event, TeleopState, TickInput};
use pcr_teleop::{InverseKinetostatics, Teleop, TeleopSettings, TickOutput};
use pcrd::ik::ModelIk;

mod common;
use common::Plant;

const LEGS: usize = 6;
const TICK: Duration = Duration::from_millis(40);

/// The load: a 0.6 N push along +x (the way the pose goes from home) with a 0.1 N
/// bound per component. At the pose 3 mm along +x it bends the tubes from 0.47 % to
/// 0.69 % strain (the bound included); at home from 0.31 % to 0.43 %.
const LOAD_N: [f64; 3] = [0.6, 0.0, 0.0];

/// The shipped session's robot and teleop settings.
fn shipped() -> (pcr_model::params::RobotParams, TeleopSettings) {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
    let (config, session) = pcr_config::load_session(path).unwrap();
    (config.robot.params, session.teleop)
}

/// The largest tube strain at `pose` under the tip wrench `wrench`.
fn strain_at(pose: &Isometry3<f64>, wrench: &[f64; 6]) -> f64 {
    let (solver, home) = ModelIk::at_home(shipped().0).unwrap();
    let mut solver = solver;
    solver.set_tip_wrench(wrench);
    // From home to the pose in small steps, as the robot would go.
    let mut outcome = solver.solve(&home);
    for k in 1..=20 {
        let t = f64::from(k) / 20.0;
        let step = home.lerp_slerp(pose, t);
        outcome = solver.solve(&step);
        assert_eq!(outcome.status, pcr_teleop::IkStatus::Converged, "at {t}");
    }
    outcome.worst_strain()
}

/// The core with sensing on and the Cosserat solver, on a plant that reaches every
/// setpoint at once, sensing `force_n` all along.
struct Rig {
    core: Teleop,
    solver: ModelIk,
    now: Duration,
    plant: Plant,
    force_n: Vector3<f64>,
}

impl Rig {
    fn new(strain_limit: f64, force_n: Vector3<f64>) -> Self {
        let (params, mut settings) = shipped();
        settings.gate.strain_limit = strain_limit;
        settings.sensing.source = LoadCellSource::Board;
        let (solver, home) = ModelIk::at_home(params).unwrap();
        let map = settings.gripper.cable_map();
        Self {
            plant: Plant {
                cables_m: map.cables(&[0.0; LEGS], &map.jaw_home_rad),
                legs_m: [0.0; LEGS],
                driving: false,
            },
            core: Teleop::new(settings, home).unwrap(),
            solver,
            now: Duration::from_secs(1),
            force_n,
        }
    }

    fn tick(&mut self, command: OperatorCommand) -> TickOutput {
        self.now += TICK;
        let input = TickInput {
            command,
            link: LinkStatus::Up,
            link_session: 1,
            telemetry: Some(self.plant.telemetry(self.now)),
            sensed: Some(SensedWrench {
                measured_at: self.now,
                force_n: self.force_n,
                moment_nm: Vector3::zeros(),
                force_bound_n: Vector3::repeat(0.1),
                moment_bound_nm: Vector3::zeros(),
                tau_n: [0.0; 6],
            }),
        };
        let out = self.core.step(self.now, &input, &mut self.solver);
        self.plant.obey(out.board);
        out
    }

    /// Seeds, arms, then holds the deadman towards `pose` at 1 mm/s for `ticks` ticks:
    /// whether any step was refused for the strain, and where the target ended.
    fn drive_to(&mut self, pose: Isometry3<f64>, ticks: usize) -> (bool, Isometry3<f64>) {
        self.tick(OperatorCommand::stop());
        self.tick(toward(pose));
        self.tick(OperatorCommand::stop());
        let mut strain_refused = false;
        for _ in 0..ticks {
            let out = self.tick(toward(pose));
            assert_eq!(out.state, TeleopState::Engaged, "{:?}", out.events);
            strain_refused |= out
                .events
                .iter()
                .any(|e| matches!(e, Event::StepRejected(Rejection::StrainLimit { .. })));
        }
        (strain_refused, self.core.target())
    }
}

fn toward(pose: Isometry3<f64>) -> OperatorCommand {
    OperatorCommand {
        enabled: true,
        motion: Motion::Toward {
            pose,
            linear_m_s: 1e-3,
            angular_rad_s: 0.1,
        },
        jaws: [JawCommand::Hold; 2],
        clear_fault: false,
        go_home: false,
        zero_forces: false,
        toggle_stiffness: false,
    }
}

#[test]
fn a_pose_within_the_strain_limit_unloaded_is_refused_under_a_load_that_bends_past_it() {
    let (params, _) = shipped();
    let home = pcrd::ik::forward_home(&pcr_model::Robot::new(params).unwrap()).unwrap();
    // 3 mm along +x from home.
    let pose = Translation3::new(3e-3, 0.0, 0.0) * home;
    let unloaded = strain_at(&pose, &[0.0; 6]);
    // The solver assumes the force grown by its bound: 0.6 N + |0.1 (1,1,1)| N.
    let grown = 0.6 + 0.1 * 3f64.sqrt();
    let loaded = strain_at(&pose, &[grown, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert!(
        loaded > unloaded * 1.02,
        "the load bends the tubes more: {unloaded} {loaded}"
    );
    let limit = 0.5 * (unloaded + loaded);
    // No load sensed: the pose is reached.
    let mut rig = Rig::new(limit, Vector3::zeros());
    let (refused, reached) = rig.drive_to(pose, 100);
    assert!(!refused, "unloaded: nothing refused for the strain");
    assert!((reached.translation.vector - pose.translation.vector).norm() < 1e-6);
    // The load sensed: the same drive stops short of it, refused for the strain.
    let mut rig = Rig::new(limit, Vector3::from(LOAD_N));
    let (refused, reached) = rig.drive_to(pose, 100);
    assert!(
        refused,
        "loaded: the strain limit refuses the steps near the pose"
    );
    let short_mm = (reached.translation.vector - pose.translation.vector).norm() * 1e3;
    assert!(short_mm > 0.05, "stopped {short_mm} mm short");
}
