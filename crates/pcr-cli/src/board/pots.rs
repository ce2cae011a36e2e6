//! `pcr calibrate pots --config SESSION --port PATH --rods-free`: the counts of each
//! actuator's pot at both end stops, written into the session's `[[board.actuators]]`.
//!
//! Each selected actuator in turn is switched on alone in count space
//! (`pcr_bringup::pots`) at a duty capped by `--duty-percent`, with the board's stall
//! monitor set to stop it [`STALL_TIME_MS`] after it stops moving, and driven, only while
//! the operator holds a key ([`super::key`]), to its retracted end, to its extended end and
//! back to the middle. A release brakes at once (BRAKE every tick until a fresh press);
//! the end of input, Ctrl-C or `q` stops the tool and writes nothing. Any fault but the
//! stall at an end stops the tool too.
//!
//! An end stop is a full stroke away: on the assembled robot a leg at either end of its
//! stroke bends the tubes past their strain limit (gripper-pcr: 2.2 % with one leg fully
//! out, no equilibrium with one fully in), so the tool runs only on rods that are free to
//! move, the operator saying so with `--rods-free`.

use std::io::Write;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::time::Duration;

use pcr_bringup::pots::{self, CountSpace, End, PotCalibration, PotEnds, UM_PER_COUNT};
use pcr_bringup::{actuator_name, LEGS};
use pcr_config::frames::{actuator_configs, board_config, positioning_configs};
use pcr_config::Session;
use pcr_link::message::{
    ActuatorConfig, FaultAck, Faults, PositioningConfig, Setpoints, Telemetry, NO_LEADER,
};
use pcr_link::{BoardLink, LinkError, Message};
use serde::Serialize;

use super::key::{HeldKey, Holding};
use super::probe::listen;
use super::{next_telemetry, no_board, open, positions, selection};
use crate::{print_report, CliError, Outcome};

/// Arguments of `pcr calibrate pots`.
#[derive(Debug, clap::Args)]
pub struct CalibratePotsArgs {
    /// The bench session whose `[[board.actuators]]` calibrations are measured.
    #[arg(long)]
    config: PathBuf,
    #[command(flatten)]
    board: super::PortArgs,
    /// The operator's word that every rod calibrated may run its full stroke: the legs
    /// unclamped from the platform (or the actuators off the robot), the jaw cables
    /// unhooked. Required.
    #[arg(long)]
    rods_free: bool,
    /// Calibrate only these actuators: leg1-leg6, cable1-cable4; all by default.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// The duty cap while driving, percent of full PWM (20-60; about 3 mm/s at 35 on an
    /// L12 100:1).
    #[arg(long, default_value_t = 35.0)]
    duty_percent: f64,
    /// Write the calibrations into the session file (comments and layout are kept; the
    /// new file is validated before it replaces the old one). Only when every actuator
    /// selected was calibrated.
    #[arg(long)]
    write: bool,
    /// Print one JSON object instead of words.
    #[arg(long)]
    json: bool,
}

/// The duty caps the tool accepts, percent.
const DUTY_PERCENT: RangeInclusive<f64> = 20.0..=60.0;
/// Between SETPOINTS while driving (25 Hz, well inside the board's watchdog).
const PERIOD: Duration = Duration::from_millis(40);
/// Listening for where a braked rod came to rest.
const SETTLE: Duration = Duration::from_millis(300);
/// Answer time for each CONFIG frame.
const COMMAND_TIMEOUT: Duration = Duration::from_millis(200);
/// How long a driven rod may stand still before the board calls it stalled, ms.
pub const STALL_TIME_MS: u16 = 300;
/// Less than this many counts of motion within [`STALL_TIME_MS`] is standing still.
const STALL_COUNTS: i32 = 4;
/// The slowest a rod may run, mm/s: an end not reached in a stroke at this speed (of
/// driving, not counting the time released) was not found.
const SLOWEST_MM_S: f64 = 0.5;
/// Within this many counts of the middle, the rod is back.
const MIDDLE_COUNTS: f64 = 3.0;

/// What `pcr calibrate pots` found.
#[derive(Debug, Serialize)]
struct PotsReport {
    /// The port.
    port: String,
    /// Per actuator, in the order calibrated.
    actuators: Vec<ActuatorReport>,
    /// Why the tool stopped before the end, in words.
    stopped: Option<String>,
    /// The session file was rewritten.
    written: bool,
}

/// One actuator's calibration.
#[derive(Debug, Serialize)]
struct ActuatorReport {
    /// "leg 2", "cable 1".
    actuator: String,
    /// Its entry in `[[board.actuators]]`, 1-based.
    entry: usize,
    /// Its pot's mean counts at the end stops, when both were found.
    ends: Option<PotEnds>,
    /// The calibration in the file before.
    previous: PotCalibration,
    /// The calibration measured.
    calibration: Option<PotCalibration>,
    /// Why it was not calibrated, in words.
    problem: Option<String>,
}

/// Runs `pcr calibrate pots`.
pub fn run(args: &CalibratePotsArgs) -> Result<Outcome, CliError> {
    if !DUTY_PERCENT.contains(&args.duty_percent) {
        return Err(CliError::Usage(format!(
            "--duty-percent {} is outside {}-{}",
            pcr_teleop::settings_error::Shown(args.duty_percent),
            DUTY_PERCENT.start(),
            DUTY_PERCENT.end()
        )));
    }
    if !args.rods_free {
        return Err(CliError::Usage(
            "pcr calibrate pots drives each rod to both ends of its stroke: on the assembled robot that bends the tubes past their strain limit. Unclamp the legs from the platform and unhook the jaw cables, then say so with --rods-free".into(),
        ));
    }
    let selected = selection(&args.only)?;
    let (_, session) = pcr_config::load_session(&args.config)?;
    let (mut link, _) = match open(&args.board)? {
        Ok(opened) => opened,
        Err(error) => return no_board("calibrate pots", &args.board.port, &error),
    };
    let duty = (args.duty_percent / 100.0 * 4095.0).round() as u16;
    let bench = Bench::new(&session, duty);
    let mut key = HeldKey::start(Holding::AnyKey);
    let report = match bench.calibrate(&mut link, &selected, &args.board.port, &mut key) {
        Ok(report) => report,
        Err(error) => {
            let _ = link.send(&Message::Brake);
            return no_board("calibrate pots", &args.board.port, &error);
        }
    };
    drop(key);
    finish(args, report)
}

/// Writes (when asked and complete), prints, and picks the exit code.
fn finish(args: &CalibratePotsArgs, mut report: PotsReport) -> Result<Outcome, CliError> {
    let complete =
        report.stopped.is_none() && report.actuators.iter().all(|a| a.calibration.is_some());
    if args.write && complete {
        let points: Vec<(usize, PotCalibration)> = report
            .actuators
            .iter()
            .filter_map(|a| a.calibration.map(|c| (a.entry - 1, c)))
            .collect();
        write_back(&args.config, &points)?;
        report.written = true;
    }
    print_report(args.json, &report, |out, r| {
        for a in &r.actuators {
            match (&a.calibration, &a.problem) {
                (Some(c), _) => writeln!(
                    out,
                    "{} ([[board.actuators]] entry {}): adc_a = {}, um_a = {}, adc_b = {}, um_b = {} (was {}, {}, {}, {})",
                    a.actuator, a.entry, c.adc_a, c.um_a, c.adc_b, c.um_b,
                    a.previous.adc_a, a.previous.um_a, a.previous.adc_b, a.previous.um_b
                )?,
                (None, Some(problem)) => writeln!(out, "{problem}")?,
                (None, None) => {}
            }
        }
        if let Some(line) = &r.stopped {
            writeln!(out, "{line}")?;
        }
        match (r.written, complete) {
            (true, _) => writeln!(out, "wrote {}", args.config.display()),
            (false, true) => writeln!(
                out,
                "pots: every actuator calibrated (--write puts them into the session)"
            ),
            (false, false) => writeln!(out, "pots: NOT all calibrated (above); nothing written"),
        }
    })?;
    Ok(match complete {
        true => Outcome::Success,
        false => Outcome::Unsuccessful,
    })
}

/// The session's board configuration, and the count-space drive made from it.
struct Bench {
    /// CONFIG_ACTUATOR per actuator as the session has it (enabled).
    session: Vec<ActuatorConfig>,
    /// CONFIG_BOARD.
    board: pcr_link::message::BoardConfig,
    /// CONFIG_POSITIONING with no leaders.
    positioning: Vec<PositioningConfig>,
    /// The actuators' strokes between their end stops, um.
    stroke_um: Vec<i32>,
    /// The duty cap, PWM counts.
    duty: u16,
}

/// How one drive ended.
enum Drive {
    /// The rod stopped at the end stop: the pot's mean counts there.
    Reached(f64),
    /// A fault other than the end's stall, or no end within reach: in words.
    Failed(String),
    /// The operator stopped (end of input): in words.
    Stopped(String),
}

impl Bench {
    fn new(session: &Session, duty: u16) -> Self {
        let board = &session.board;
        let positioning = positioning_configs(board, &session.teleop.gripper.cable_legs)
            .into_iter()
            .map(|p| PositioningConfig {
                follows: NO_LEADER,
                ..p
            })
            .collect();
        let stroke_um = (0..board.actuators.len())
            .map(|i| {
                let tuning = if i < LEGS { &board.leg } else { &board.cable };
                (tuning.actuator_stroke_mm * 1e3).round() as i32
            })
            .collect();
        Self {
            session: actuator_configs(board, &session.teleop.actuators),
            board: board_config(board),
            positioning,
            stroke_um,
            duty,
        }
    }

    fn calibrate(
        &self,
        link: &mut BoardLink,
        selected: &[usize],
        port: &str,
        key: &mut HeldKey,
    ) -> Result<PotsReport, LinkError> {
        let off: Vec<ActuatorConfig> = self.session.iter().map(|c| switched_off(*c)).collect();
        link.configure(self.board, &off, &self.positioning, COMMAND_TIMEOUT)?;
        let mut report = PotsReport {
            port: port.to_string(),
            actuators: Vec::new(),
            stopped: None,
            written: false,
        };
        for &i in selected.iter().filter(|&&i| i < self.session.len()) {
            let (entry, stopped) = self.calibrate_one(link, i, key)?;
            report.actuators.push(entry);
            if stopped.is_some() {
                report.stopped = stopped;
                break;
            }
        }
        Ok(report)
    }

    /// Calibrates actuator `i`: both ends, then back to the middle; switched off after.
    /// The second value says why the whole tool stops, if it does.
    fn calibrate_one(
        &self,
        link: &mut BoardLink,
        i: usize,
        key: &mut HeldKey,
    ) -> Result<(ActuatorReport, Option<String>), LinkError> {
        let c = self.session[i];
        let name = actuator_name(i);
        let space = CountSpace::of_calibration(c.adc_a, c.um_a, c.adc_b, c.um_b);
        let mut report = ActuatorReport {
            actuator: name.clone(),
            entry: i + 1,
            ends: None,
            previous: PotCalibration {
                adc_a: c.adc_a,
                um_a: c.um_a,
                adc_b: c.adc_b,
                um_b: c.um_b,
            },
            calibration: None,
            problem: None,
        };
        link.command(
            &Message::ConfigActuator(self.counting(i, space)),
            COMMAND_TIMEOUT,
        )?;
        eprintln!(
            "{name}: hold a key (space) to drive it to its retracted end, its extended end and back to the middle; release to brake, q or Ctrl-C to quit"
        );
        let mut counts = [0.0; 2];
        let mut stopped = None;
        for (slot, end) in [End::Retracted, End::Extended].into_iter().enumerate() {
            match self.drive_to_end(link, i, space, end, key)? {
                Drive::Reached(at) => counts[slot] = at,
                Drive::Failed(why) => {
                    report.problem = Some(format!("{name}: {why}; not calibrated"));
                    stopped = Some(format!("stopped after {name}: {why}"));
                    break;
                }
                Drive::Stopped(why) => {
                    stopped = Some(format!("stopped during {name}: {why}; nothing written"));
                    break;
                }
            }
        }
        if report.problem.is_none() && stopped.is_none() {
            let ends = PotEnds {
                retracted_counts: counts[0],
                extended_counts: counts[1],
            };
            report.ends = Some(ends);
            match ends.calibration(space, self.stroke_um[i], c.pot_margin_counts) {
                Ok(calibration) => report.calibration = Some(calibration),
                Err(problem) => report.problem = Some(pots::explain(&name, &problem)),
            }
            let middle = (ends.retracted_counts + ends.extended_counts) / 2.0;
            if let Drive::Stopped(why) | Drive::Failed(why) =
                self.drive_to_middle(link, i, space, middle, key)?
            {
                stopped = Some(format!(
                    "stopped while {name} went back to the middle: {why}"
                ));
            }
        }
        link.command(&Message::ConfigActuator(switched_off(c)), COMMAND_TIMEOUT)?;
        Ok((report, stopped))
    }

    /// CONFIG_ACTUATOR of actuator `i` in count space: switched on, the duty capped, a
    /// proportional loop that saturates at the cap with the target a lead away, the stall
    /// monitor stopping a rod that stands still, the tracking monitor one that runs away.
    fn counting(&self, i: usize, space: CountSpace) -> ActuatorConfig {
        let c = self.session[i];
        let (adc_a, um_a, adc_b, um_b) = space.points();
        let lead_um = pots::LEAD_COUNTS * UM_PER_COUNT;
        ActuatorConfig {
            flags: c.flags | ActuatorConfig::FLAG_ENABLED,
            adc_a,
            um_a,
            adc_b,
            um_b,
            stroke_min_um: -250_000,
            stroke_max_um: 250_000,
            kp_per_mm: 1.0,
            ki_per_mm_s: 0.0,
            integral_limit: 0.0,
            max_duty: self.duty,
            min_duty: c.min_duty.min(self.duty),
            tracking_limit_um: u16::try_from(3 * lead_um).unwrap_or(u16::MAX),
            tracking_time_ms: 1000,
            stall_duty: self.duty / 4 * 3,
            stall_um: u16::try_from(STALL_COUNTS * UM_PER_COUNT).unwrap_or(u16::MAX),
            stall_time_ms: STALL_TIME_MS,
            max_step_um: u16::try_from(2 * lead_um).unwrap_or(u16::MAX),
            ..c
        }
    }

    /// Drives actuator `i` toward `end` while the key is held, until the board's stall
    /// monitor stops it there.
    fn drive_to_end(
        &self,
        link: &mut BoardLink,
        i: usize,
        space: CountSpace,
        end: End,
        key: &mut HeldKey,
    ) -> Result<Drive, LinkError> {
        let mut at = standing(link)?;
        let limit_s = f64::from(self.stroke_um[i]) * 1e-3 / SLOWEST_MM_S;
        let mut driven_s = 0.0;
        loop {
            if key.ended() {
                return brake_stopped(link);
            }
            if !key.engaged() {
                at = hold_braked(link, key)?;
                continue;
            }
            let mut targets = positions(&at);
            targets[i] = end.target_um(at.actuators[i].position_um);
            link.send(&Message::Setpoints(Setpoints { target_um: targets }))?;
            let (last, faulted) = next_telemetry(link, PERIOD)?;
            at = last;
            driven_s += PERIOD.as_secs_f64();
            if faulted {
                return self.fault_at_end(link, i, space, key);
            }
            if driven_s > limit_s {
                link.send(&Message::Brake)?;
                return Ok(Drive::Failed(format!(
                    "no {} end stop within {:.0} s of driving (a rod slower than {SLOWEST_MM_S} mm/s, or a pot that does not follow it)",
                    end.name(),
                    limit_s
                )));
            }
        }
    }

    /// After a fault while driving `i`: its stall is the end stop (the counts where it
    /// rests, the fault cleared); any other fault is a failure in words.
    fn fault_at_end(
        &self,
        link: &mut BoardLink,
        i: usize,
        space: CountSpace,
        key: &mut HeldKey,
    ) -> Result<Drive, LinkError> {
        let heard = listen(link, SETTLE)?;
        let Some((_, last)) = heard.telemetry.last() else {
            return Err(LinkError::Lost(pcr_link::session::Loss::Silent(SETTLE)));
        };
        let only_stall = last.faults == Faults::STALL && last.stall_mask == 1 << i;
        if !only_stall {
            let words = pcr_teleop::text::board_faults(u32::from(last.faults.0));
            let hint = match last.faults.contains(Faults::SENSOR) {
                true => format!(
                    ": the pot read within `pot_margin_counts = {}` of a rail, an open wiper or reference wire, or a pot whose span reaches the rail at this end (adjust its mounting)",
                    self.session[i].pot_margin_counts
                ),
                false => String::new(),
            };
            key.stop();
            return Ok(Drive::Failed(format!(
                "the board faulted ({words}) before an end stop{hint}"
            )));
        }
        let readings: Vec<f64> = heard
            .telemetry
            .iter()
            .map(|(_, t)| f64::from(t.actuators[i].position_um))
            .collect();
        let mean_um = readings.iter().sum::<f64>() / readings.len() as f64;
        let ack = Message::FaultAck(FaultAck {
            clear_mask: Faults::ALL,
        });
        link.command(&ack, COMMAND_TIMEOUT)?;
        Ok(Drive::Reached(space.counts(mean_um)))
    }

    /// Drives actuator `i` back to `middle` counts while the key is held, then brakes.
    fn drive_to_middle(
        &self,
        link: &mut BoardLink,
        i: usize,
        space: CountSpace,
        middle: f64,
        key: &mut HeldKey,
    ) -> Result<Drive, LinkError> {
        let goal_um = space.position_um(middle);
        let mut at = standing(link)?;
        let limit_s = f64::from(self.stroke_um[i]) * 1e-3 / SLOWEST_MM_S;
        let mut driven_s = 0.0;
        loop {
            let now_um = at.actuators[i].position_um;
            if (space.counts(f64::from(now_um)) - middle).abs() <= MIDDLE_COUNTS {
                link.send(&Message::Brake)?;
                return Ok(Drive::Reached(middle));
            }
            if key.ended() {
                return brake_stopped(link);
            }
            if !key.engaged() {
                at = hold_braked(link, key)?;
                continue;
            }
            let toward = match goal_um > now_um {
                true => End::Extended,
                false => End::Retracted,
            };
            let lead = toward.target_um(now_um);
            let mut targets = positions(&at);
            targets[i] = match toward {
                End::Extended => lead.min(goal_um),
                End::Retracted => lead.max(goal_um),
            };
            link.send(&Message::Setpoints(Setpoints { target_um: targets }))?;
            let (last, faulted) = next_telemetry(link, PERIOD)?;
            at = last;
            driven_s += PERIOD.as_secs_f64();
            if faulted || driven_s > limit_s {
                link.send(&Message::Brake)?;
                key.stop();
                let words = pcr_teleop::text::board_faults(u32::from(at.faults.0));
                return Ok(Drive::Failed(format!("not back in the middle ({words})")));
            }
        }
    }
}

/// Brakes for one period while the key is up; the telemetry that came.
fn hold_braked(link: &mut BoardLink, key: &mut HeldKey) -> Result<Telemetry, LinkError> {
    link.send(&Message::Brake)?;
    key.wait(PERIOD);
    Ok(next_telemetry(link, PERIOD)?.0)
}

/// Brakes for good: the operator ended the input.
fn brake_stopped(link: &mut BoardLink) -> Result<Drive, LinkError> {
    link.send(&Message::Brake)?;
    Ok(Drive::Stopped("end of input (or q, Ctrl-C)".into()))
}

/// Where the actuators stand now (the newest telemetry of a period).
fn standing(link: &mut BoardLink) -> Result<Telemetry, LinkError> {
    Ok(next_telemetry(link, PERIOD)?.0)
}

fn switched_off(c: ActuatorConfig) -> ActuatorConfig {
    ActuatorConfig {
        flags: c.flags & !ActuatorConfig::FLAG_ENABLED,
        ..c
    }
}

/// Sets `adc_a`, `um_a`, `adc_b`, `um_b` of each `[[board.actuators]]` entry (0-based)
/// in place, keeping every other byte of the file.
fn write_back(path: &Path, points: &[(usize, PotCalibration)]) -> Result<(), CliError> {
    crate::config_edit::rewrite(path, |document, name| {
        let entries = document
            .get_mut("board")
            .and_then(|b| b.get_mut("actuators"))
            .and_then(toml_edit::Item::as_array_of_tables_mut)
            .ok_or_else(|| CliError::Usage(format!("{name}: no [[board.actuators]] entries")))?;
        for &(entry, c) in points {
            let table = entries.get_mut(entry).ok_or_else(|| {
                CliError::Usage(format!(
                    "{name}: no [[board.actuators]] entry {}",
                    entry + 1
                ))
            })?;
            for (key, value) in [
                ("adc_a", i64::from(c.adc_a)),
                ("um_a", i64::from(c.um_a)),
                ("adc_b", i64::from(c.adc_b)),
                ("um_b", i64::from(c.um_b)),
            ] {
                crate::config_edit::set_value(table, key, toml_edit::Value::from(value));
            }
        }
        Ok(())
    })
}
