//! Whole messages: [`encode`] one, and [`Decoder`], the incremental stream decoder fed byte
//! chunks split anywhere.
//!
//! The decoder keeps the stream in sync through every message it drops: the header's body
//! size frames each message, so a bad CRC, an unknown type or an invalid pose costs only
//! that message (counted in [`Counts`]). What it cannot get past is a header it cannot
//! trust — a malformed one, or a body size above the cap — and that is a [`StreamError`]
//! that ends the connection.

use crate::content::{ContentError, EncodeError, Kind, Message};
use crate::extended::{self, Envelope, ExtendedError};
use crate::header::{
    DeviceName, Header, HeaderError, HeaderVersion, Timestamp, TypeName, CRC64, HEADER_LEN,
};

/// Default cap on a body size: 16 MiB. Tracking messages are a few hundred bytes; a
/// larger size is a video frame this crate does not read, or a corrupted header.
pub const DEFAULT_MAX_BODY: u64 = 16 * 1024 * 1024;

/// The wire bytes of one message: header, then body (the content, wrapped per `envelope`).
pub fn encode(
    device: &DeviceName,
    timestamp: Timestamp,
    envelope: &Envelope,
    message: &Message,
) -> Result<Vec<u8>, EncodeError> {
    let content = message.encode()?;
    let (version, body) = match envelope {
        Envelope::V1 => (HeaderVersion::V1, content),
        Envelope::V2 {
            message_id,
            metadata,
        } => (
            HeaderVersion::V2,
            extended::wrap(&content, *message_id, metadata)?,
        ),
    };
    let header = Header::for_body(
        version,
        message.type_name(),
        device.clone(),
        timestamp,
        &body,
    );
    let mut out = Vec::with_capacity(HEADER_LEN + body.len());
    out.extend_from_slice(&header.encode());
    out.extend_from_slice(&body);
    Ok(out)
}

/// A message the decoder accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct Received {
    /// Its header (type, device, timestamp).
    pub header: Header,
    /// Message id and metadata (version 2), or none (version 1).
    pub envelope: Envelope,
    /// The content.
    pub message: Message,
}

/// Messages the decoder accepted and dropped, by reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    /// Accepted messages.
    pub accepted: u64,
    /// Skipped: a type this crate does not read (their bodies are never buffered).
    pub unknown_type: u64,
    /// Dropped: the body's CRC-64 did not match the header.
    pub crc: u64,
    /// Dropped: content of the wrong size for its type, or an unreadable STATUS.
    pub malformed: u64,
    /// Dropped: a NaN or infinite TRANSFORM element.
    pub non_finite: u64,
    /// Dropped: a TRANSFORM whose 3x3 part is not a rotation.
    pub not_rotation: u64,
    /// Dropped: a version-2 body whose extended header or metadata does not add up.
    pub extended: u64,
}

impl Counts {
    /// Every message dropped or skipped.
    pub fn dropped(&self) -> u64 {
        self.unknown_type
            + self.crc
            + self.malformed
            + self.non_finite
            + self.not_rotation
            + self.extended
    }

    /// The sum of two counts (one connection's added to the earlier ones').
    pub fn plus(&self, other: &Counts) -> Counts {
        Counts {
            accepted: self.accepted + other.accepted,
            unknown_type: self.unknown_type + other.unknown_type,
            crc: self.crc + other.crc,
            malformed: self.malformed + other.malformed,
            non_finite: self.non_finite + other.non_finite,
            not_rotation: self.not_rotation + other.not_rotation,
            extended: self.extended + other.extended,
        }
    }

    fn count_drop(&mut self, why: &DropReason) {
        let counter = match why {
            DropReason::Crc => &mut self.crc,
            DropReason::Extended(_) => &mut self.extended,
            DropReason::Content(ContentError::NonFinite) => &mut self.non_finite,
            DropReason::Content(ContentError::NotRotation { .. }) => &mut self.not_rotation,
            DropReason::Content(_) => &mut self.malformed,
        };
        *counter += 1;
    }
}

/// Why a message of a known type was dropped.
#[derive(Debug, thiserror::Error)]
enum DropReason {
    #[error("body CRC-64 does not match the header")]
    Crc,
    #[error(transparent)]
    Extended(ExtendedError),
    #[error(transparent)]
    Content(ContentError),
}

/// Why the stream cannot be decoded any further: the connection must be closed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StreamError {
    /// A header that is not one (garbage, or a stream out of sync).
    #[error("malformed header: {0}")]
    Header(#[from] HeaderError),
    /// A body size above the cap.
    #[error(
        "{type_name} message of device `{device}` announces a body of {size} bytes, the cap is {max}"
    )]
    BodyTooLarge {
        /// Type name of the message.
        type_name: TypeName,
        /// Its device name.
        device: DeviceName,
        /// Body size it announced.
        size: u64,
        /// The cap.
        max: u64,
    },
    /// The stream ended inside a message.
    #[error("stream ended inside a message, {missing} bytes short")]
    Truncated {
        /// Bytes still missing to complete it.
        missing: u64,
    },
}

/// Where the decoder is in the stream.
#[derive(Debug, Default)]
enum Stage {
    /// Collecting the 58 header bytes.
    #[default]
    Header,
    /// Collecting the body of a message of a known type.
    Body(Header, Kind),
    /// Discarding this many more body bytes of a message of an unknown type.
    Skip(u64),
    /// A [`StreamError`] happened; nothing more is decoded.
    Failed(StreamError),
}

/// The incremental stream decoder: feed it byte chunks of any size and split anywhere; it
/// returns the messages they complete. Memory is bounded by one header plus the largest
/// body of a known type below the cap; unknown bodies are skipped without buffering.
#[derive(Debug)]
pub struct Decoder {
    stage: Stage,
    buffer: Vec<u8>,
    max_body: u64,
    counts: Counts,
    last_unknown: Option<TypeName>,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// A decoder with the [`DEFAULT_MAX_BODY`] cap.
    pub fn new() -> Self {
        Self::with_max_body(DEFAULT_MAX_BODY)
    }

    /// A decoder that ends the stream at a body size above `max_body`.
    pub fn with_max_body(max_body: u64) -> Self {
        Self {
            stage: Stage::Header,
            buffer: Vec::with_capacity(HEADER_LEN),
            max_body,
            counts: Counts::default(),
            last_unknown: None,
        }
    }

    /// Accepted and dropped messages so far.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// Bytes of memory held for the message in progress (at most one header, or one body
    /// of a known type; skipped bodies are never held).
    pub fn buffered(&self) -> usize {
        self.buffer.capacity()
    }

    /// The type name of the last message skipped for its type, for diagnostics.
    pub fn last_unknown_type(&self) -> Option<&TypeName> {
        self.last_unknown.as_ref()
    }

    /// Decodes `chunk`, returning the messages it completes, in order. After an error every
    /// later call returns the same error.
    pub fn feed(&mut self, chunk: &[u8]) -> Result<Vec<Received>, StreamError> {
        let mut out = Vec::new();
        let mut rest = chunk;
        loop {
            if let Stage::Failed(error) = &self.stage {
                return Err(error.clone());
            }
            if rest.is_empty() {
                return Ok(out);
            }
            rest = self.step(rest, &mut out);
        }
    }

    /// Checks that the stream ended between messages (call when the peer closed).
    pub fn finish(&self) -> Result<(), StreamError> {
        let missing = match &self.stage {
            Stage::Failed(error) => return Err(error.clone()),
            Stage::Header if self.buffer.is_empty() => return Ok(()),
            Stage::Header => HEADER_LEN as u64 - self.buffer.len() as u64,
            Stage::Body(header, _) => header.body_size - self.buffer.len() as u64,
            Stage::Skip(remaining) => *remaining,
        };
        Err(StreamError::Truncated { missing })
    }

    /// Consumes what the current stage needs of `input`; returns the rest.
    fn step<'a>(&mut self, input: &'a [u8], out: &mut Vec<Received>) -> &'a [u8] {
        match std::mem::take(&mut self.stage) {
            Stage::Header => {
                let rest = self.fill(input, HEADER_LEN);
                if self.buffer.len() == HEADER_LEN {
                    self.stage = self.start_body();
                    self.complete_body(out);
                }
                rest
            }
            Stage::Body(header, kind) => {
                let rest = self.fill(input, header.body_size as usize);
                self.stage = Stage::Body(header, kind);
                self.complete_body(out);
                rest
            }
            Stage::Skip(remaining) => {
                let n = remaining.min(input.len() as u64);
                self.stage = if n == remaining {
                    Stage::Header
                } else {
                    Stage::Skip(remaining - n)
                };
                &input[n as usize..]
            }
            failed @ Stage::Failed(_) => {
                self.stage = failed;
                input
            }
        }
    }

    /// Moves bytes from `input` into the buffer until it holds `len`; returns the rest.
    fn fill<'a>(&mut self, input: &'a [u8], len: usize) -> &'a [u8] {
        let n = (len - self.buffer.len()).min(input.len());
        self.buffer.extend_from_slice(&input[..n]);
        &input[n..]
    }

    /// The stage after a complete header in the buffer.
    fn start_body(&mut self) -> Stage {
        let mut bytes = [0u8; HEADER_LEN];
        bytes.copy_from_slice(&self.buffer);
        self.buffer.clear();
        let header = match Header::decode(&bytes) {
            Ok(header) => header,
            Err(error) => return Stage::Failed(error.into()),
        };
        if header.body_size > self.max_body {
            return Stage::Failed(StreamError::BodyTooLarge {
                type_name: header.type_name,
                device: header.device,
                size: header.body_size,
                max: self.max_body,
            });
        }
        if let Some(kind) = Kind::of(&header.type_name) {
            return Stage::Body(header, kind);
        }
        self.counts.unknown_type += 1;
        self.last_unknown = Some(header.type_name);
        if header.body_size == 0 {
            Stage::Header
        } else {
            Stage::Skip(header.body_size)
        }
    }

    /// If the body being collected is complete, decodes it and returns to headers.
    fn complete_body(&mut self, out: &mut Vec<Received>) {
        match &self.stage {
            Stage::Body(header, _) if self.buffer.len() as u64 == header.body_size => {}
            _ => return,
        }
        let Stage::Body(header, kind) = std::mem::take(&mut self.stage) else {
            return;
        };
        match decode_body(header, kind, &self.buffer) {
            Ok(received) => {
                self.counts.accepted += 1;
                out.push(received);
            }
            Err(why) => {
                tracing::debug!(%why, "OpenIGTLink message dropped");
                self.counts.count_drop(&why);
            }
        }
        self.buffer.clear();
    }
}

/// Checks the CRC and decodes a complete body of a known type.
fn decode_body(header: Header, kind: Kind, body: &[u8]) -> Result<Received, DropReason> {
    if CRC64.checksum(body) != header.crc {
        return Err(DropReason::Crc);
    }
    let (content, envelope) = match header.version {
        HeaderVersion::V1 => (body, Envelope::V1),
        HeaderVersion::V2 => {
            let parts = extended::split(body).map_err(DropReason::Extended)?;
            (parts.content, parts.envelope)
        }
    };
    let message = kind.decode(content).map_err(DropReason::Content)?;
    Ok(Received {
        header,
        envelope,
        message,
    })
}
