//! MCAP recording of the teleoperation daemon's ticks, summary and recovery of
//! recordings, and the Foxglove live view.
//!
//! The daemon converts its values into the [`messages`] types (and draws the robot
//! with [`scene::RobotView`]) and hands them to a [`Recorder`], which never blocks the
//! tick: a writer thread writes them to an MCAP file, every channel JSON with a JSON
//! Schema derived from the types, and publishes the same bytes to the live view. The
//! `pcr record` tools call [`summarize`] and [`recover`]; [`read_messages`] reads a
//! channel back (the daemon's replay). See `API.md`.

pub mod channel;
mod error;
mod live;
pub mod messages;
mod read;
mod recorder;
mod recover;
mod scan;
pub mod scene;
mod schema;
pub mod subprotocol;
mod summary;
pub mod wellknown;

pub use channel::{Channel, Message};
pub use error::RecordError;
pub use live::{LiveViewConfig, LOOPBACK};
pub use messages::Stamp;
pub use read::{read_messages, read_session};
pub use recorder::{FailureProbe, RecordStats, Recorder, RecorderConfig, SESSION_METADATA};
pub use recover::{recover, RecoveryReport};
pub use summary::{summarize, ChannelSummary, RecordingSummary, TickRange};
