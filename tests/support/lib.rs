//! Shared helpers of the end-to-end tests: run the daemon's real pieces (solver
//! thread, serial link over a pty, tick loop) against the emulated board, collect
//! every tick, and check what was sent with an independent forward solve.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use nalgebra::Isometry3;
use pcr_board::{
    BoardOptions, Command, Emulator, EmulatorOptions, FaultOptions, Pacing, PlantConfig,
};
use pcr_model::scenario::benchmark_options;
use pcr_model::{Formulation, Robot, RobotState, Solver};
use pcr_teleop::input::script::Timeline;
use pcr_teleop::{Setpoints, TeleopState};
use pcrd::app::{BoardPort, Daemon, Prepared, TimedInput};
use pcrd::daemon::{StopReason, TickObserver, TickReport};
use pcrd::sources::InputSpec;

/// The repository's config directory.
pub fn config_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../config")
}

/// The shipped gripper session config.
pub fn gripper_config() -> PathBuf {
    config_dir().join("gripper-pcr.toml")
}

/// A test timeline from TOML text.
pub fn timeline(text: &str) -> Timeline {
    let timeline: Timeline = toml::from_str(text).expect("test timeline parses");
    timeline.validate().expect("test timeline is valid");
    timeline
}

/// The shipped config prepared for `input` (a script when `timeline` is given).
pub fn prepared(input: InputSpec, timeline: Option<Timeline>, tick_hz: Option<f64>) -> Prepared {
    let (config, mut session) = pcr_config::load_session(gripper_config()).expect("config loads");
    session.load_gamepad().expect("the gamepad mapping loads");
    if let Some(hz) = tick_hz {
        session.teleop.tick_hz = hz;
    }
    // The test emulator resets on first contact, like the --emulate one.
    session.link.reset_grace_ms = 0;
    Prepared {
        params: config.robot.params,
        session,
        input,
        timed: timeline.map(TimedInput::Script),
    }
}

/// A script of `tests/scripts/`: `climb.toml` (moves the robot 2 s up and ends there)
/// or `hands-off.toml` (the deadman never pressed).
pub fn safety_script(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scripts")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The demo session shipped for the README's main command.
pub fn demo_session() -> Timeline {
    pcr_config::load_timeline(config_dir().join("demo-session.toml")).expect("demo loads")
}

/// True rod positions of the plant's actuators, sampled by the board's load-cell hook
/// (every 10 ms of board time): what the plant really did, beyond the pots' resolution.
#[derive(Debug, Clone, Default)]
pub struct PlantProbe(Arc<Mutex<Vec<Vec<f64>>>>);

impl PlantProbe {
    /// The samples since the last call.
    pub fn take(&self) -> Vec<Vec<f64>> {
        std::mem::take(&mut *self.0.lock().unwrap())
    }
}

/// Starts an emulated board like `--emulate` does, with `faults`.
pub fn emulator(faults: FaultOptions) -> Emulator {
    emulator_with(faults, None)
}

/// An emulated board whose true rod positions `probe` receives.
pub fn probed_emulator(faults: FaultOptions, probe: &PlantProbe) -> Emulator {
    emulator_with(faults, Some(probe.clone()))
}

fn emulator_with(faults: FaultOptions, probe: Option<PlantProbe>) -> Emulator {
    let (_, session) = pcr_config::load_session(gripper_config()).unwrap();
    let plant: PlantConfig = pcr_board::emulate::plant_for(&session.teleop.gripper).unwrap();
    let options = EmulatorOptions {
        board: BoardOptions {
            plant,
            baud: 115_200,
            faults,
            load_cell_period_s: 0.01,
        },
        link: Some(unique_link_path()),
        pacing: Pacing::WallClock,
    };
    let cells = probe.map(|probe| -> Box<dyn pcr_board::LoadCells> {
        Box::new(move |positions_m: &[f64]| {
            probe.0.lock().unwrap().push(positions_m.to_vec());
            vec![None; positions_m.len()]
        })
    });
    Emulator::start(&options, cells).expect("emulator starts")
}

/// A fresh symlink path for an emulator's pty, so that a replugged board (a new pty)
/// is found at the same path, as a USB board is at /dev/ttyACM0.
fn unique_link_path() -> PathBuf {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let dir = std::env::temp_dir().join(format!("pcr-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("board-{}", NEXT.fetch_add(1, Ordering::Relaxed)))
}

/// Every tick of a session, and emulator commands to inject at given ticks.
#[derive(Default)]
pub struct Collector<'a> {
    /// The reports, in order.
    pub ticks: Vec<TickReport>,
    /// `(tick counted from the first engaged tick, command)`, in order.
    pub inject: Vec<(u64, Command)>,
    /// The emulator to inject into.
    pub emulator: Option<&'a Emulator>,
    /// The plant's true positions drained at each tick, parallel to `ticks`.
    pub plant: Vec<Vec<Vec<f64>>>,
    /// Where they come from.
    pub probe: Option<PlantProbe>,
    /// The tick the operator first engaged on (injection times count from it).
    pub first_engaged: Option<u64>,
}

impl TickObserver for Collector<'_> {
    fn observe(&mut self, report: &TickReport) {
        if self.first_engaged.is_none() && report.output.state == TeleopState::Engaged {
            self.first_engaged = Some(report.tick);
        }
        if let (Some(first), Some(emulator)) = (self.first_engaged, self.emulator) {
            while self
                .inject
                .first()
                .is_some_and(|(at, _)| report.tick >= first + at)
            {
                let (_, command) = self.inject.remove(0);
                emulator.send(command);
            }
        }
        self.ticks.push(report.clone());
        self.plant.push(
            self.probe
                .as_ref()
                .map(PlantProbe::take)
                .unwrap_or_default(),
        );
    }
}

/// Runs a session on the board at `port` until the script ends (or `limit` passes).
pub fn run_session(
    prepared: Prepared,
    board: BoardPort,
    collector: &mut Collector<'_>,
    limit: Duration,
) -> StopReason {
    run_observed(prepared, board, &mut [collector], limit)
}

/// Runs a session like [`run_session`], every tick going to each of `observers` in
/// order (a [`Collector`] and observers that act on what they see, say).
pub fn run_observed(
    prepared: Prepared,
    board: BoardPort,
    observers: &mut [&mut dyn TickObserver],
    limit: Duration,
) -> StopReason {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let mut daemon = Daemon::start(&gripper_config(), board, prepared)
            .await
            .expect("daemon starts");
        let reason = daemon.run(observers, tokio::time::sleep(limit)).await;
        daemon.finish().await.expect("daemon finishes");
        reason
    })
}

/// The port `--port` would name for `board`.
pub fn board_port(board: &Emulator) -> BoardPort {
    BoardPort::Port(Some(board.link_path().display().to_string()))
}

/// Runs a live-input session on `board` for `limit`, stops it as SIGINT would, and
/// returns every tick.
pub fn run_live_session(board: &Emulator, prepared: Prepared, limit: Duration) -> Vec<TickReport> {
    let mut collector = Collector::default();
    let reason = run_session(prepared, board_port(board), &mut collector, limit);
    assert_eq!(reason, StopReason::Signal);
    collector.ticks
}

/// The setpoints sent, in order.
pub fn sent(ticks: &[TickReport]) -> Vec<Setpoints> {
    ticks.iter().filter_map(|t| t.output.setpoints()).collect()
}

/// An independent check of setpoints: the forward kinetostatics (`F_qw`: leg
/// displacements and external wrench known, pose unknown) of the robot, warm-started
/// along the sequence, and the strain of every tube at the solution.
pub struct ForwardReferee {
    solver: Solver,
    state: RobotState,
}

impl Default for ForwardReferee {
    fn default() -> Self {
        Self::new()
    }
}

impl ForwardReferee {
    /// A referee for the shipped gripper robot, at home.
    pub fn new() -> Self {
        let config = pcr_config::load(gripper_config()).unwrap();
        let robot = Robot::new(config.robot.params).unwrap();
        let z = robot.params().nominal_length_m;
        let mut state = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), &[0.0; 6]);
        let mut solver = Solver::new(robot, Formulation::ForwardQW, benchmark_options());
        solver.solve(&mut state).expect("home forward solve");
        Self { solver, state }
    }

    /// The end-effector pose and per-tube strains for legs at `q_m`.
    pub fn solve(&mut self, q_m: &[f64; 6]) -> (Isometry3<f64>, Vec<f64>) {
        for (leg, q) in self.state.legs.iter_mut().zip(q_m) {
            leg.q_m = *q;
        }
        self.solver
            .solve(&mut self.state)
            .unwrap_or_else(|e| panic!("forward solve of q = {q_m:?} failed: {e}"));
        (self.state.pose, self.solver.robot().strains(&self.state))
    }
}
