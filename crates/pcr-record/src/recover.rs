//! `recover`: rewrites a truncated recording (no summary or footer, e.g. after a crash)
//! into a complete one, keeping every message that was completely written.
//!
//! The recorder finishes a chunk about once a second, so a crash loses at most the
//! chunk that was open: its messages are compressed into a stream that was never
//! finished.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use mcap::records::{MessageHeader, Record};
use serde::Serialize;

use crate::error::RecordError;
use crate::recorder::PROFILE;
use crate::scan::RecordingBytes;

/// What a recovery kept.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecoveryReport {
    /// Messages copied.
    pub messages: u64,
    /// Messages of channels never declared before them (cannot be decoded; dropped).
    pub orphan_messages: u64,
    /// Why reading of the input stopped before its end (`None`: the input was whole).
    pub damage: Option<String>,
}

/// Copies every readable schema, channel, metadata record and message of `input` into a
/// new, complete recording at `output` (which must not be `input`).
pub fn recover(input: &Path, output: &Path) -> Result<RecoveryReport, RecordError> {
    let recording = RecordingBytes::read(input)?;
    if same_file(input, output) {
        return Err(RecordError::RecoverInPlace {
            path: output.to_path_buf(),
        });
    }
    let file = File::create(output).map_err(|e| RecordError::io(output, e))?;
    let writer = mcap::WriteOptions::new()
        .profile(PROFILE)
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .create(BufWriter::new(file))?;
    let mut copy = Copy {
        writer,
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        messages: 0,
        orphan_messages: 0,
    };
    let damage = recording.scan(|record| copy.add(record))?;
    copy.writer.finish()?;
    copy.writer
        .into_inner()
        .into_inner()
        .map_err(|e| RecordError::io(output, e.into_error()))?
        .sync_all()
        .map_err(|e| RecordError::io(output, e))?;
    Ok(RecoveryReport {
        messages: copy.messages,
        orphan_messages: copy.orphan_messages,
        damage,
    })
}

/// Whether `output` exists and is `input` (the input exists: it was just read).
fn same_file(input: &Path, output: &Path) -> bool {
    match (input.canonicalize(), output.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// The output being written, with the input's schema and channel ids mapped to its own.
struct Copy {
    writer: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<u16, u16>,
    channels: BTreeMap<u16, u16>,
    messages: u64,
    orphan_messages: u64,
}

impl Copy {
    fn add(&mut self, record: Record<'_>) -> Result<(), RecordError> {
        match record {
            Record::Schema { header, data } if !self.schemas.contains_key(&header.id) => {
                let id = self
                    .writer
                    .add_schema(&header.name, &header.encoding, &data)?;
                self.schemas.insert(header.id, id);
            }
            Record::Channel(channel) if !self.channels.contains_key(&channel.id) => {
                // Schema id 0 means "no schema" in both files.
                let schema = self.schemas.get(&channel.schema_id).copied().unwrap_or(0);
                let id = self.writer.add_channel(
                    schema,
                    &channel.topic,
                    &channel.message_encoding,
                    &channel.metadata,
                )?;
                self.channels.insert(channel.id, id);
            }
            Record::Message { header, data } => match self.channels.get(&header.channel_id) {
                Some(&channel_id) => {
                    let header = MessageHeader {
                        channel_id,
                        ..header
                    };
                    self.writer.write_to_known_channel(&header, &data)?;
                    self.messages += 1;
                }
                None => self.orphan_messages += 1,
            },
            Record::Metadata(metadata) => self.writer.write_metadata(&metadata)?,
            _ => {}
        }
        Ok(())
    }
}
