//! Fuzz target of the message layer (`pcr_link::message`): a type byte and a body.
//! Checks, for every input:
//! * `Message::decode` never panics, and a rejection names this type and this length;
//! * a message it accepts has this type, re-encodes to exactly the same body, and
//!   decodes again to the same message (decode(encode(m)) == m);
//! * the same type and body sent as a whole frame come out of the `Decoder` as the same
//!   message (or the same rejection) with the frame's seq, and a frame the decoder
//!   accepted re-encodes byte for byte.
//!
//! Input: byte 0 is the type, bytes 1..3 the seq (little-endian), the rest the body.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pcr_link::codec::{encode, DecodeError, Decoder};
use pcr_link::frame::{encode_frame, Header, MAX_BODY, MAX_WIRE, PROTOCOL_VERSION};
use pcr_link::message::{Message, MessageError};
use pcr_link_fuzz::same_message;

fuzz_target!(|data: &[u8]| {
    let [ty, seq_lo, seq_hi, body @ ..] = data else {
        return;
    };
    let (ty, seq) = (*ty, u16::from_le_bytes([*seq_lo, *seq_hi]));
    let decoded = Message::decode(ty, body);
    match &decoded {
        Ok(message) => round_trip(ty, seq, body, message),
        Err(error) => rejection_names_the_frame(ty, body.len(), error),
    }
    if body.len() <= MAX_BODY {
        same_through_the_decoder(ty, seq, body, &decoded);
    }
});

fn round_trip(ty: u8, seq: u16, body: &[u8], message: &Message) {
    assert_eq!(message.msg_type(), ty);
    let encoded = message
        .encode_body()
        .expect("an accepted message re-encodes");
    assert_eq!(encoded, body, "{message:?} re-encodes to another body");
    let again = Message::decode(ty, &encoded).expect("a re-encoded message decodes");
    assert!(same_message(&again, message), "{again:?} != {message:?}");
    let wire = encode(seq, message).expect("an accepted message encodes as a frame");
    assert!(wire.len() <= MAX_WIRE, "{} wire bytes", wire.len());
}

fn rejection_names_the_frame(ty: u8, len: usize, error: &MessageError) {
    match *error {
        MessageError::UnknownType(t) => assert_eq!(t, ty),
        MessageError::Length { msg_type, len: l } => assert_eq!((msg_type, l), (ty, len)),
        MessageError::InvalidField { msg_type, .. } => assert_eq!(msg_type, ty),
    }
}

fn same_through_the_decoder(
    ty: u8,
    seq: u16,
    body: &[u8],
    decoded: &Result<Message, MessageError>,
) {
    let header = Header {
        version: PROTOCOL_VERSION,
        msg_type: ty,
        seq,
    };
    let wire = encode_frame(header, body).expect("a body of at most MAX_BODY bytes frames");
    let mut decoder = Decoder::new();
    let events: Vec<_> = decoder.feed(&wire).collect();
    assert_eq!(events.len(), 1, "one frame in, {events:?} out");
    match (&events[0], decoded) {
        (Ok(frame), Ok(message)) => {
            assert_eq!(frame.seq, seq);
            assert!(
                same_message(&frame.message, message),
                "{frame:?} != {message:?}"
            );
            assert_eq!(encode(frame.seq, &frame.message).ok(), Some(wire));
        }
        (Err(DecodeError::Message { header: h, error }), Err(e)) => {
            assert_eq!((*h, error), (header, e));
        }
        (event, _) => panic!("decoder gave {event:?}, Message::decode {decoded:?}"),
    }
}
