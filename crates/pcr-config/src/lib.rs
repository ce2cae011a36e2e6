//! Robot and session configuration: one TOML file describes a robot (and, as the
//! project grows, the bench session around it). Files are validated on load: unknown
//! keys, missing keys, values of the wrong type and non-physical values are all errors
//! that name the file, the line and the dotted key, and a rejected file changes nothing.
//!
//! ```no_run
//! let config = pcr_config::load("config/gripper-pcr.toml")?;
//! println!("{} has {} legs", config.robot.name, config.robot.params.legs.len());
//! # Ok::<(), pcr_config::ConfigError>(())
//! ```
//!
//! Files use the units in their key names (`_mm`, `_deg`, `_gpa`); everything this crate
//! returns is SI.

pub mod board;
pub mod bounds;
mod cross;
pub mod error;
pub mod experiment;
pub mod frames;
pub mod igtl;
pub mod load_cell;
pub mod markers;
pub mod robot;
pub mod session;
pub mod source;
pub mod tracker;

use std::io::Read;
use std::path::Path;

use pcr_model::params::RobotParams;
use serde::Deserialize;

pub use error::{ConfigError, KeyError, Location};
pub use session::{load_gamepad_mapping, load_playlist, load_timeline, Session};
pub use tracker::{load_tracker_truth, parse_tracker_truth, TrackerNoise, TrackerTruth};

/// A loaded and validated configuration file.
#[derive(Debug, Clone)]
pub struct Config {
    /// The robot the file describes.
    pub robot: Robot,
    /// The daemon's bench session around it (`[teleop]`, `[board]`, ...), when the
    /// file has one; a robot-only file has `None`.
    pub session: Option<Session>,
}

/// A robot: its name and its model parameters in SI units.
#[derive(Debug, Clone)]
pub struct Robot {
    /// Short name, e.g. `gripper-pcr`.
    pub name: String,
    /// Where the numbers come from.
    pub description: String,
    /// Model parameters, validated.
    pub params: RobotParams,
    /// Where a tracker's markers sit on it (`[robot.markers]`), when given.
    pub markers: Option<markers::Markers>,
}

/// The file as written, before conversion.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    robot: robot::RobotSection,
    teleop: Option<pcr_teleop::TeleopSettings>,
    input: Option<session::InputSection>,
    link: Option<session::LinkSection>,
    board: Option<session::BoardSection>,
    log: Option<session::LogSection>,
    record: Option<session::RecordSection>,
    live_view: Option<session::LiveViewSection>,
    tracker: Option<igtl::TrackerSection>,
    pose_publisher: Option<igtl::PosePublisherSection>,
    experiment: Option<experiment::ExperimentSection>,
}

/// The largest text file (configuration, mapping, script, playlist, tracker truth) read,
/// bytes: the shipped ones are a few kilobytes; beyond this a file is not one, and a
/// device or pipe that never ends (`/dev/urandom`) is refused instead of read for ever.
pub const MAX_TEXT_FILE_BYTES: u64 = 16 << 20;

/// The text of the file at `path`, if it is UTF-8 and at most [`MAX_TEXT_FILE_BYTES`] long.
pub fn read_text(path: &Path) -> Result<String, ConfigError> {
    let failed = |source| ConfigError::Read {
        file: path.to_owned(),
        source,
    };
    let file = std::fs::File::open(path).map_err(failed)?;
    let mut text = String::new();
    file.take(MAX_TEXT_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(failed)?;
    if text.len() as u64 > MAX_TEXT_FILE_BYTES {
        return Err(failed(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "longer than {} MiB: not a text file of this project",
                MAX_TEXT_FILE_BYTES >> 20
            ),
        )));
    }
    Ok(text)
}

/// Reads and validates the configuration file at `path`.
pub fn load(path: impl AsRef<Path>) -> Result<Config, ConfigError> {
    let path = path.as_ref();
    let text = read_text(path)?;
    parse(path, &text)
}

/// Reads a configuration that must describe a bench session (what `pcrd` runs): a file
/// without `[teleop]` is an error located at the top of the file.
pub fn load_session(path: impl AsRef<Path>) -> Result<(Config, Session), ConfigError> {
    load_session_with(path, &Overrides::default())
}

/// Command-line values that replace the file's before anything is validated, so that
/// every bound and cross-section check holds for the values the session runs with.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Overrides {
    /// `[teleop] tick_hz` (`pcrd --tick-hz`).
    pub tick_hz: Option<f64>,
}

/// [`load_session`] with `overrides` applied to the file's values first; an error they
/// cause is reported at the key it concerns, like any other.
pub fn load_session_with(
    path: impl AsRef<Path>,
    overrides: &Overrides,
) -> Result<(Config, Session), ConfigError> {
    let path = path.as_ref();
    let text = read_text(path)?;
    let mut config = parse_with(path, &text, overrides)?;
    match config.session.take() {
        Some(session) => Ok((config, session)),
        None => Err(error::locate(
            path,
            &text,
            KeyError::new(
                "teleop",
                "missing section [teleop]: this file describes only a robot, not a session",
            ),
        )),
    }
}

/// Validates configuration `text`; `path` is only used to name the file in errors.
pub fn parse(path: &Path, text: &str) -> Result<Config, ConfigError> {
    parse_with(path, text, &Overrides::default())
}

fn parse_with(path: &Path, text: &str, overrides: &Overrides) -> Result<Config, ConfigError> {
    let mut file: ConfigFile =
        toml::from_str(text).map_err(|e| error::from_toml(path, text, &e))?;
    if let (Some(teleop), Some(hz)) = (file.teleop.as_mut(), overrides.tick_hz) {
        teleop.tick_hz = hz;
    }
    let located = |e| error::locate(path, text, e);
    let params = file.robot.to_params().map_err(located)?;
    let markers = match &file.robot.markers {
        Some(section) => Some(section.to_markers().map_err(located)?),
        None => None,
    };
    let session = session::SessionSections {
        teleop: file.teleop,
        input: file.input,
        link: file.link,
        board: file.board,
        log: file.log,
        record: file.record,
        live_view: file.live_view,
        tracker: file.tracker,
        pose_publisher: file.pose_publisher,
        experiment: file.experiment,
    }
    .into_session(path, text, &file.robot.actuation)?;
    Ok(Config {
        robot: Robot {
            name: file.robot.name,
            description: file.robot.description,
            params,
            markers,
        },
        session,
    })
}
