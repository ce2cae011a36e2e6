//! `pcr board check-wiring --config SESSION --port PATH`: is each actuator's motor and pot
//! wired as `[[board.actuators]]` says?
//!
//! The board is configured from the session with every actuator switched off, no cable
//! following its leg, and monitors made for the check: at most [`MAX_DUTY`] (about
//! 3.4 mm/s on an L12), a stall after [`STALL_TIME_MS`] at [`STALL_DUTY`], a tracking
//! fault [`TRACKING_TIME_MS`] after the error passes twice the step. Then each leg, and
//! each jaw's two cables in opposition, is switched on alone and stepped `--step-mm` from
//! where it stands at 1 mm/s, held, brought back when it went the right way, braked and
//! switched off again. Each step waits for the operator's Enter on stdin (the end of
//! input stops the check: nothing more moves), and a leg is stepped only if the robot
//! still solves, within the strain limit, with that leg three steps either way: a swapped
//! or reversed motor moves a rod at most about that far before the board stops it (0.8 mm
//! for a 0.3 mm step on the emulated board), and such a rod is left where it stopped. The
//! verdicts are `pcr_bringup::wiring`'s.

use std::io::{BufRead, Write};
use std::ops::RangeInclusive;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use pcr_bringup::wiring::{self, Observation, Step, StepVerdict, WiringKeys};
use pcr_bringup::{actuator_name, LEGS};
use pcr_config::frames::{actuator_configs, board_config, positioning_configs};
use pcr_config::Session;
use pcr_link::message::{
    ActuatorConfig, BoardState, FaultAck, Faults, PositioningConfig, Setpoints, Telemetry,
    NO_LEADER,
};
use pcr_link::{BoardLink, LinkError, Message};
use pcr_model::Robot;
use serde::Serialize;

use super::probe::{listen, Heard};
use super::{no_board, open, positions, selection};
use crate::{print_report, CliError, Outcome};

/// Arguments of `pcr board check-wiring`.
#[derive(Debug, clap::Args)]
pub(super) struct CheckWiringArgs {
    /// The bench session whose `[board]` wiring is checked (config/*.toml).
    #[arg(long)]
    config: PathBuf,
    #[command(flatten)]
    board: super::PortArgs,
    /// How far each actuator is stepped, mm (0.1-1).
    #[arg(long, default_value_t = 0.3)]
    step_mm: f64,
    /// Check only these actuators: leg1-leg6, cable1-cable4 (a cable checks its jaw's
    /// pair); all by default.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Print one JSON object instead of words.
    #[arg(long)]
    json: bool,
}

/// The steps the check may take, mm.
const STEP_MM: RangeInclusive<f64> = 0.1..=1.0;
/// Speed of a step, um/s.
const SPEED_UM_S: f64 = 1000.0;
/// Hold after the ramp, for the loop to settle, s.
const HOLD_S: f64 = 0.8;
/// Between SETPOINTS (25 Hz, well inside the board's watchdog).
const PERIOD: Duration = Duration::from_millis(40);
/// Listening for where the actuators stand, before and after each step.
const SETTLE: Duration = Duration::from_millis(300);
/// Answer time for each CONFIG frame.
const COMMAND_TIMEOUT: Duration = Duration::from_millis(200);
/// Largest PWM duty of a checked actuator (of 4095).
pub const MAX_DUTY: u16 = 1600;
/// PWM duty at or above which a rod that does not move is a stall.
pub const STALL_DUTY: u16 = 1200;
/// How long a stall lasts before the board faults, ms.
pub const STALL_TIME_MS: u16 = 150;
/// How long the tracking error may exceed twice the step before the board faults, ms.
pub const TRACKING_TIME_MS: u16 = 100;
/// A leg is stepped only if the robot solves within the strain limit this many steps
/// either way (a reversed motor runs the rod past its step before the board stops it).
const STRAIN_MARGIN_STEPS: f64 = 3.0;
/// Pot moves up to this are noise, um (averaged pots read a still rod to ~+-15 um).
const NOISE_UM: i32 = 40;

/// What `pcr board check-wiring` found.
#[derive(Debug, Serialize)]
struct WiringReport {
    /// The port checked.
    port: String,
    /// The steps taken (or refused), in order.
    steps: Vec<StepReport>,
    /// The step the operator stopped before (end of input), if any.
    stopped_before: Option<String>,
    /// A fault the board reported before anything moved, in words.
    board_fault: Option<String>,
    /// Every step taken was correct and none was refused or left out.
    correct: bool,
}

/// One step of the check.
#[derive(Debug, Serialize)]
struct StepReport {
    /// What was stepped, e.g. "leg 2" or "cables 1 and 2".
    step: String,
    /// Why the step was not taken (strain, a robot that does not solve).
    refused: Option<String>,
    /// The verdicts, when taken.
    verdict: Option<StepVerdict>,
    /// The verdicts in words.
    lines: Vec<String>,
}

/// Runs `pcr board check-wiring`.
pub(super) fn run(args: &CheckWiringArgs) -> Result<Outcome, CliError> {
    if !STEP_MM.contains(&args.step_mm) {
        return Err(CliError::Usage(format!(
            "--step-mm {} is outside {}-{} mm",
            pcr_teleop::settings_error::Shown(args.step_mm),
            STEP_MM.start(),
            STEP_MM.end()
        )));
    }
    let selected = selection(&args.only)?;
    let (config, session) = pcr_config::load_session(&args.config)?;
    let robot = Robot::new(config.robot.params).map_err(|e| CliError::Usage(e.to_string()))?;
    let (mut link, _) = match open(&args.board)? {
        Ok(opened) => opened,
        Err(error) => return no_board("board check-wiring", &args.board.port, &error),
    };
    let check = Check::new(&session, robot, (args.step_mm * 1e3).round() as i32);
    let mut stdin = std::io::stdin().lock();
    let report = match check.run(&mut link, &selected, &args.board.port, &mut stdin) {
        Ok(report) => report,
        Err(error) => return no_board("board check-wiring", &args.board.port, &error),
    };
    print_report(args.json, &report, |out, r| {
        for step in &r.steps {
            for line in step.refused.iter().chain(&step.lines) {
                writeln!(out, "{line}")?;
            }
        }
        for line in r.board_fault.iter().chain(&r.stopped_before) {
            writeln!(out, "{line}")?;
        }
        match r.correct {
            true => writeln!(out, "wiring: every actuator checked is wired as configured"),
            false => writeln!(out, "wiring: NOT as configured, or not all checked (above)"),
        }
    })?;
    Ok(match report.correct {
        true => Outcome::Success,
        false => Outcome::Unsuccessful,
    })
}

/// The check's fixed parts: how the board is configured, the robot for the strain gate.
struct Check {
    /// CONFIG_ACTUATOR per actuator, enabled, with the check's monitors.
    enabled: Vec<ActuatorConfig>,
    /// Board section's CONFIG_BOARD.
    board: pcr_link::message::BoardConfig,
    /// CONFIG_POSITIONING with no leaders.
    positioning: Vec<PositioningConfig>,
    /// The wiring keys, for the words.
    keys: Vec<WiringKeys>,
    /// Strokes, um.
    strokes_um: Vec<i32>,
    step_um: i32,
    robot: Robot,
    strain_limit: f64,
    leg_home_m: f64,
}

impl Check {
    fn new(session: &Session, robot: Robot, step_um: i32) -> Self {
        let board = &session.board;
        let enabled: Vec<ActuatorConfig> = actuator_configs(board, &session.teleop.actuators)
            .into_iter()
            .map(|c| monitored(c, step_um))
            .collect();
        let positioning = positioning_configs(board, &session.teleop.gripper.cable_legs)
            .into_iter()
            .map(|p| PositioningConfig {
                follows: NO_LEADER,
                ..p
            })
            .collect();
        let keys = board
            .actuators
            .iter()
            .map(|w| WiringKeys {
                motor: w.motor,
                adc_channel: w.adc_channel,
                reverse_motor: w.reverse_motor,
            })
            .collect();
        Self {
            strokes_um: enabled.iter().map(|c| c.stroke_max_um).collect(),
            enabled,
            board: board_config(board),
            positioning,
            keys,
            step_um,
            robot,
            strain_limit: session.teleop.gate.strain_limit,
            leg_home_m: session.teleop.actuators.leg_home_mm * 1e-3,
        }
    }

    fn run(
        &self,
        link: &mut BoardLink,
        selected: &[usize],
        port: &str,
        operator: &mut impl BufRead,
    ) -> Result<WiringReport, LinkError> {
        let switched_off: Vec<ActuatorConfig> =
            self.enabled.iter().map(|c| switched(*c, false)).collect();
        link.configure(
            self.board,
            &switched_off,
            &self.positioning,
            COMMAND_TIMEOUT,
        )?;
        let mut report = WiringReport {
            port: port.to_string(),
            steps: Vec::new(),
            stopped_before: None,
            board_fault: None,
            correct: false,
        };
        let mut measured = match standing(link)? {
            Standing::At(positions) => positions,
            Standing::Faulted(words) => {
                report.board_fault = Some(words);
                return Ok(report);
            }
        };
        for step in wiring::plan(selected, &measured, &self.strokes_um, self.step_um) {
            if let Some(refused) = self.strain_refusal(&measured, &step) {
                report.steps.push(StepReport {
                    step: step.name(),
                    refused: Some(refused),
                    verdict: None,
                    lines: vec![],
                });
                continue;
            }
            eprintln!(
                "{}: press Enter to step it (end of input stops; nothing else moves)",
                step.name()
            );
            let mut line = String::new();
            if operator.read_line(&mut line).unwrap_or(0) == 0 {
                report.stopped_before =
                    Some(format!("stopped before {}: end of input", step.name()));
                break;
            }
            let verdict = self.take(link, &step, &measured)?;
            let mut lines = wiring::explain(&step, &verdict, &self.keys);
            if !verdict.is_correct() {
                lines.push(format!(
                    "{}: left where it stopped, not driven back (fix the wiring first)",
                    step.name()
                ));
            }
            report.steps.push(StepReport {
                step: step.name(),
                refused: None,
                verdict: Some(verdict),
                lines,
            });
            measured = match standing(link)? {
                Standing::At(positions) => positions,
                Standing::Faulted(words) => {
                    report.board_fault = Some(words);
                    break;
                }
            };
        }
        report.correct = report.stopped_before.is_none()
            && report.board_fault.is_none()
            && report
                .steps
                .iter()
                .all(|s| s.verdict.as_ref().is_some_and(StepVerdict::is_correct));
        Ok(report)
    }

    /// Takes `step` from `measured`: switch its actuators on, ramp, hold, brake, judge;
    /// back when correct; clear a fault; switch them off.
    fn take(
        &self,
        link: &mut BoardLink,
        step: &Step,
        measured: &[i32],
    ) -> Result<StepVerdict, LinkError> {
        self.switch(link, step, true)?;
        let driven = drive(link, measured, step)?;
        let verdict = wiring::judge(step, &driven.observation, NOISE_UM);
        if verdict.is_correct() && !driven.faulted {
            let mut reached = measured.to_vec();
            for &(i, d) in &step.moves {
                reached[i] += d;
            }
            let back = Step {
                moves: step.moves.iter().map(|&(i, d)| (i, -d)).collect(),
            };
            drive(link, &reached, &back)?;
        }
        if driven.faulted {
            let ack = Message::FaultAck(FaultAck {
                clear_mask: Faults::ALL,
            });
            link.command(&ack, COMMAND_TIMEOUT)?;
        }
        self.switch(link, step, false)?;
        Ok(verdict)
    }

    fn switch(&self, link: &mut BoardLink, step: &Step, on: bool) -> Result<(), LinkError> {
        for &(i, _) in &step.moves {
            let config = switched(self.enabled[i], on);
            link.command(&Message::ConfigActuator(config), COMMAND_TIMEOUT)?;
        }
        Ok(())
    }

    /// Why `step` may not be taken: a leg whose step, three times over either way, bends a
    /// tube past the strain limit or leaves a robot that does not solve.
    fn strain_refusal(&self, measured: &[i32], step: &Step) -> Option<String> {
        let legs: Vec<(usize, i32)> = step
            .moves
            .iter()
            .copied()
            .filter(|(i, _)| *i < LEGS)
            .collect();
        if legs.is_empty() {
            return None;
        }
        let q: Vec<f64> = measured[..LEGS]
            .iter()
            .map(|&um| f64::from(um) * 1e-6 - self.leg_home_m)
            .collect();
        for sign in [1.0, -1.0] {
            let mut moved = q.clone();
            for &(i, d) in &legs {
                moved[i] += sign * STRAIN_MARGIN_STEPS * f64::from(d) * 1e-6;
            }
            let strain = pcr_model::scenario::cold_forward(&self.robot, &moved)
                .ok()
                .map(|(state, _)| self.robot.strains(&state).into_iter().fold(0.0, f64::max));
            match strain {
                Some(s) if s <= self.strain_limit => {}
                Some(s) => {
                    return Some(format!(
                        "{}: not stepped: {:.0} steps of it would bend a tube to {:.2} % (limit {:.2} %)",
                        step.name(),
                        STRAIN_MARGIN_STEPS,
                        s * 100.0,
                        self.strain_limit * 100.0
                    ))
                }
                None => {
                    return Some(format!(
                        "{}: not stepped: the robot does not solve with it {:.0} steps away",
                        step.name(),
                        STRAIN_MARGIN_STEPS
                    ))
                }
            }
        }
        None
    }
}

/// `c` with the check's monitors: capped duty, quick stall and tracking faults.
fn monitored(c: ActuatorConfig, step_um: i32) -> ActuatorConfig {
    let max_duty = c.max_duty.min(MAX_DUTY);
    ActuatorConfig {
        max_duty,
        min_duty: c.min_duty.min(max_duty),
        stall_duty: c.stall_duty.min(STALL_DUTY),
        stall_time_ms: c.stall_time_ms.min(STALL_TIME_MS),
        tracking_limit_um: c
            .tracking_limit_um
            .min(u16::try_from(2 * step_um).unwrap_or(u16::MAX)),
        tracking_time_ms: c.tracking_time_ms.min(TRACKING_TIME_MS),
        ..c
    }
}

/// `c` switched on or off (its other flags kept).
fn switched(c: ActuatorConfig, on: bool) -> ActuatorConfig {
    let flags = match on {
        true => c.flags | ActuatorConfig::FLAG_ENABLED,
        false => c.flags & !ActuatorConfig::FLAG_ENABLED,
    };
    ActuatorConfig { flags, ..c }
}

/// Where the actuators stand, or the fault the board has latched.
enum Standing {
    At(Vec<i32>),
    Faulted(String),
}

fn standing(link: &mut BoardLink) -> Result<Standing, LinkError> {
    let heard = listen(link, SETTLE)?;
    let Some((_, last)) = heard.telemetry.last() else {
        return Err(LinkError::Lost(pcr_link::session::Loss::Silent(SETTLE)));
    };
    if last.state == BoardState::Faulted {
        return Ok(Standing::Faulted(fault_words(last, &heard)));
    }
    Ok(Standing::At(positions(last)))
}

/// The board's latched fault in words, with the actuators its FAULT reports named.
fn fault_words(last: &Telemetry, heard: &Heard) -> String {
    let mask = heard.faults.iter().fold(0u16, |m, r| m | r.actuator_mask);
    let actuators: Vec<String> = (0..16)
        .filter(|b| mask & (1 << b) != 0)
        .map(actuator_name)
        .collect();
    format!(
        "the board reports a fault before anything moved: {}{}: fix it first (`pcr board probe` shows the board)",
        pcr_teleop::text::board_faults(u32::from(last.faults.0)),
        match actuators.is_empty() {
            true => String::new(),
            false => format!(" on {}", actuators.join(", ")),
        }
    )
}

/// What one drive saw.
struct Driven {
    observation: Observation,
    faulted: bool,
}

/// Drives `step` from the targets `from_um` (every other actuator held there) at
/// [`SPEED_UM_S`], holds [`HOLD_S`], brakes, and reports how far every pot moved; stops
/// at the first fault.
fn drive(link: &mut BoardLink, from_um: &[i32], step: &Step) -> Result<Driven, LinkError> {
    let longest = step.moves.iter().map(|(_, d)| d.abs()).max().unwrap_or(0);
    let end_s = f64::from(longest) / SPEED_UM_S + HOLD_S;
    let start = Instant::now();
    let mut last = None;
    let mut stalled = Vec::new();
    let mut faulted = false;
    while start.elapsed().as_secs_f64() < end_s && !faulted {
        let t = start.elapsed().as_secs_f64();
        let mut target_um = from_um.to_vec();
        for &(i, d) in &step.moves {
            target_um[i] = wiring::ramp(from_um[i], d, SPEED_UM_S, t);
        }
        link.send(&Message::Setpoints(Setpoints { target_um }))?;
        let heard = listen(link, PERIOD)?;
        faulted |= !heard.faults.is_empty();
        for (_, t) in heard.telemetry {
            faulted |= t.state == BoardState::Faulted;
            stalled.extend((0..16).filter(|b| t.stall_mask & (1 << b) != 0));
            last = Some(t);
        }
    }
    // Braked (the watchdog would fault a running board left without SETPOINTS), the rod
    // coasts a little: read where it stops.
    link.send(&Message::Brake)?;
    let heard = listen(link, SETTLE)?;
    let last = heard.telemetry.into_iter().last().map(|(_, t)| t).or(last);
    let moved_um = last.map_or_else(
        || vec![0; from_um.len()],
        |t| {
            positions(&t)
                .iter()
                .zip(from_um)
                .map(|(now, was)| now - was)
                .collect()
        },
    );
    stalled.sort_unstable();
    stalled.dedup();
    Ok(Driven {
        observation: Observation { moved_um, stalled },
        faulted,
    })
}
