//! The message codec on top of the frame layer: typed frames in, wire bytes out, and an
//! incremental decoder that counts every dropped frame by reason.

use crate::frame::{encode_frame, EncodeError, FrameDecoder, FrameError, Header, PROTOCOL_VERSION};
use crate::message::{Message, MessageError};

/// A decoded frame: the sender's seq and the message.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Sender's frame counter.
    pub seq: u16,
    /// The message.
    pub message: Message,
}

/// Encodes `message` as one wire frame with sequence number `seq`.
pub fn encode(seq: u16, message: &Message) -> Result<Vec<u8>, EncodeError> {
    let header = Header {
        version: PROTOCOL_VERSION,
        msg_type: message.msg_type(),
        seq,
    };
    encode_frame(header, &message.encode_body()?)
}

/// Why a frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// COBS, length, oversize or CRC failure: nothing in it can be trusted.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// CRC-valid frame of another protocol version.
    #[error("frame {header:?} has protocol version {}, expected {PROTOCOL_VERSION}", header.version)]
    Version {
        /// The header as received.
        header: Header,
    },
    /// CRC-valid frame whose type or body is not in the spec.
    #[error("frame {header:?} rejected: {error}")]
    Message {
        /// The header as received.
        header: Header,
        /// What was wrong.
        error: MessageError,
    },
}

/// Dropped frames by reason (docs/protocol.md Sec. 1.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DropCounts {
    /// Malformed COBS.
    pub cobs: u64,
    /// Shorter than header + CRC.
    pub short: u64,
    /// Longer than the maximum frame.
    pub oversize: u64,
    /// CRC mismatch.
    pub crc: u64,
    /// Wrong protocol version.
    pub version: u64,
    /// Unknown message type.
    pub msg_type: u64,
    /// Body length wrong for the type.
    pub length: u64,
    /// A field with an undefined value.
    pub field: u64,
}

impl DropCounts {
    /// Every dropped frame.
    pub fn total(&self) -> u64 {
        self.cobs
            + self.short
            + self.oversize
            + self.crc
            + self.version
            + self.msg_type
            + self.length
            + self.field
    }

    fn count(&mut self, error: &DecodeError) {
        let counter = match error {
            DecodeError::Frame(FrameError::Cobs) => &mut self.cobs,
            DecodeError::Frame(FrameError::Short { .. }) => &mut self.short,
            DecodeError::Frame(FrameError::Oversize) => &mut self.oversize,
            DecodeError::Frame(FrameError::Crc { .. }) => &mut self.crc,
            DecodeError::Version { .. } => &mut self.version,
            DecodeError::Message {
                error: MessageError::UnknownType(_),
                ..
            } => &mut self.msg_type,
            DecodeError::Message {
                error: MessageError::Length { .. },
                ..
            } => &mut self.length,
            DecodeError::Message {
                error: MessageError::InvalidField { .. },
                ..
            } => &mut self.field,
        };
        *counter += 1;
    }
}

/// Incremental decoder: feed it byte chunks of any size, get frames or counted errors.
#[derive(Debug, Default)]
pub struct Decoder {
    frames: FrameDecoder,
    drops: DropCounts,
}

impl Decoder {
    /// A decoder with no partial frame and zero counts.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets any partial frame; the counts stay.
    pub fn reset(&mut self) {
        self.frames.reset();
    }

    /// Dropped frames so far.
    pub fn drops(&self) -> DropCounts {
        self.drops
    }

    /// Pushes one byte; `Some` when a frame ended or was dropped.
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame, DecodeError>> {
        let result = self
            .frames
            .push(byte)?
            .map_err(DecodeError::from)
            .and_then(|raw| {
                if raw.header.version != PROTOCOL_VERSION {
                    return Err(DecodeError::Version { header: raw.header });
                }
                Message::decode(raw.header.msg_type, &raw.body)
                    .map(|message| Frame {
                        seq: raw.header.seq,
                        message,
                    })
                    .map_err(|error| DecodeError::Message {
                        header: raw.header,
                        error,
                    })
            });
        if let Err(error) = &result {
            self.drops.count(error);
        }
        Some(result)
    }

    /// Pushes a chunk; yields every frame that ended in it, in order.
    pub fn feed<'a>(
        &'a mut self,
        bytes: &'a [u8],
    ) -> impl Iterator<Item = Result<Frame, DecodeError>> + 'a {
        bytes.iter().filter_map(move |&b| self.push(b))
    }
}
