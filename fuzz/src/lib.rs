//! What the fuzz targets of `fuzz_targets/` share: a reference model of the frame layer
//! written from docs/protocol.md Sec. 1 (independent of `pcr_link::frame`), the chunking
//! of one input into the pieces a serial port would deliver, a counting allocator that
//! bounds the decoders' memory, and message equality that tolerates NaN fields.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use pcr_link::codec::{DecodeError, Decoder, Frame};
use pcr_link::frame::{FrameError, Header, CRC_LEN, HEADER_LEN, MAX_ENCODED, PROTOCOL_VERSION};
use pcr_link::message::{Message, MessageError};

/// What the reference model expects one decoder event to be.
#[derive(Debug, Clone, PartialEq)]
pub enum Expected {
    /// A frame accepted with this seq and message.
    Frame(Frame),
    /// A frame dropped for this reason.
    Dropped(DecodeError),
}

/// Every event a [`Decoder`] must report for `input`, in order, per docs/protocol.md
/// Sec. 1 and 1.1: frames end at `0x00`; an empty frame is ignored; more than
/// [`MAX_ENCODED`] bytes without a delimiter is one `oversize` drop, reported when the
/// limit is passed, and the rest up to the next delimiter is skipped.
pub fn expected_events(input: &[u8]) -> Vec<Expected> {
    let mut events = Vec::new();
    let mut encoded: Vec<u8> = Vec::new();
    let mut skipping = false;
    for &byte in input {
        if byte == 0 {
            if !skipping && !encoded.is_empty() {
                events.push(expected_frame(&encoded));
            }
            encoded.clear();
            skipping = false;
        } else if !skipping {
            encoded.push(byte);
            if encoded.len() > MAX_ENCODED {
                events.push(Expected::Dropped(DecodeError::Frame(FrameError::Oversize)));
                encoded.clear();
                skipping = true;
            }
        }
    }
    events
}

/// The event for the bytes between two delimiters.
fn expected_frame(encoded: &[u8]) -> Expected {
    match judge(encoded) {
        Ok(frame) => Expected::Frame(frame),
        Err(error) => Expected::Dropped(error),
    }
}

fn judge(encoded: &[u8]) -> Result<Frame, DecodeError> {
    let payload = cobs_decode(encoded).ok_or(FrameError::Cobs)?;
    let len = payload.len();
    if len < HEADER_LEN + CRC_LEN {
        return Err(FrameError::Short { len }.into());
    }
    let (covered, crc) = payload.split_at(len - CRC_LEN);
    let received = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    let computed = crc32c(covered);
    if received != computed {
        return Err(FrameError::Crc { received, computed }.into());
    }
    let header = Header {
        version: covered[0],
        msg_type: covered[1],
        seq: u16::from_le_bytes([covered[2], covered[3]]),
    };
    if header.version != PROTOCOL_VERSION {
        return Err(DecodeError::Version { header });
    }
    let message = Message::decode(header.msg_type, &covered[HEADER_LEN..])
        .map_err(|error| DecodeError::Message { header, error })?;
    Ok(Frame {
        seq: header.seq,
        message,
    })
}

/// COBS decoding as Cheshire & Baker define it: each code byte `c` (never 0) is followed
/// by `c - 1` data bytes and, unless `c` is 0xFF or the input ends there, a zero.
pub fn cobs_decode(encoded: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(encoded.len());
    let mut rest = encoded;
    while let Some((&code, tail)) = rest.split_first() {
        let run = usize::from(code).checked_sub(1)?;
        let data = tail.get(..run)?;
        if data.contains(&0) {
            return None;
        }
        out.extend_from_slice(data);
        rest = &tail[run..];
        if code != 0xFF && !rest.is_empty() {
            out.push(0);
        }
    }
    Some(out)
}

/// CRC-32C bit by bit (reflected polynomial 0x82F63B78, init and xorout 0xFFFFFFFF).
pub fn crc32c(data: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &byte in data {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0x82F6_3B78
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Splits `input` into chunks of 1..=`max_len` bytes (lengths from a small LCG seeded by
/// `seed`), the way a serial port hands over whatever arrived since the last read.
pub fn chunks(input: &[u8], seed: u8, max_len: usize) -> Vec<&[u8]> {
    let mut state = u32::from(seed) | 1;
    let mut out = Vec::new();
    let mut rest = input;
    while !rest.is_empty() {
        state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        let len = (state >> 16) as usize % max_len.max(1) + 1;
        let (head, tail) = rest.split_at(len.min(rest.len()));
        out.push(head);
        rest = tail;
    }
    out
}

/// The decoder's event as the reference model spells it.
pub fn as_expected(event: Result<Frame, DecodeError>) -> Expected {
    match event {
        Ok(frame) => Expected::Frame(frame),
        Err(error) => Expected::Dropped(error),
    }
}

/// True if the decoder's drop counters add up to the reference model's drops by reason.
pub fn counts_match(decoder: &Decoder, expected: &[Expected]) -> bool {
    let drops = decoder.drops();
    let mut want = [0u64; 8];
    for event in expected {
        let Expected::Dropped(error) = event else {
            continue;
        };
        let slot = match error {
            DecodeError::Frame(FrameError::Cobs) => 0,
            DecodeError::Frame(FrameError::Short { .. }) => 1,
            DecodeError::Frame(FrameError::Oversize) => 2,
            DecodeError::Frame(FrameError::Crc { .. }) => 3,
            DecodeError::Version { .. } => 4,
            DecodeError::Message {
                error: MessageError::UnknownType(_),
                ..
            } => 5,
            DecodeError::Message {
                error: MessageError::Length { .. },
                ..
            } => 6,
            DecodeError::Message {
                error: MessageError::InvalidField { .. },
                ..
            } => 7,
        };
        want[slot] += 1;
    }
    let got = [
        drops.cobs,
        drops.short,
        drops.oversize,
        drops.crc,
        drops.version,
        drops.msg_type,
        drops.length,
        drops.field,
    ];
    got == want && drops.total() == want.iter().sum::<u64>()
}

/// Message equality in which a NaN field equals a NaN field with the same bits:
/// `PartialEq` says NaN != NaN, so a CONFIG_ACTUATOR holding a NaN gain would never equal
/// itself. Equal bodies and equal Debug text together mean equal messages.
pub fn same_message(a: &Message, b: &Message) -> bool {
    a == b || (a.encode_body().ok() == b.encode_body().ok() && format!("{a:?}") == format!("{b:?}"))
}

/// Event equality with [`same_message`] for frames.
pub fn same_event(a: &Expected, b: &Expected) -> bool {
    match (a, b) {
        (Expected::Frame(x), Expected::Frame(y)) => {
            x.seq == y.seq && same_message(&x.message, &y.message)
        }
        (Expected::Dropped(x), Expected::Dropped(y)) => x == y,
        _ => false,
    }
}

/// True if both event lists are the same, event by event ([`same_event`]).
pub fn same_events(a: &[Expected], b: &[Expected]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| same_event(x, y))
}

/// The global allocator of the fuzz targets: the system allocator, counting the bytes
/// live, so a target can check that a decoder's memory stays bounded however long its
/// input is.
pub struct CountingAllocator;

static LIVE_BYTES: AtomicUsize = AtomicUsize::new(0);

impl CountingAllocator {
    /// Bytes allocated and not yet freed, by every thread.
    pub fn live_bytes() -> usize {
        LIVE_BYTES.load(Ordering::Relaxed)
    }
}

// SAFETY: every call is forwarded unchanged to `System`; only a counter is added.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: same contract as the caller's.
        let ptr = unsafe { System.alloc(layout) };
        if !ptr.is_null() {
            LIVE_BYTES.fetch_add(layout.size(), Ordering::Relaxed);
        }
        ptr
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) };
        LIVE_BYTES.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: same contract as the caller's.
        let new = unsafe { System.realloc(ptr, layout, new_size) };
        if !new.is_null() {
            LIVE_BYTES.fetch_sub(layout.size(), Ordering::Relaxed);
            LIVE_BYTES.fetch_add(new_size, Ordering::Relaxed);
        }
        new
    }
}
