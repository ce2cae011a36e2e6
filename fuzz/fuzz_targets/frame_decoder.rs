//! Fuzz target of the frame layer and the incremental decoder (`pcr_link::Decoder`):
//! arbitrary bytes, fed in arbitrary chunks. Checks, for every input:
//! * no panic (overflow checks and debug assertions are on);
//! * the events (frames and drops with their reasons) are those of the reference model
//!   of docs/protocol.md Sec. 1 (`pcr_link_fuzz::expected_events`), in order, and the same
//!   whether the bytes come one at a time or in chunks;
//! * the drop counters add up to the drops, by reason;
//! * every accepted frame re-encodes to exactly the bytes it was received as;
//! * the decoder's memory stays under a bound that does not grow with the input.
//!
//! Input: the first byte seeds the chunk lengths; the rest is the byte stream.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pcr_link::codec::{encode, Decoder};
use pcr_link::frame::MAX_WIRE;
use pcr_link_fuzz::{
    as_expected, chunks, counts_match, expected_events, same_events, CountingAllocator, Expected,
};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Most heap one decoder may hold, whatever it was fed: its partial-frame buffer grows to
/// at most MAX_ENCODED bytes (256 of capacity after doubling).
const DECODER_HEAP_BOUND: usize = 512;

fuzz_target!(|data: &[u8]| {
    let Some((&seed, stream)) = data.split_first() else {
        return;
    };
    let expected = expected_events(stream);

    let mut bytewise = Decoder::new();
    let one_at_a_time: Vec<Expected> = stream
        .iter()
        .filter_map(|&b| bytewise.push(b))
        .map(as_expected)
        .collect();
    assert!(
        same_events(&one_at_a_time, &expected),
        "byte-wise decoding differs from the model"
    );
    assert!(
        counts_match(&bytewise, &expected),
        "drop counters {:?}",
        bytewise.drops()
    );

    let mut chunked = Decoder::new();
    let mut in_chunks = Vec::new();
    for chunk in chunks(stream, seed, 2 * MAX_WIRE) {
        in_chunks.extend(chunked.feed(chunk).map(as_expected));
    }
    assert!(
        same_events(&in_chunks, &expected),
        "chunked decoding differs from the model"
    );
    assert!(
        counts_match(&chunked, &expected),
        "drop counters {:?}",
        chunked.drops()
    );

    let mut pieces = stream.split_inclusive(|&b| b == 0).filter(|p| p.len() > 1);
    for event in &expected {
        if let Expected::Frame(frame) = event {
            let wire = encode(frame.seq, &frame.message).expect("an accepted message re-encodes");
            assert!(
                pieces.any(|p| p == wire.as_slice()),
                "frame {frame:?} re-encodes to other bytes"
            );
        }
    }

    bounded_memory(seed, stream);
});

/// Feeds `stream` to a fresh decoder, dropping every event at once, and checks that the
/// decoder's heap stays under [`DECODER_HEAP_BOUND`] throughout.
fn bounded_memory(seed: u8, stream: &[u8]) {
    let pieces = chunks(stream, seed, 2 * MAX_WIRE);
    let before = CountingAllocator::live_bytes();
    let mut decoder = Decoder::new();
    for chunk in pieces {
        decoder.feed(chunk).for_each(drop);
        let held = CountingAllocator::live_bytes().saturating_sub(before);
        assert!(held <= DECODER_HEAP_BOUND, "decoder holds {held} bytes");
    }
}
