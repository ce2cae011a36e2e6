//! OpenIGTLink for the robot: tracker poses in (from a PLUS server relaying NDI, Claron
//! MicronTracker or OptiTrack trackers), the end-effector pose out (to 3D Slicer).
//!
//! The description, with the message layout, units, frames and what is dropped and
//! counted, is `docs/tracker.md`.
//!
//! * [`header`]: the 58-byte header, [`DeviceName`], [`Timestamp`] (32.32 fixed point),
//!   the CRC-64.
//! * [`content`]: TRANSFORM (an [`nalgebra::Isometry3`] in metres; millimetres on the
//!   wire only) and STATUS contents.
//! * [`extended`]: the version-2 body (extended header, metadata).
//! * [`codec`]: [`encode`] a message; [`Decoder`], the sans-IO stream decoder fed chunks
//!   split anywhere, with [`Counts`] of what it dropped.
//! * [`client`]: [`TrackerClient`], the tokio client of a PLUS server keeping the newest
//!   pose of each named stream and telling fresh from stale, lost and never seen.
//! * [`publisher`]: [`PosePublisher`], a server that sends TRANSFORMs to any number of
//!   clients (3D Slicer's OpenIGTLinkIF) and never blocks its caller.

pub mod client;
pub mod codec;
pub mod content;
pub mod extended;
pub mod header;
pub mod publisher;

pub use client::{
    Backoff, ClientCounts, Link, NotFresh, RelativePose, StreamState, TrackerClient,
    TrackerSettings,
};
pub use codec::{encode, Counts, Decoder, Received, StreamError, DEFAULT_MAX_BODY};
pub use content::{ContentError, EncodeError, Message, Status};
pub use extended::{Envelope, MetadataEntry};
pub use header::{DeviceName, Header, HeaderVersion, NameError, Timestamp};
pub use publisher::{PosePublisher, PublisherSettings, PublisherStats};
