//! `pcr board probe --port PATH`: opens the port, starts a session (HELLO, READY) without
//! configuring anything, listens to the board's idle telemetry for a while and says what
//! it found: firmware and protocol version, where the running configuration came from,
//! why the board last reset, its state and latched faults, and per actuator the measured
//! position with its spread (the pot's noise) over the window. Nothing moves: an
//! unconfigured board obeys no setpoints, and none are sent.

use std::io::Write;
use std::time::{Duration, Instant};

use pcr_link::message::{
    ActuatorTelemetry, BoardState, ConfigSource, FaultReport, Ready, Telemetry,
};
use pcr_link::{BoardLink, LinkError, Message};
use serde::Serialize;

use super::{actuator_name, no_board, open};
use crate::{print_report, CliError, Outcome};

/// Arguments of `pcr board probe`.
#[derive(Debug, clap::Args)]
pub(super) struct ProbeArgs {
    #[command(flatten)]
    board: super::PortArgs,
    /// How long to listen to the board's telemetry, s (0.1-60).
    #[arg(long, default_value_t = 1.0)]
    seconds: f64,
    /// Print one JSON object instead of words.
    #[arg(long)]
    json: bool,
}

/// The shortest and longest telemetry window, s.
const WINDOW_S: std::ops::RangeInclusive<f64> = 0.1..=60.0;

/// What `pcr board probe` found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProbeReport {
    /// The port probed.
    pub port: String,
    /// Firmware version, "major.minor.patch".
    pub firmware: String,
    /// Protocol version the firmware speaks.
    pub protocol_version: u8,
    /// Actuators on the board.
    pub actuator_count: u8,
    /// Why the board last reset, in words.
    pub reset_cause: String,
    /// Where the running configuration came from, in words.
    pub configuration: String,
    /// The board's state in its READY, in words.
    pub state: String,
    /// The telemetry window.
    pub telemetry: TelemetrySummary,
}

/// A window of the board's telemetry.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TelemetrySummary {
    /// Length of the window on the host's clock, s.
    pub window_s: f64,
    /// TELEMETRY frames of our session received.
    pub frames: u64,
    /// Board clock advance from the first frame to the last, ms.
    pub board_span_ms: u32,
    /// Host clock advance over the same frames, ms.
    pub host_span_ms: f64,
    /// The board's state in the last frame, in words.
    pub state: String,
    /// Latched faults in the last frame, in words.
    pub faults: String,
    /// PI ticks started late since boot (last frame).
    pub loop_overruns: u16,
    /// Longest PI tick in the window, us.
    pub loop_us_max: u16,
    /// Frames the board dropped since boot (last frame).
    pub board_rx_dropped: u16,
    /// Frames the host dropped in the window (bad COBS, CRC, length...).
    pub host_dropped: u64,
    /// Per actuator, in board order.
    pub actuators: Vec<ActuatorSummary>,
    /// Mean load-cell force per load cell, N (empty without load cells).
    pub forces_n: Vec<f64>,
}

/// One actuator over the window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ActuatorSummary {
    /// Mean measured position, mm (the board's calibration: from the retracted end).
    pub position_mm: f64,
    /// Largest minus smallest measured position, um: the pot's noise on a still rod.
    pub spread_um: f64,
    /// Largest |PI output| seen, PWM counts (0 on a braked board).
    pub max_output: u16,
}

/// Runs `pcr board probe`.
pub(super) fn run(args: &ProbeArgs) -> Result<Outcome, CliError> {
    if !WINDOW_S.contains(&args.seconds) {
        return Err(CliError::Usage(format!(
            "--seconds {} is outside {}-{} s",
            pcr_teleop::settings_error::Shown(args.seconds),
            WINDOW_S.start(),
            WINDOW_S.end()
        )));
    }
    let (mut link, ready) = match open(&args.board)? {
        Ok(opened) => opened,
        Err(error) => return no_board("board probe", &args.board.port, &error),
    };
    let window = Duration::from_secs_f64(args.seconds);
    let telemetry = match listen(&mut link, window) {
        Ok(heard) => heard.telemetry,
        Err(error) => return no_board("board probe", &args.board.port, &error),
    };
    let dropped = link.counters().decode_drops.total();
    let Some(summary) = summarize(&telemetry, window, dropped) else {
        eprintln!(
            "pcr board probe: {}: the board answered HELLO but sent no telemetry in {} s",
            args.board.port, args.seconds
        );
        return Ok(Outcome::Unsuccessful);
    };
    let report = ProbeReport {
        port: args.board.port.clone(),
        firmware: format!(
            "{}.{}.{}",
            ready.firmware_major, ready.firmware_minor, ready.firmware_patch
        ),
        protocol_version: ready.protocol_version,
        actuator_count: ready.actuator_count,
        reset_cause: pcr_teleop::text::reset_cause(ready.reset_cause),
        configuration: configuration_words(&ready),
        state: state_words(ready.state).into(),
        telemetry: summary,
    };
    print_report(args.json, &report, write_words)?;
    Ok(Outcome::Success)
}

/// What the board sent over a window: its TELEMETRY with the host's arrival times, and
/// its FAULT reports.
#[derive(Debug, Default)]
pub(super) struct Heard {
    /// TELEMETRY of our session, in order.
    pub telemetry: Vec<(Instant, Telemetry)>,
    /// FAULT reports, in order.
    pub faults: Vec<FaultReport>,
}

/// Everything the board sends over `window`.
pub(super) fn listen(link: &mut BoardLink, window: Duration) -> Result<Heard, LinkError> {
    let end = Instant::now() + window;
    let mut heard = Heard::default();
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        match link.recv(left)?.map(|frame| frame.message) {
            Some(Message::Telemetry(t)) => heard.telemetry.push((Instant::now(), t)),
            Some(Message::Fault(report)) => heard.faults.push(report),
            _ => {}
        }
    }
    Ok(heard)
}

/// The window in figures, or `None` without a frame.
fn summarize(
    samples: &[(Instant, Telemetry)],
    window: Duration,
    host_dropped: u64,
) -> Option<TelemetrySummary> {
    let (first_at, first) = samples.first()?;
    let (last_at, last) = samples.last()?;
    let count = samples.iter().map(|(_, t)| t.actuators.len()).min()?;
    let actuators = (0..count)
        .map(|i| actuator_summary(samples.iter().map(|(_, t)| &t.actuators[i])))
        .collect();
    let cells = samples.iter().map(|(_, t)| t.force_mn.len()).min()?;
    let forces_n = (0..cells)
        .map(|i| {
            let sum: f64 = samples.iter().map(|(_, t)| f64::from(t.force_mn[i])).sum();
            sum / samples.len() as f64 * 1e-3
        })
        .collect();
    Some(TelemetrySummary {
        window_s: window.as_secs_f64(),
        frames: samples.len() as u64,
        board_span_ms: last.board_time_ms.wrapping_sub(first.board_time_ms),
        host_span_ms: last_at.duration_since(*first_at).as_secs_f64() * 1e3,
        state: state_words(last.state).into(),
        faults: pcr_teleop::text::board_faults(u32::from(last.faults.0)),
        loop_overruns: last.loop_overruns,
        loop_us_max: samples.iter().map(|(_, t)| t.loop_us_max).max()?,
        board_rx_dropped: last.rx_dropped,
        host_dropped,
        actuators,
        forces_n,
    })
}

fn actuator_summary<'a>(samples: impl Iterator<Item = &'a ActuatorTelemetry>) -> ActuatorSummary {
    let (mut n, mut sum, mut low, mut high, mut max_output) = (0u32, 0.0, f64::MAX, f64::MIN, 0);
    for a in samples {
        let um = f64::from(a.position_um);
        n += 1;
        sum += um;
        low = low.min(um);
        high = high.max(um);
        max_output = max_output.max(a.output.unsigned_abs());
    }
    ActuatorSummary {
        position_mm: sum / f64::from(n.max(1)) * 1e-3,
        spread_um: (high - low).max(0.0),
        max_output,
    }
}

fn configuration_words(ready: &Ready) -> String {
    match ready.config_source {
        ConfigSource::Defaults => "the firmware's built-in defaults (nothing saved in EEPROM)",
        ConfigSource::Eeprom => "saved in EEPROM (SAVE_CONFIG)",
    }
    .into()
}

pub(super) fn state_words(state: BoardState) -> &'static str {
    match state {
        BoardState::Idle => "idle (braked, waiting for setpoints)",
        BoardState::Running => "running (closed-loop on the last setpoints)",
        BoardState::Faulted => "faulted (braked until the faults are acknowledged)",
    }
}

fn write_words(out: &mut impl Write, r: &ProbeReport) -> std::io::Result<()> {
    let t = &r.telemetry;
    writeln!(out, "board on {}", r.port)?;
    writeln!(
        out,
        "  firmware {}, protocol {}, {} actuators",
        r.firmware, r.protocol_version, r.actuator_count
    )?;
    writeln!(out, "  last reset     {}", r.reset_cause)?;
    writeln!(out, "  configuration  {}", r.configuration)?;
    writeln!(out, "  state          {}", r.state)?;
    writeln!(
        out,
        "telemetry over {:.1} s: {} frames; board clock {} ms over host {:.0} ms",
        t.window_s, t.frames, t.board_span_ms, t.host_span_ms
    )?;
    writeln!(out, "  state          {}", t.state)?;
    writeln!(out, "  faults         {}", t.faults)?;
    writeln!(
        out,
        "  control loop   {} late ticks since boot, longest tick {} us",
        t.loop_overruns, t.loop_us_max
    )?;
    writeln!(
        out,
        "  frames dropped {} by the board since boot, {} by this host",
        t.board_rx_dropped, t.host_dropped
    )?;
    writeln!(out, "  actuator   position   spread   max output")?;
    for (i, a) in t.actuators.iter().enumerate() {
        writeln!(
            out,
            "  {:<9} {:>7.3} mm {:>6.1} um {:>7}",
            actuator_name(i, r.actuator_count),
            a.position_mm,
            a.spread_um,
            a.max_output
        )?;
    }
    match t.forces_n.is_empty() {
        true => writeln!(out, "  load cells     none reported"),
        false => {
            let forces: Vec<String> = t.forces_n.iter().map(|f| format!("{f:+.2}")).collect();
            writeln!(out, "  load cells     {} N", forces.join(" "))
        }
    }
}
