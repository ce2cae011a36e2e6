//! The daemon's sections of a configuration file: everything around the robot that a
//! lab bench session needs (`[teleop]`, `[input]`, `[link]`, `[board]`, `[log]`,
//! `[record]`, `[live_view]`, and the OpenIGTLink sections `[tracker]` and
//! `[pose_publisher]` of [`crate::igtl`]).
//!
//! The teleoperation settings are pcr-teleop's own serde structs; this module adds the
//! sections that belong to the daemon's edges (serial link, board calibration, input
//! devices, logging, recording, live view) and locates every `validate()` error at its key in the file.

use std::path::{Path, PathBuf};

use pcr_teleop::input::gamepad::GamepadMapping;
use pcr_teleop::input::playlist::Playlist;
use pcr_teleop::input::pose_stream::PoseStreamSettings;
use pcr_teleop::input::script::Timeline;
use pcr_teleop::input::spacemouse::SpaceMouseSettings;
use pcr_teleop::settings_error::SettingsError;
use pcr_teleop::TeleopSettings;
use serde::Deserialize;

pub use crate::board::{ActuatorTuning, ActuatorWiring, BoardSection, ACTUATORS};
use crate::bounds::{
    int_in, BAUD, COMMAND_TIMEOUT_MS, FLUSH_INTERVAL_MS, HELLO_INTERVAL_MS, LIVE_VIEW_PORT_MIN,
    QUEUE_CAPACITY_MAX, READY_TIMEOUT_MAX_MS, RECONNECT_MS, RESET_GRACE_MAX_MS, SILENT_LOSS_MS,
};
use crate::cross::Sections;
use crate::error::{self, ConfigError, KeyError};
use crate::experiment::{ExperimentHold, ExperimentSection};
use crate::igtl::{
    check_distinct, PosePublisherConfig, PosePublisherSection, TrackerConfig, TrackerSection,
};
use crate::robot::ActuationSection;

/// `[input]`: which source drives the robot and how each device maps.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSection {
    /// The source when the command line gives none: `gamepad`, `spacemouse`,
    /// `pose:ADDR`, `stdin` or `script:FILE`. Default `gamepad`.
    pub source: Option<String>,
    /// Gamepad mapping file, relative to this file (a separate file so that labs swap
    /// controllers without touching the robot).
    pub gamepad_mapping: Option<PathBuf>,
    /// `[input.spacemouse]`.
    #[serde(default)]
    pub spacemouse: SpaceMouseSettings,
    /// `[input.pose_stream]`.
    #[serde(default)]
    pub pose_stream: PoseStreamSettings,
    /// spacenavd's socket; `$SPNAV_SOCKET` or `/var/run/spnav.sock` when absent.
    pub spacenav_socket: Option<PathBuf>,
}

/// `[link]`: serial port and the timing of handshake and reconnects.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSection {
    /// Serial device, e.g. `/dev/ttyACM0` (the command line's `--port` wins).
    pub port: Option<String>,
    /// UART rate. Default 115200.
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// After opening, wait this long for the READY of a board that resets on open
    /// (the Mega's bootloader after the DTR pulse) before sending HELLO, ms. Default 2000.
    #[serde(default = "default_reset_grace_ms")]
    pub reset_grace_ms: u64,
    /// HELLO retry period, ms. Default 250.
    #[serde(default = "default_hello_interval_ms")]
    pub hello_interval_ms: u64,
    /// Give up waiting for READY after this long, ms. Default 5000.
    #[serde(default = "default_ready_timeout_ms")]
    pub ready_timeout_ms: u64,
    /// Wait this long for the ACK of a CONFIG frame before resending that frame (and only
    /// it), ms. Default 100 (a CONFIG and its ACK take under 20 ms at 115200 baud; a
    /// resend costs nothing but a counted retry, an ACK of an earlier try still counts).
    #[serde(default = "default_command_timeout_ms")]
    pub command_timeout_ms: u64,
    /// First reconnect delay after a loss, ms; doubled after each failure. Default 250.
    #[serde(default = "default_reconnect_min_ms")]
    pub reconnect_min_ms: u64,
    /// Longest reconnect delay, ms. Default 4000.
    #[serde(default = "default_reconnect_max_ms")]
    pub reconnect_max_ms: u64,
    /// Link-loss detection for a port that stays open but goes silent: no valid frame at
    /// all from the board for this long (from the moment the link came up, whether or not
    /// a frame ever arrives) means the link is lost, ms. Default 400 (an unplugged port is
    /// an I/O error, seen at once; stale telemetry, a fault of the core, latches after
    /// `telemetry_timeout_ms` first).
    #[serde(default = "default_silent_loss_ms")]
    pub silent_loss_ms: u64,
}

fn default_baud() -> u32 {
    115_200
}
fn default_reset_grace_ms() -> u64 {
    2000
}
fn default_hello_interval_ms() -> u64 {
    250
}
fn default_ready_timeout_ms() -> u64 {
    5000
}
fn default_command_timeout_ms() -> u64 {
    100
}
fn default_reconnect_min_ms() -> u64 {
    250
}
fn default_reconnect_max_ms() -> u64 {
    4000
}
fn default_silent_loss_ms() -> u64 {
    400
}

impl Default for LinkSection {
    fn default() -> Self {
        Self {
            port: None,
            baud: default_baud(),
            reset_grace_ms: default_reset_grace_ms(),
            hello_interval_ms: default_hello_interval_ms(),
            ready_timeout_ms: default_ready_timeout_ms(),
            command_timeout_ms: default_command_timeout_ms(),
            reconnect_min_ms: default_reconnect_min_ms(),
            reconnect_max_ms: default_reconnect_max_ms(),
            silent_loss_ms: default_silent_loss_ms(),
        }
    }
}

impl LinkSection {
    /// Every key within its bound ([`crate::bounds`]); those that depend on the tick
    /// rate or the board are [`crate::cross`]'s.
    fn validate(&self) -> Result<(), KeyError> {
        let grace = saturating(self.reset_grace_ms);
        let reconnect_min = saturating(self.reconnect_min_ms);
        let rules = [
            ("baud", i64::from(self.baud), BAUD, "the Mega's UART rates"),
            (
                "reset_grace_ms",
                grace,
                (0, RESET_GRACE_MAX_MS),
                "the bootloader runs 1-2 s",
            ),
            (
                "hello_interval_ms",
                saturating(self.hello_interval_ms),
                HELLO_INTERVAL_MS,
                "at least a frame time, at most a second",
            ),
            (
                "ready_timeout_ms",
                saturating(self.ready_timeout_ms),
                (grace.saturating_add(1), READY_TIMEOUT_MAX_MS),
                "longer than reset_grace_ms, at most 30 s",
            ),
            (
                "command_timeout_ms",
                saturating(self.command_timeout_ms),
                COMMAND_TIMEOUT_MS,
                "a board answers CONFIG within a frame time",
            ),
            (
                "reconnect_min_ms",
                reconnect_min,
                RECONNECT_MS,
                "reconnect delays in 10 ms..=60 s",
            ),
            (
                "reconnect_max_ms",
                saturating(self.reconnect_max_ms),
                (reconnect_min, RECONNECT_MS.1),
                "from reconnect_min_ms to 60 s",
            ),
            (
                "silent_loss_ms",
                saturating(self.silent_loss_ms),
                SILENT_LOSS_MS,
                "a silent link is declared lost within 0.5 s; 0 would declare every link lost",
            ),
        ];
        for (name, value, range, why) in rules {
            int_in(&format!("link.{name}"), value, range, why)?;
        }
        Ok(())
    }
}

/// A `u64` key as `i64`, saturating (every bound is far below `i64::MAX`).
fn saturating(value: u64) -> i64 {
    i64::try_from(value).unwrap_or(i64::MAX)
}

/// `[record]`: the MCAP recording of every tick.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordSection {
    /// File to record to (relative to the working directory; `--record` wins).
    /// Default: no recording.
    pub path: Option<PathBuf>,
    /// How often the recording is flushed, ms. Default 1000.
    #[serde(default = "default_flush_interval_ms")]
    pub flush_interval_ms: u64,
    /// Messages that may wait for the writer before new ones are dropped (and
    /// counted). Default 4096 (several seconds of ticks).
    #[serde(default = "default_queue_capacity")]
    pub queue_capacity: usize,
}

fn default_flush_interval_ms() -> u64 {
    1000
}
fn default_queue_capacity() -> usize {
    4096
}

impl Default for RecordSection {
    fn default() -> Self {
        Self {
            path: None,
            flush_interval_ms: default_flush_interval_ms(),
            queue_capacity: default_queue_capacity(),
        }
    }
}

impl RecordSection {
    fn validate(&self) -> Result<(), KeyError> {
        int_in(
            "record.flush_interval_ms",
            saturating(self.flush_interval_ms),
            FLUSH_INTERVAL_MS,
            "10 ms to a minute of ticks per flush",
        )?;
        int_in(
            "record.queue_capacity",
            i64::try_from(self.queue_capacity).unwrap_or(i64::MAX),
            (1, QUEUE_CAPACITY_MAX),
            "at least one message, at most several minutes of ticks in memory",
        )
    }
}

/// `[live_view]`: the Foxglove WebSocket server on loopback (off by default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveViewSection {
    /// Serve the live view. Default false (`--live-view` turns it on).
    #[serde(default)]
    pub enabled: bool,
    /// TCP port on 127.0.0.1. Default 8765 (Foxglove's).
    #[serde(default = "default_live_view_port")]
    pub port: u16,
}

fn default_live_view_port() -> u16 {
    8765
}

impl LiveViewSection {
    fn validate(&self) -> Result<(), KeyError> {
        int_in(
            "live_view.port",
            i64::from(self.port),
            (LIVE_VIEW_PORT_MIN, i64::from(u16::MAX)),
            "ports below 1024 need root",
        )
    }
}

impl Default for LiveViewSection {
    fn default() -> Self {
        Self {
            enabled: false,
            port: default_live_view_port(),
        }
    }
}

/// `[log]`: tracing output.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogSection {
    /// `text` or `json`. Default `text`.
    #[serde(default)]
    pub format: LogFormat,
    /// An `EnvFilter` directive such as `info` or `pcrd=debug` (`RUST_LOG` wins).
    /// Default `info`.
    #[serde(default = "default_filter")]
    pub filter: String,
}

fn default_filter() -> String {
    "info".to_owned()
}

impl Default for LogSection {
    fn default() -> Self {
        Self {
            format: LogFormat::default(),
            filter: default_filter(),
        }
    }
}

/// How log lines are written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogFormat {
    /// Human-readable lines.
    #[default]
    Text,
    /// One JSON object per line.
    Json,
}

/// The daemon's sections, validated. The gamepad mapping file is read only when a
/// session's input needs it ([`Session::load_gamepad`]): a scripted session runs
/// without it.
#[derive(Debug, Clone)]
pub struct Session {
    /// The teleoperation core's settings.
    pub teleop: TeleopSettings,
    /// Input devices.
    pub input: InputSection,
    /// The file `input.gamepad_mapping` names, relative to the configuration's directory.
    pub gamepad_mapping_file: Option<PathBuf>,
    /// The gamepad mapping once [`Session::load_gamepad`] has read it; None before and
    /// when the configuration names no mapping file.
    pub gamepad: Option<GamepadMapping>,
    /// The serial link.
    pub link: LinkSection,
    /// What to configure on the board.
    pub board: BoardSection,
    /// Logging.
    pub log: LogSection,
    /// Recording.
    pub record: RecordSection,
    /// Live view.
    pub live_view: LiveViewSection,
    /// The optical tracker to read and record, when `[tracker]` is enabled.
    pub tracker: Option<TrackerConfig>,
    /// The end-effector pose publisher for 3D Slicer, when `[pose_publisher]` is enabled.
    pub pose_publisher: Option<PosePublisherConfig>,
    /// What enables an experiment's playlist (`[experiment]`).
    pub experiment: ExperimentHold,
}

/// Turns a pcr-teleop [`SettingsError`] from the section at `section` into a
/// [`KeyError`] at its key's path there ([`SettingsError::path`]), which locates it at
/// the key where it is written, else at the nearest table written (a key left at its
/// default).
pub fn settings_key_error(section: &str, error: &SettingsError) -> KeyError {
    KeyError::new(&join(section, &error.path()), error.problem.clone())
}

/// The daemon's sections as written; `teleop` and `board` are required together.
#[derive(Debug, Clone)]
pub(crate) struct SessionSections {
    pub(crate) teleop: Option<TeleopSettings>,
    pub(crate) input: Option<InputSection>,
    pub(crate) link: Option<LinkSection>,
    pub(crate) board: Option<BoardSection>,
    pub(crate) log: Option<LogSection>,
    pub(crate) record: Option<RecordSection>,
    pub(crate) live_view: Option<LiveViewSection>,
    pub(crate) tracker: Option<TrackerSection>,
    pub(crate) pose_publisher: Option<PosePublisherSection>,
    pub(crate) experiment: Option<ExperimentSection>,
}

/// `section.rest`, or `rest` for the top level.
fn join(section: &str, rest: &str) -> String {
    if section.is_empty() {
        rest.to_owned()
    } else {
        format!("{section}.{rest}")
    }
}

impl SessionSections {
    /// Validates every section and resolves the gamepad mapping file relative to `path`
    /// (read later, by [`Session::load_gamepad`]). A file without `[teleop]` describes
    /// only a robot: `None`.
    pub(crate) fn into_session(
        self,
        path: &Path,
        text: &str,
        robot: &ActuationSection,
    ) -> Result<Option<Session>, ConfigError> {
        let located = |e| error::locate(path, text, e);
        let Some(teleop) = self.teleop else {
            let stray = [
                ("input", self.input.is_some()),
                ("link", self.link.is_some()),
                ("board", self.board.is_some()),
                ("log", self.log.is_some()),
                ("record", self.record.is_some()),
                ("live_view", self.live_view.is_some()),
                ("tracker", self.tracker.is_some()),
                ("pose_publisher", self.pose_publisher.is_some()),
                ("experiment", self.experiment.is_some()),
            ];
            return match stray.iter().find(|(_, present)| *present) {
                Some((key, _)) => Err(located(KeyError::new(
                    key,
                    "a session section needs a [teleop] section in the same file",
                ))),
                None => Ok(None),
            };
        };
        teleop
            .validate()
            .map_err(|e| located(settings_key_error("teleop", &e)))?;
        let board = self.board.ok_or_else(|| {
            located(KeyError::new(
                "board",
                "missing section [board] (the board calibration pcrd sends after each handshake)",
            ))
        })?;
        let input = self.input.unwrap_or_default();
        input
            .spacemouse
            .validate()
            .map_err(|e| located(settings_key_error("input.spacemouse", &e)))?;
        input
            .pose_stream
            .validate()
            .map_err(|e| located(settings_key_error("input.pose_stream", &e)))?;
        let link = self.link.unwrap_or_default();
        link.validate().map_err(located)?;
        board.validate().map_err(located)?;
        let record = self.record.unwrap_or_default();
        record.validate().map_err(located)?;
        let live_view = self.live_view.unwrap_or_default();
        live_view.validate().map_err(located)?;
        let tracker = match self.tracker {
            Some(section) => section.into_config().map_err(located)?,
            None => None,
        };
        let pose_publisher = match self.pose_publisher {
            Some(section) => section.into_config().map_err(located)?,
            None => None,
        };
        check_distinct(tracker.as_ref(), pose_publisher.as_ref()).map_err(located)?;
        let experiment = self
            .experiment
            .unwrap_or_default()
            .into_hold()
            .map_err(located)?;
        Sections {
            teleop: &teleop,
            link: &link,
            board: &board,
            robot,
        }
        .check()
        .map_err(located)?;
        let gamepad_mapping_file = input.gamepad_mapping.as_ref().map(|f| relative_to(path, f));
        Ok(Some(Session {
            teleop,
            input,
            gamepad_mapping_file,
            gamepad: None,
            link,
            board,
            log: self.log.unwrap_or_default(),
            record,
            live_view,
            tracker,
            pose_publisher,
            experiment,
        }))
    }
}

impl Session {
    /// Reads and validates the gamepad mapping file into [`Session::gamepad`], for a
    /// session whose input is the gamepad (live or replayed); leaves it None when the
    /// configuration names no file. An error names the mapping file, line and key.
    pub fn load_gamepad(&mut self) -> Result<(), ConfigError> {
        if let Some(file) = &self.gamepad_mapping_file {
            self.gamepad = Some(load_gamepad_mapping(file)?);
        }
        Ok(())
    }
}

/// `file` as seen from the directory of the configuration at `config`.
pub fn relative_to(config: &Path, file: &Path) -> PathBuf {
    match config.parent() {
        Some(dir) if file.is_relative() => dir.join(file),
        _ => file.to_owned(),
    }
}

/// Reads and validates a gamepad mapping file.
pub fn load_gamepad_mapping(path: impl AsRef<Path>) -> Result<GamepadMapping, ConfigError> {
    let path = path.as_ref();
    let text = crate::read_text(path)?;
    let mapping: GamepadMapping =
        toml::from_str(&text).map_err(|e| error::from_toml(path, &text, &e))?;
    mapping
        .validate()
        .map_err(|e| error::locate(path, &text, settings_key_error("", &e)))?;
    Ok(mapping)
}

/// Reads and validates a scripted session (timeline) file.
pub fn load_timeline(path: impl AsRef<Path>) -> Result<Timeline, ConfigError> {
    let path = path.as_ref();
    let text = crate::read_text(path)?;
    let timeline: Timeline =
        toml::from_str(&text).map_err(|e| error::from_toml(path, &text, &e))?;
    timeline.validate().map_err(|e| {
        let located = match (e.key.strip_prefix("step"), failing_step(&timeline)) {
            (Some(rest), Some(index)) => KeyError::new(&format!("step[{index}]{rest}"), e.problem),
            _ => settings_key_error("", &e),
        };
        error::locate(path, &text, located)
    })?;
    Ok(timeline)
}

/// Reads and validates an experiment's playlist file.
pub fn load_playlist(path: impl AsRef<Path>) -> Result<Playlist, ConfigError> {
    let path = path.as_ref();
    let text = crate::read_text(path)?;
    let playlist: Playlist =
        toml::from_str(&text).map_err(|e| error::from_toml(path, &text, &e))?;
    playlist.validate().map_err(|e| {
        let located = match (e.key.strip_prefix("pose"), playlist.failing_pose()) {
            (Some(rest), Some(index)) if !rest.is_empty() => {
                KeyError::new(&format!("pose[{index}]{rest}"), e.problem)
            }
            _ => settings_key_error("", &e),
        };
        error::locate(path, &text, located)
    })?;
    Ok(playlist)
}

/// The step a timeline's `validate()` error is about: the first one whose inclusion
/// makes the timeline invalid (the steps are checked in order, each against the one
/// before), None when every step is valid (the error is then about `end_s`).
fn failing_step(timeline: &Timeline) -> Option<usize> {
    (0..timeline.steps.len()).find(|&last| {
        let prefix = Timeline {
            end_s: f64::MAX,
            steps: timeline.steps[..=last].to_vec(),
        };
        prefix.validate().is_err()
    })
}
