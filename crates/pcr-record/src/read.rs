//! Reading a recording back into this crate's message types: one channel's messages
//! (for replay and for checks of what a session recorded) and the session metadata.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::records::Record;
use serde::de::DeserializeOwned;

use crate::channel::Message;
use crate::error::RecordError;
use crate::recorder::SESSION_METADATA;
use crate::scan::RecordingBytes;

/// Every message on `M`'s channel in `path`, in file (recording) order.
///
/// A truncated file gives the messages before its damage, as [`crate::summarize`]
/// reads it. A file without the channel is [`RecordError::MissingChannel`]; a message
/// that is not `M`'s JSON is [`RecordError::BadMessage`].
pub fn read_messages<M: Message + DeserializeOwned>(path: &Path) -> Result<Vec<M>, RecordError> {
    let file = RecordingBytes::read(path)?;
    let topic = M::CHANNEL.topic();
    let mut channel = None;
    let mut messages = Vec::new();
    file.scan(|record| {
        match record {
            Record::Channel(c) if c.topic == topic => channel = Some(c.id),
            Record::Message { header, data } if Some(header.channel_id) == channel => {
                let message =
                    serde_json::from_slice(&data).map_err(|e| RecordError::BadMessage {
                        path: path.to_path_buf(),
                        topic,
                        sequence: header.sequence,
                        reason: e.to_string(),
                    })?;
                messages.push(message);
            }
            _ => {}
        }
        Ok(())
    })?;
    if channel.is_none() {
        return Err(RecordError::MissingChannel {
            path: path.to_path_buf(),
            topic,
        });
    }
    Ok(messages)
}

/// The session's key/values (the `pcr.session` metadata record), empty when the file
/// has none.
pub fn read_session(path: &Path) -> Result<BTreeMap<String, String>, RecordError> {
    let file = RecordingBytes::read(path)?;
    let mut session = BTreeMap::new();
    file.scan(|record| {
        if let Record::Metadata(m) = record {
            if m.name == SESSION_METADATA {
                session = m.metadata;
            }
        }
        Ok(())
    })?;
    Ok(session)
}
