//! `pcr board`: bring-up tools that talk to the actuator board directly, without `pcrd`
//! (issue 13).
//!
//! - `probe` says what board is on a port, moving nothing ([`probe`]).
//! - `check-wiring` steps each leg, then each jaw's cable pair, a little, one at a time
//!   and each only after the operator presses Enter, and says whether the intended pot
//!   moved, the intended way, and no other ([`wiring`]; the verdicts are
//!   `pcr_bringup::wiring`'s).
//! - `jog` moves one leg or one jaw's cable pair while a direction key is held, or a
//!   gamepad's or a SpaceMouse's deadman ([`jog`], the devices in [`operator`]).
//! - `pcr calibrate pots` drives each actuator, while the operator holds a key, to both
//!   end stops and measures its pot there ([`pots`], the enabling key in [`key`]).

mod jog;
mod key;
mod operator;
mod pots;
mod probe;
mod wiring;

use std::time::{Duration, Instant};

use pcr_link::message::{BoardState, Ready, Telemetry};
use pcr_link::{BoardLink, LinkError, LinkSettings};

/// Arguments of `pcr board`.
#[derive(Debug, clap::Args)]
pub struct BoardArgs {
    #[command(subcommand)]
    action: BoardAction,
}

#[derive(Debug, clap::Subcommand)]
enum BoardAction {
    /// Say what board is on a port: firmware, configuration source, reset cause, and a
    /// window of its telemetry in words. Sends no setpoints.
    Probe(probe::ProbeArgs),
    /// Check that each actuator's motor and pot are wired as the session's
    /// `[[board.actuators]]` say: each leg, then each jaw's two cables in opposition, is
    /// stepped a little after the operator presses Enter, with every other actuator off.
    CheckWiring(wiring::CheckWiringArgs),
    /// Move one leg, or one jaw's cable pair, at a capped speed while a direction key is
    /// held (+ out, - in), or a gamepad's or SpaceMouse's deadman (`--input`), through the
    /// session's strain, stability, stroke and jaw limits.
    Jog(jog::JogArgs),
}

pub use pots::CalibratePotsArgs;

/// Runs `pcr calibrate pots` (a board tool, named at the top level as the lab's
/// calibration step).
pub fn calibrate_pots(args: &CalibratePotsArgs) -> Result<crate::Outcome, crate::CliError> {
    pots::run(args)
}

/// Runs `pcr board`.
pub fn run(args: &BoardArgs) -> Result<crate::Outcome, crate::CliError> {
    match &args.action {
        BoardAction::Probe(probe_args) => probe::run(probe_args),
        BoardAction::CheckWiring(check_args) => wiring::run(check_args),
        BoardAction::Jog(jog_args) => jog::run(jog_args),
    }
}

/// Actuator `i` of a board with `count`: legs 1-6 then jaw cables 1-4 on the gripper
/// PCR's 10-actuator board, "actuator N" on any other.
fn actuator_name(i: usize, count: u8) -> String {
    match usize::from(count) == pcr_bringup::ACTUATORS {
        true => pcr_bringup::actuator_name(i),
        false => format!("actuator {}", i + 1),
    }
}

/// Where the board is and how to open it: the arguments every board tool shares.
#[derive(Debug, clap::Args)]
pub(super) struct PortArgs {
    /// The board's serial port or pseudo-terminal (e.g. /dev/ttyACM0, or the path
    /// `pcr emulate` prints).
    #[arg(long)]
    port: String,
    /// UART baud rate (ignored by pseudo-terminals).
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// After opening, wait this long for the boot READY of a board that resets on open
    /// (an Arduino Mega's bootloader takes about 2 s), ms.
    #[arg(long, default_value_t = 2000)]
    reset_grace_ms: u64,
}

/// Opens the board on `args.port` and starts a session. A port that cannot be a board (a
/// missing path, `/dev/null`) is bad input; one that opens but does not answer as a
/// board is the inner error, for [`no_board`].
fn open(args: &PortArgs) -> Result<Result<(BoardLink, Ready), LinkError>, crate::CliError> {
    let settings = LinkSettings {
        baud_rate: args.baud,
        reset_grace: Duration::from_millis(args.reset_grace_ms.min(10_000)),
        ..LinkSettings::default()
    };
    match BoardLink::open(&args.port, &settings) {
        Ok(opened) => Ok(Ok(opened)),
        Err(LinkError::Open { source }) => {
            Err(crate::CliError::Usage(format!("{}: {source}", args.port)))
        }
        Err(other) => Ok(Err(other)),
    }
}

/// A board that did not behave, said on stderr: `pcr COMMAND` exits 1.
fn no_board(
    command: &str,
    port: &str,
    error: &LinkError,
) -> Result<crate::Outcome, crate::CliError> {
    eprintln!("pcr {command}: {port}: {error}");
    Ok(crate::Outcome::Unsuccessful)
}

/// The actuators named by `--only` (all when empty).
pub(super) fn selection(only: &[String]) -> Result<Vec<usize>, crate::CliError> {
    if only.is_empty() {
        return Ok((0..pcr_bringup::ACTUATORS).collect());
    }
    only.iter()
        .map(|name| {
            (0..pcr_bringup::ACTUATORS)
                .find(|&i| pcr_bringup::actuator_name(i).replace(' ', "") == name.trim())
                .ok_or_else(|| {
                    crate::CliError::Usage(format!(
                        "--only {name}: not an actuator (leg1-leg6, cable1-cable4)"
                    ))
                })
        })
        .collect()
}

/// Longest wait for telemetry while driving.
const TELEMETRY_TIMEOUT: Duration = Duration::from_millis(300);

/// The newest telemetry within `period` (waiting up to [`TELEMETRY_TIMEOUT`] for one), and
/// whether the board has a fault (latched, or reported meanwhile); a board silent that
/// long is lost.
fn next_telemetry(link: &mut BoardLink, period: Duration) -> Result<(Telemetry, bool), LinkError> {
    let started = Instant::now();
    let mut heard = probe::listen(link, period)?;
    while heard.telemetry.is_empty() && started.elapsed() < TELEMETRY_TIMEOUT {
        heard = probe::listen(link, period)?;
    }
    let new_fault = !heard.faults.is_empty();
    match heard.telemetry.pop() {
        Some((_, last)) => {
            let faulted = new_fault || last.state == BoardState::Faulted;
            Ok((last, faulted))
        }
        None => Err(LinkError::Lost(pcr_link::session::Loss::Silent(
            TELEMETRY_TIMEOUT,
        ))),
    }
}

/// Every actuator's measured position in `t`, um.
fn positions(t: &Telemetry) -> Vec<i32> {
    t.actuators.iter().map(|a| a.position_um).collect()
}
