//! The error of every fallible operation of this crate.

use std::path::PathBuf;

/// What went wrong while recording, reading or recovering a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// A file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP library refused a record or failed to write it.
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// Writing the recording failed (a full disk, a removed drive): the file named, and
    /// the OS error when there is one ("No space left on device").
    #[error("{}: {}", path.display(), cause(source))]
    Write {
        /// The file.
        path: PathBuf,
        /// The MCAP writer's error (the OS error inside it).
        source: mcap::McapError,
    },
    /// The file does not start like an MCAP file: nothing to summarize or recover.
    #[error("{}: not an MCAP file", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// `recover` was asked to overwrite its input.
    #[error("{}: recovery must write a new file, not its input", path.display())]
    RecoverInPlace {
        /// The file.
        path: PathBuf,
    },
    /// The recording has no channel with this topic (not a pcrd recording, or one
    /// that never had the channel).
    #[error("{}: no `{topic}` channel", path.display())]
    MissingChannel {
        /// The file.
        path: PathBuf,
        /// The topic looked for.
        topic: &'static str,
    },
    /// A message is not the JSON its channel's schema describes.
    #[error("{}: `{topic}` message {sequence}: {reason}", path.display())]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// Its channel's topic.
        topic: &'static str,
        /// The message's MCAP sequence number.
        sequence: u32,
        /// What is wrong with it.
        reason: String,
    },
    /// The live-view server could not start or register a channel.
    #[error("live view: {0}")]
    LiveView(String),
    /// The writer thread could not be started or panicked.
    #[error("the recorder's writer thread failed: {0}")]
    Writer(String),
}

/// The OS error inside an MCAP I/O error (whose own text does not include it).
fn cause(error: &mcap::McapError) -> String {
    match error {
        mcap::McapError::Io(e) => format!("write failed: {e}"),
        other => other.to_string(),
    }
}

impl RecordError {
    /// An I/O error on `path`.
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}
