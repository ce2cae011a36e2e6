//! `pcr board jog --config SESSION --port PATH [--input key|gamepad|spacemouse]`: one leg,
//! or one jaw's cable pair, at a time at a capped speed, only while the operator holds the
//! enabling input: a direction key (`pcr_bringup::jog` for the keys and the moves,
//! [`super::key`] for the hold), or a gamepad's or a SpaceMouse's deadman button with the
//! direction from its D-pad, stick or puck (`pcr_bringup::jog_device` for the mapping,
//! [`super::operator`] for the devices).
//!
//! The board runs the session's own configuration: every actuator on with its monitors
//! (tracking, stall, step limit, open pot wire), each cable following its leg. Every other
//! actuator holds where it stood when the jog started. Each 40 ms tick while a direction
//! key is held, the chosen joint's target moves one tick of `--speed-mm-s`, led at most
//! [`MAX_LEAD_UM`] ahead of the measured rod, and only if the step keeps every actuator in
//! its stroke, the jaws inside their virtual limits, and, for a leg, the robot solvable
//! with every tube within the session's strain limit and stable within its compliance
//! limit (`[teleop.gate]`, the Cosserat model of the session's robot, solved warm along
//! the jog). The deadman rules are teleoperation's: a release brakes at once (BRAKE every
//! tick until a fresh press, which starts from where the rods stand); a refused step or a
//! fault stops the jog until the key is released and pressed again; a fault is cleared with
//! `c` with the key up; `q`, Ctrl-C or the end of input quit, braked. A device's deadman
//! follows the same rules, and its disconnect brakes and counts as a release.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use pcr_bringup::jog::{self, Direction, JogCommand, Joint};
use pcr_bringup::jog_device::{MouseJog, PadJog};
use pcr_bringup::{actuator_name, LEGS};
use pcr_config::frames::{actuator_configs, board_config, positioning_configs};
use pcr_config::Session;
use pcr_devices::gamepad::GilrsPads;
use pcr_link::message::{ActuatorConfig, BoardState, FaultAck, Faults, Setpoints, Telemetry};
use pcr_link::{BoardLink, LinkError, Message};
use pcr_model::{Formulation, MatrixWorkspace, Robot, RobotState, Solver};
use pcr_teleop::gripper::{CableMap, JawLimits};
use serde::Serialize;

use super::operator::{self, DeviceOperator, KeyOperator, Operator};
use super::{next_telemetry, no_board, open, positions};
use crate::{print_report, CliError, Outcome};

/// Arguments of `pcr board jog`.
#[derive(Debug, clap::Args)]
pub(super) struct JogArgs {
    /// The session whose board, robot and limits the jog uses (config/*.toml).
    #[arg(long)]
    config: PathBuf,
    #[command(flatten)]
    board: super::PortArgs,
    /// Jog speed, mm/s (above 0, at most 2 and at most the session's actuator speeds).
    #[arg(long, default_value_t = 0.5)]
    speed_mm_s: f64,
    /// What enables and drives the jog: a held key on the terminal, the gamepad of the
    /// session's `[input] gamepad_mapping`, or a SpaceMouse through spacenavd
    /// (`$SPNAV_SOCKET`, else `[input] spacenav_socket`, else /var/run/spnav.sock).
    #[arg(long, value_enum, default_value_t = JogInput::Key)]
    input: JogInput,
    /// Print one JSON object at the end instead of words.
    #[arg(long)]
    json: bool,
}

/// The enabling input of a jog (`--input`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
enum JogInput {
    /// `+`/`-` held on the terminal.
    Key,
    /// A gamepad through gilrs: its deadman held, the D-pad or left stick up/down.
    Gamepad,
    /// A SpaceMouse through spacenavd: its deadman button held, the puck pushed.
    Spacemouse,
}

/// The fastest jog, mm/s.
const MAX_SPEED_MM_S: f64 = 2.0;
/// One tick (25 Hz, well inside the board's watchdog).
const PERIOD: Duration = Duration::from_millis(40);
/// How far a target may lead its measured rod, um.
pub const MAX_LEAD_UM: i32 = 300;
/// A rod that keeps its target waiting this long of held key does not follow.
const FOLLOW_TIMEOUT_S: f64 = 1.0;
/// Answer time for each command.
const COMMAND_TIMEOUT: Duration = Duration::from_millis(200);

/// What `pcr board jog` did.
#[derive(Debug, Serialize)]
struct JogReport {
    /// The port.
    port: String,
    /// The enabling input.
    input: JogInput,
    /// Packets or readings the input device sent that were refused (dropped).
    rejected_inputs: u64,
    /// Every actuator's measured position when the jog started, um.
    start_um: Vec<i32>,
    /// ... and when it ended, um.
    end_um: Vec<i32>,
    /// Each held stretch of a direction key that moved a joint.
    jogs: Vec<JogRecord>,
    /// Steps refused, in words.
    refusals: Vec<String>,
    /// Faults the board latched, in words.
    faults: Vec<String>,
    /// A fault still latched at the end.
    fault_latched: bool,
}

/// One held stretch of a direction key.
#[derive(Debug, Clone, Serialize)]
struct JogRecord {
    /// What was jogged.
    joint: Joint,
    /// Which way.
    direction: Direction,
    /// How long its target moved, s.
    driven_s: f64,
}

/// Runs `pcr board jog`.
pub(super) fn run(args: &JogArgs) -> Result<Outcome, CliError> {
    let (config, mut session) = pcr_config::load_session(&args.config)?;
    let actuators = &session.teleop.actuators;
    let fastest = MAX_SPEED_MM_S
        .min(actuators.leg_speed_mm_s)
        .min(actuators.cable_speed_mm_s);
    if !(args.speed_mm_s > 0.0 && args.speed_mm_s <= fastest) {
        return Err(CliError::Usage(format!(
            "--speed-mm-s {} is outside (0, {fastest}] (at most {MAX_SPEED_MM_S} mm/s and the session's actuator speeds)",
            pcr_teleop::settings_error::Shown(args.speed_mm_s)
        )));
    }
    let robot = Robot::new(config.robot.params).map_err(|e| CliError::Usage(e.to_string()))?;
    // The device first: a missing one is said before the board is touched.
    let device = match open_device(args.input, &mut session)? {
        Ok(device) => device,
        Err(why) => {
            eprintln!("pcr board jog: {why}");
            return Ok(Outcome::Unsuccessful);
        }
    };
    let (mut link, _) = match open(&args.board)? {
        Ok(opened) => opened,
        Err(error) => return no_board("board jog", &args.board.port, &error),
    };
    let mut operator: Box<dyn Operator> = match device {
        Device::Key => Box::new(KeyOperator::start()),
        Device::Gamepad(pad, reader) => {
            Box::new(DeviceOperator::new(pad, reader, operator::terminal()))
        }
        Device::SpaceMouse(mouse, reader) => {
            Box::new(DeviceOperator::new(mouse, reader, operator::terminal()))
        }
    };
    let mut jogger = Jogger::new(&session, robot, args.speed_mm_s);
    let prompt = prompt(args.input, &session);
    let report = match jogger.run(
        &mut link,
        &session,
        &args.board.port,
        args.input,
        operator.as_mut(),
        prompt,
    ) {
        Ok(report) => report,
        Err(error) => {
            let _ = link.send(&Message::Brake);
            return no_board("board jog", &args.board.port, &error);
        }
    };
    drop(operator);
    print_report(args.json, &report, |out, r| {
        writeln!(out, "actuator   start        end")?;
        for (i, (a, b)) in r.start_um.iter().zip(&r.end_um).enumerate() {
            writeln!(
                out,
                "{:<9} {:>8.3} mm {:>8.3} mm",
                actuator_name(i),
                f64::from(*a) * 1e-3,
                f64::from(*b) * 1e-3
            )?;
        }
        match r.fault_latched {
            true => writeln!(out, "jog: ended with a board fault latched (above)"),
            false => writeln!(out, "jog: ended, braked"),
        }
    })?;
    Ok(match report.fault_latched {
        true => Outcome::Unsuccessful,
        false => Outcome::Success,
    })
}

/// An enabling device, opened (its reader running) but not yet read.
enum Device {
    /// The held key (the terminal is opened with the board).
    Key,
    /// A gamepad and its reader.
    Gamepad(
        PadJog,
        operator::Reader<pcr_teleop::input::gamepad::GamepadEvent>,
    ),
    /// A SpaceMouse and its reader.
    SpaceMouse(
        MouseJog,
        operator::Reader<pcr_teleop::input::spacemouse::SpnavEvent>,
    ),
}

/// Opens the device of `input`: a session without what it needs is bad usage; a device
/// that is not there is the inner error, in words.
fn open_device(input: JogInput, session: &mut Session) -> Result<Result<Device, String>, CliError> {
    Ok(match input {
        JogInput::Key => Ok(Device::Key),
        JogInput::Gamepad => {
            session.load_gamepad()?;
            let Some(mapping) = &session.gamepad else {
                return Err(CliError::Usage(
                    "--input gamepad needs the session's [input] gamepad_mapping".into(),
                ));
            };
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            operator::open_gamepad(GilrsPads::open, stop)
                .map(|reader| Device::Gamepad(PadJog::new(mapping), reader))
        }
        JogInput::Spacemouse => {
            let socket = pcr_devices::spacenav::socket_path(session.input.spacenav_socket.clone());
            operator::open_spacemouse(&socket)
                .map(|reader| Device::SpaceMouse(MouseJog::new(&session.input.spacemouse), reader))
        }
    })
}

/// What the operator is told at the start: the controls of `input`.
fn prompt(input: JogInput, session: &Session) -> String {
    let joints = "choose 1-6 (legs) or 7-8 (jaws) on the terminal";
    match input {
        JogInput::Key => format!(
            "{joints}, then hold + to move out or - to move in; release to brake; c clears a fault (key up); q quits"
        ),
        JogInput::Gamepad => {
            let (deadman, clear) = match &session.gamepad {
                Some(m) => (format!("{:?}", m.deadman), m.clear_fault.map(|b| format!("{b:?}"))),
                None => ("the deadman".into(), None),
            };
            format!(
                "{joints} or with the bumpers (RightTrigger next, LeftTrigger previous) or D-pad right/left; hold {deadman} and press D-pad up (or the left stick up) to move out, down to move in; release to brake; {} clears a fault (deadman up); q quits",
                clear.unwrap_or_else(|| "c".into())
            )
        }
        JogInput::Spacemouse => format!(
            "{joints} or with a SpaceMouse button that is not the deadman; hold the deadman button and push the puck: its strongest axis positive moves out, negative in; release to brake; c clears a fault (deadman up); q quits"
        ),
    }
}

/// The jog's fixed parts and its state.
struct Jogger {
    /// CONFIG_ACTUATOR per actuator, as the session has them.
    configs: Vec<ActuatorConfig>,
    cable_legs: Vec<usize>,
    step_um: i32,
    gate: LegGate,
    jaws: JawGate,
}

impl Jogger {
    fn new(session: &Session, robot: Robot, speed_mm_s: f64) -> Self {
        let strokes = &session.teleop.actuators;
        Self {
            configs: actuator_configs(&session.board, strokes),
            cable_legs: session.teleop.gripper.cable_legs.to_vec(),
            step_um: (speed_mm_s * 1e3 * PERIOD.as_secs_f64()).round().max(1.0) as i32,
            gate: LegGate::new(robot, session),
            jaws: JawGate {
                map: session.teleop.gripper.cable_map(),
                limits: session.teleop.gripper.jaw_limits(),
                leg_home_m: strokes.leg_home_mm * 1e-3,
                cable_home_m: strokes.cable_home_mm * 1e-3,
            },
        }
    }

    fn run(
        &mut self,
        link: &mut BoardLink,
        session: &Session,
        port: &str,
        input: JogInput,
        operator: &mut dyn Operator,
        prompt: String,
    ) -> Result<JogReport, LinkError> {
        let positioning = positioning_configs(&session.board, &session.teleop.gripper.cable_legs);
        link.configure(
            board_config(&session.board),
            &self.configs,
            &positioning,
            COMMAND_TIMEOUT,
        )?;
        let (first, _) = next_telemetry(link, PERIOD)?;
        let start_um = positions(&first);
        let mut report = JogReport {
            port: port.to_string(),
            input,
            rejected_inputs: 0,
            start_um: start_um.clone(),
            end_um: start_um.clone(),
            jogs: Vec::new(),
            refusals: Vec::new(),
            faults: Vec::new(),
            fault_latched: first.state == BoardState::Faulted,
        };
        if let Err(why) = self.gate.seed(&start_um[..LEGS]) {
            eprintln!("legs will not jog: {why}");
        }
        self.jaws.seed(&start_um);
        eprintln!("{prompt}");
        let mut tick = Tick::new(first);
        while !operator.ended() {
            self.one_tick(link, operator, &mut tick, &mut report)?;
        }
        link.send(&Message::Brake)?;
        if let Some(record) = tick.jog.take() {
            report.jogs.push(record);
        }
        report.end_um = positions(&next_telemetry(link, PERIOD)?.0);
        report.fault_latched = tick.faulted;
        report.rejected_inputs = operator.rejected();
        Ok(report)
    }

    fn one_tick(
        &mut self,
        link: &mut BoardLink,
        operator: &mut dyn Operator,
        tick: &mut Tick,
        report: &mut JogReport,
    ) -> Result<(), LinkError> {
        let engaged = operator.engaged();
        for command in operator.commands() {
            self.command(link, command, engaged, operator.enabling(), tick)?;
        }
        let direction = operator.direction();
        let joint = match (engaged, direction, tick.joint, tick.faulted) {
            (true, Some(direction), Some(joint), false) => Some((joint, direction)),
            _ => None,
        };
        let Some((joint, direction)) = joint else {
            tick.release(report);
            return tick.brake(link, report);
        };
        match self.step(joint, direction, tick) {
            Ok(targets) => tick.targets = targets,
            Err(why) => {
                eprintln!("{}: {why}: stopped (release and press again)", joint.name());
                report.refusals.push(format!("{}: {why}", joint.name()));
                operator.stop();
                tick.release(report);
                return tick.brake(link, report);
            }
        }
        tick.driving(joint, direction);
        link.send(&Message::Setpoints(Setpoints {
            target_um: tick.targets.clone(),
        }))?;
        tick.hear(link, report)?;
        if tick.faulted {
            operator.stop();
        }
        Ok(())
    }

    /// A command: a choice of joint (only with the `enabling` input up), or a fault clear.
    fn command(
        &mut self,
        link: &mut BoardLink,
        command: JogCommand,
        engaged: bool,
        enabling: &str,
        tick: &mut Tick,
    ) -> Result<(), LinkError> {
        if let Some(joint) = command.choice(tick.joint).filter(|j| j.on_board()) {
            match engaged {
                true => eprintln!("release the {enabling} before choosing another joint"),
                false => {
                    tick.joint = Some(joint);
                    eprintln!("{} chosen", joint.name());
                }
            }
        } else if command == JogCommand::ClearFault && tick.faulted && !engaged {
            let ack = Message::FaultAck(FaultAck {
                clear_mask: Faults::ALL,
            });
            link.command(&ack, COMMAND_TIMEOUT)?;
            eprintln!("fault cleared: press and hold the {enabling} again to go on");
            tick.faulted = false;
        }
        Ok(())
    }

    /// The targets one tick of `joint` further in `direction`, or why not.
    fn step(
        &mut self,
        joint: Joint,
        direction: Direction,
        tick: &mut Tick,
    ) -> Result<Vec<i32>, String> {
        // The joint's first actuator (the leg, or the jaw's first cable) leads; the others
        // get its very step, so a leg's cables keep the jaws' angles exactly.
        let moves = joint.moves(direction, self.step_um, &self.cable_legs);
        let (lead, d) = moves[0];
        let measured = tick.last.actuators[lead].position_um;
        let led =
            jog::led_target(tick.targets[lead], d, measured, MAX_LEAD_UM) - tick.targets[lead];
        let mut targets = tick.targets.clone();
        for (i, d) in moves {
            targets[i] = tick.targets[i] + d.signum() * led.abs();
        }
        if targets == tick.targets {
            tick.waited_s += PERIOD.as_secs_f64();
            return match tick.waited_s > FOLLOW_TIMEOUT_S {
                true => Err(format!(
                    "its rod has lagged its target by {:.1} mm for {FOLLOW_TIMEOUT_S} s: jammed or not driven",
                    f64::from(MAX_LEAD_UM) * 1e-3
                )),
                false => Ok(targets),
            };
        }
        tick.waited_s = 0.0;
        self.in_stroke(&targets)?;
        match joint {
            Joint::Leg(_) => self.gate.check(&targets[..LEGS])?,
            Joint::Jaw(_) => self.jaws.check(&tick.targets, &targets)?,
        }
        Ok(targets)
    }

    /// Every target inside its actuator's stroke.
    fn in_stroke(&self, targets: &[i32]) -> Result<(), String> {
        match (0..targets.len().min(self.configs.len())).find(|&i| {
            let c = &self.configs[i];
            !(c.stroke_min_um..=c.stroke_max_um).contains(&targets[i])
        }) {
            Some(i) => Err(format!(
                "{} would leave its stroke ({:.3}-{:.3} mm)",
                actuator_name(i),
                f64::from(self.configs[i].stroke_min_um) * 1e-3,
                f64::from(self.configs[i].stroke_max_um) * 1e-3
            )),
            None => Ok(()),
        }
    }
}

/// The loop's state from tick to tick.
struct Tick {
    /// The newest telemetry.
    last: Telemetry,
    /// What the board is asked to hold, um.
    targets: Vec<i32>,
    /// The joint chosen.
    joint: Option<Joint>,
    /// The stretch being driven.
    jog: Option<JogRecord>,
    /// How long the chosen joint's target has waited for its rod, s.
    waited_s: f64,
    /// The board has a fault latched.
    faulted: bool,
}

impl Tick {
    fn new(first: Telemetry) -> Self {
        Self {
            targets: positions(&first),
            faulted: first.state == BoardState::Faulted,
            last: first,
            joint: None,
            jog: None,
            waited_s: 0.0,
        }
    }

    /// Counts a tick of driving `joint` in `direction`.
    fn driving(&mut self, joint: Joint, direction: Direction) {
        match &mut self.jog {
            Some(jog) if jog.joint == joint && jog.direction == direction => {
                jog.driven_s += PERIOD.as_secs_f64();
            }
            _ => {
                eprintln!("{} {}: driving", joint.name(), direction.symbol());
                self.jog = Some(JogRecord {
                    joint,
                    direction,
                    driven_s: PERIOD.as_secs_f64(),
                });
            }
        }
    }

    /// Ends a driven stretch: recorded, and said with where the rods stand.
    fn release(&mut self, report: &mut JogReport) {
        if let Some(jog) = self.jog.take() {
            let at: Vec<String> = jog
                .joint
                .moves(jog.direction, 0, &[])
                .iter()
                .map(|&(i, _)| {
                    format!(
                        "{} at {:.3} mm",
                        actuator_name(i),
                        f64::from(self.last.actuators[i].position_um) * 1e-3
                    )
                })
                .collect();
            eprintln!("{}: braked, {}", jog.joint.name(), at.join(", "));
            report.jogs.push(jog);
        }
        self.waited_s = 0.0;
    }

    /// Brakes for one tick and takes the rods' positions as the targets to start from.
    fn brake(&mut self, link: &mut BoardLink, report: &mut JogReport) -> Result<(), LinkError> {
        link.send(&Message::Brake)?;
        self.hear(link, report)?;
        self.targets = positions(&self.last);
        Ok(())
    }

    /// The next telemetry; a new fault is said once and recorded.
    fn hear(&mut self, link: &mut BoardLink, report: &mut JogReport) -> Result<(), LinkError> {
        let (last, faulted) = next_telemetry(link, PERIOD)?;
        if faulted && !self.faulted {
            let words = pcr_teleop::text::board_faults(u32::from(last.faults.0));
            eprintln!("the board faulted ({words}): braked; press c with the key up to clear");
            report.faults.push(words);
        }
        self.faulted = faulted;
        self.last = last;
        Ok(())
    }
}

/// The strain and stability gate of a leg jog: the session's robot solved warm along it.
struct LegGate {
    solver: Solver,
    matrices: MatrixWorkspace,
    /// The last configuration that passed, solved; `None` until one solves.
    state: Option<RobotState>,
    strain_limit: f64,
    max_compliance_m_per_n: f64,
    leg_home_m: f64,
}

impl LegGate {
    fn new(robot: Robot, session: &Session) -> Self {
        Self {
            solver: Solver::new(
                robot.clone(),
                Formulation::ForwardQW,
                pcr_model::scenario::benchmark_options(),
            ),
            matrices: MatrixWorkspace::new(robot),
            state: None,
            strain_limit: session.teleop.gate.strain_limit,
            max_compliance_m_per_n: session.teleop.gate.max_compliance_mm_per_n * 1e-3,
            leg_home_m: session.teleop.actuators.leg_home_mm * 1e-3,
        }
    }

    fn q_m(&self, legs_um: &[i32]) -> Vec<f64> {
        legs_um
            .iter()
            .map(|&um| f64::from(um) * 1e-6 - self.leg_home_m)
            .collect()
    }

    /// Solves the legs where they stand (cold) as the start of the warm solves.
    fn seed(&mut self, legs_um: &[i32]) -> Result<(), String> {
        let q = self.q_m(legs_um);
        let (state, _) = pcr_model::scenario::cold_forward(self.solver.robot(), &q)
            .map_err(|e| format!("the robot does not solve where the legs stand ({e})"))?;
        self.judge(&state)?;
        self.state = Some(state);
        Ok(())
    }

    /// Passes `legs_um` if the robot solves there (warm from the last pass) within the
    /// strain and stability limits; the solved state becomes the next start.
    fn check(&mut self, legs_um: &[i32]) -> Result<(), String> {
        let q = self.q_m(legs_um);
        let Some(mut state) = self.state.clone() else {
            return Err("the robot did not solve where the legs stood at the start".into());
        };
        self.solver.set_anchor(&state);
        for (leg, q) in state.legs.iter_mut().zip(&q) {
            leg.q_m = *q;
        }
        self.solver
            .solve(&mut state)
            .map_err(|e| format!("the robot would have no equilibrium there ({e})"))?;
        self.judge(&state)?;
        self.state = Some(state);
        Ok(())
    }

    fn judge(&mut self, state: &RobotState) -> Result<(), String> {
        let strains = self.solver.robot().strains(state);
        if let Some((tube, &strain)) = strains
            .iter()
            .enumerate()
            .find(|(_, &s)| s.is_nan() || s > self.strain_limit)
        {
            return Err(format!(
                "tube {} would bend to {:.2} % strain (limit {:.2} %)",
                tube + 1,
                strain * 100.0,
                self.strain_limit * 100.0
            ));
        }
        let margin = self.matrices.stability_margin(state);
        if margin.is_nan() || margin > self.max_compliance_m_per_n {
            return Err(format!(
                "the robot would lose its stability (compliance {} mm/N, limit {:.2} mm/N)",
                match margin.is_finite() {
                    true => format!("{:.2}", margin * 1e3),
                    false => "unbounded".into(),
                },
                self.max_compliance_m_per_n * 1e3
            ));
        }
        Ok(())
    }
}

/// The jaws' virtual limits over a jog.
struct JawGate {
    map: CableMap,
    limits: JawLimits,
    leg_home_m: f64,
    cable_home_m: f64,
}

impl JawGate {
    /// Takes the cables' present slack as the map's, so the jaws read as they stand.
    fn seed(&mut self, measured_um: &[i32]) {
        let (legs, cables) = self.split(measured_um);
        self.map = self.map.seeded_at(&legs, &cables).0;
    }

    fn split(&self, um: &[i32]) -> ([f64; LEGS], [f64; 4]) {
        let m = |i: usize, home: f64| um.get(i).map_or(0.0, |&v| f64::from(v) * 1e-6 - home);
        (
            std::array::from_fn(|i| m(i, self.leg_home_m)),
            std::array::from_fn(|k| m(LEGS + k, self.cable_home_m)),
        )
    }

    /// How far `um` puts the jaws outside their limits, rad (0 inside).
    fn outside_rad(&self, um: &[i32]) -> f64 {
        let (legs, cables) = self.split(um);
        let jaw = self.map.jaw_angles(&legs, &cables);
        let range: f64 = (0..2)
            .map(|j| {
                let [min, max] = self.limits.range_rad[j];
                (min - jaw[j]).max(0.0) + (jaw[j] - max).max(0.0)
            })
            .sum();
        range + (self.limits.min_gap_rad - jaw[0] - jaw[1]).max(0.0)
    }

    /// Passes a step from `before` to `after` that keeps the jaws inside their limits or
    /// brings them closer (jaws that stand outside may only come back).
    fn check(&self, before: &[i32], after: &[i32]) -> Result<(), String> {
        let was = self.outside_rad(before);
        let would = self.outside_rad(after);
        match would <= 0.0 || would < was {
            true => Ok(()),
            false => Err(format!(
                "a jaw would pass its virtual limit ({:.1} deg beyond)",
                would.to_degrees()
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate() -> LegGate {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
        let Ok((config, session)) = pcr_config::load_session(&path) else {
            panic!("the shipped session loads");
        };
        let Ok(robot) = Robot::new(config.robot.params) else {
            panic!("the shipped robot is valid");
        };
        LegGate::new(robot, &session)
    }

    #[test]
    fn the_leg_gate_passes_small_steps_near_home_warm() {
        let mut gate = gate();
        let mut legs = [5019, 5022, 5020, 5017, 5022, 5015];
        assert_eq!(gate.seed(&legs), Ok(()));
        for _ in 0..10 {
            legs[1] += 20;
            assert_eq!(gate.check(&legs), Ok(()));
        }
    }

    #[test]
    fn the_leg_gate_refuses_a_step_past_the_strain_limit_and_keeps_the_last_pass() {
        let mut gate = gate();
        gate.strain_limit = 0.005; // home bends the gripper's tubes to 0.31 %
        let mut legs = [5000; 6];
        assert_eq!(gate.seed(&legs), Ok(()));
        let mut refused = None;
        for step in 1..=100 {
            legs[1] = 5000 + 20 * step;
            if let Err(why) = gate.check(&legs) {
                refused = Some((step, why));
                break;
            }
        }
        let Some((step, why)) = refused else {
            panic!("2 mm of leg 2 bends a tube past 0.5 %");
        };
        // 0.43 % at +0.5 mm, 0.65 % at +1 mm: refused in between.
        assert!((25..=50).contains(&step), "refused at step {step}: {why}");
        assert!(why.contains("strain (limit 0.50 %)"), "{why}");
        legs[1] -= 20;
        assert_eq!(gate.check(&legs), Ok(()), "the step back passes");
    }

    #[test]
    fn the_jaw_gate_lets_jaws_outside_their_limits_only_come_back() {
        let Ok(gripper_path) = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../config/gripper-pcr.toml")
            .canonicalize()
        else {
            panic!("the shipped session exists");
        };
        let Ok((_, session)) = pcr_config::load_session(&gripper_path) else {
            panic!("the shipped session loads");
        };
        let gripper = session.teleop.gripper;
        let mut gate = JawGate {
            map: gripper.cable_map(),
            limits: gripper.jaw_limits(),
            leg_home_m: 0.005,
            cable_home_m: 0.025,
        };
        let home = [
            5000, 5000, 5000, 5000, 5000, 5000, 25000, 25000, 25000, 25000,
        ];
        gate.seed(&home);
        let moved = |d: i32| {
            let mut um = home;
            um[6] += d;
            um[7] -= d;
            um
        };
        // The shipped home has both jaws at the minimum gap: opening jaw 1 passes,
        // closing it does not, and back from a closed jaw passes.
        assert_eq!(gate.check(&home, &moved(100)), Ok(()));
        assert!(gate.check(&home, &moved(-100)).is_err());
        assert_eq!(gate.check(&moved(-100), &moved(-80)), Ok(()));
    }
}
