//! The command line of `pcrd` and its exit codes.
// The flags' doc comments are their `--help` texts, which name config sections as they
// are written in the file (`[link]`, `[teleop]`): not links.
#![allow(rustdoc::broken_intra_doc_links)]

use std::path::PathBuf;

use clap::Parser;

use crate::sources::InputSpec;

/// Exit code: the session ended normally (script or replay finished, SIGINT or
/// SIGTERM).
pub const EXIT_OK: u8 = 0;
/// Exit code: a runtime failure (emulator, solver set-up, input device, link thread).
pub const EXIT_RUNTIME: u8 = 1;
/// Exit code: bad configuration or command line (the message names file, line, key).
pub const EXIT_CONFIG: u8 = 2;
/// Exit code: a scripted or replayed session latched a fault (link loss included) at
/// some point; the log names the first.
pub const EXIT_SESSION_FAULTED: u8 = 3;
/// Exit code: a scripted or replayed session never started: the board was not up within
/// [`crate::daemon::START_DEADLINE`] (no port, no board, a start-up refused by the gate).
pub const EXIT_SESSION_NOT_STARTED: u8 = 4;

/// The teleoperation daemon of the gripper PCR.
///
/// Exit codes: 0 the session ended (script or replay finished, SIGINT/SIGTERM: motion
/// stopped); 1 runtime failure; 2 bad configuration or command line (file, line and
/// key named); 3 a scripted or replayed session faulted or lost its link; 4 a scripted
/// or replayed session never started (the board not up within 30 s).
#[derive(Debug, Clone, Parser)]
#[command(name = "pcrd", version)]
pub struct Args {
    /// The session configuration (robot, teleop, input, link, board sections).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Serial port of the actuator board (overrides [link] port).
    #[arg(long, value_name = "PATH", conflicts_with = "emulate")]
    pub port: Option<String>,
    /// Start the emulated board in-process and connect to its pseudo-terminal.
    #[arg(long)]
    pub emulate: bool,
    /// Input source: gamepad, spacemouse, pose:[tcp:|udp:]ADDR, stdin, script:FILE,
    /// replay:FILE.mcap (the /pcr/input events of a recording on their original
    /// timing) or experiment:FILE (a playlist, enabled by [experiment]; needs
    /// [tracker] and --poses-out) (overrides [input] source).
    #[arg(long, value_name = "SOURCE")]
    pub input: Option<InputSpec>,
    /// Tick (setpoint) rate, Hz (overrides [teleop] tick_hz).
    #[arg(long, value_name = "HZ")]
    pub tick_hz: Option<f64>,
    /// Record every tick to this MCAP file (overrides [record] path).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<std::path::PathBuf>,
    /// Serve the Foxglove live view on this loopback port (`PORT` or `127.0.0.1:PORT`;
    /// overrides [live_view]).
    #[arg(long, value_name = "ADDR", value_parser = parse_live_view)]
    pub live_view: Option<u16>,
    /// Where an experiment writes its poses file (CSV: the commanded pose and the
    /// tracker's base and tip markers at each measured dwell).
    #[arg(long, value_name = "FILE.csv")]
    pub poses_out: Option<PathBuf>,
    /// Log as JSON lines instead of text (overrides [log] format).
    #[arg(long)]
    pub log_json: bool,
    /// Validate the configuration (and the script, replay or gamepad mapping its input
    /// uses) and exit.
    #[arg(long)]
    pub check_config: bool,
}

/// `PORT`, `127.0.0.1:PORT` or `localhost:PORT` (the live view is loopback only).
fn parse_live_view(text: &str) -> Result<u16, String> {
    let port = match text.rsplit_once(':') {
        Some(("127.0.0.1" | "localhost", port)) => port,
        Some((host, _)) => return Err(format!("{host}: the live view serves loopback only")),
        None => text,
    };
    port.parse()
        .map_err(|_| format!("{port}: not a port number"))
}
