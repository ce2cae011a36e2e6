//! Property tests: any valid transform or status survives encode/decode, in either header
//! version, and any chunking of a stream of several messages decodes to the same messages.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::close;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pcr_igtl::{encode, Decoder, DeviceName, Envelope, Message, MetadataEntry, Status, Timestamp};
use proptest::prelude::*;

/// Poses within 5 m of the tracker origin, any rotation.
fn any_pose() -> impl Strategy<Value = Isometry3<f64>> {
    (
        prop::array::uniform3(-5.0f64..5.0),
        prop::array::uniform3(-1.0f64..1.0),
        0.0f64..std::f64::consts::PI,
    )
        .prop_map(|(t, axis, angle)| {
            let axis = Vector3::from(axis);
            let rotation = if axis.norm() < 1e-3 {
                UnitQuaternion::identity()
            } else {
                UnitQuaternion::from_scaled_axis(axis.normalize() * angle)
            };
            Isometry3::from_parts(Translation3::from(Vector3::from(t)), rotation)
        })
}

fn any_name() -> impl Strategy<Value = DeviceName> {
    "[ -~]{0,20}".prop_map(|s| DeviceName::new(&s).unwrap())
}

fn any_message() -> impl Strategy<Value = Message> {
    prop_oneof![
        any_pose().prop_map(Message::Transform),
        (any::<u16>(), any::<i64>(), any_name(), "[^\u{0}]{0,40}").prop_map(
            |(code, subcode, error_name, message)| Message::Status(Status {
                code,
                subcode,
                error_name,
                message
            })
        ),
    ]
}

fn any_envelope() -> impl Strategy<Value = Envelope> {
    prop_oneof![
        Just(Envelope::V1),
        (
            any::<u32>(),
            prop::collection::vec(("[a-zA-Z]{1,8}", "\\PC{0,12}"), 0..3)
        )
            .prop_map(|(message_id, pairs)| Envelope::V2 {
                message_id,
                metadata: pairs
                    .into_iter()
                    .map(|(key, value)| MetadataEntry { key, value })
                    .collect()
            }),
    ]
}

/// One message to send: device, timestamp, envelope, content.
fn any_outgoing() -> impl Strategy<Value = (DeviceName, Timestamp, Envelope, Message)> {
    (any_name(), any::<u64>(), any_envelope(), any_message())
        .prop_map(|(d, t, e, m)| (d, Timestamp::from_bits(t), e, m))
}

/// Decoded content matches the sent one: poses to float32 precision, the rest exactly.
fn same_content(sent: &Message, got: &Message) -> bool {
    match (sent, got) {
        (Message::Transform(a), Message::Transform(b)) => close(a, b, 2e-6),
        (a, b) => a == b,
    }
}

proptest! {
    #[test]
    fn every_valid_message_round_trips(
        (device, timestamp, envelope, message) in any_outgoing()
    ) {
        let bytes = encode(&device, timestamp, &envelope, &message).unwrap();
        let mut decoder = Decoder::new();
        let got = decoder.feed(&bytes).unwrap();
        prop_assert_eq!(got.len(), 1, "{:?}", decoder.counts());
        prop_assert_eq!(&got[0].header.device, &device);
        prop_assert_eq!(got[0].header.timestamp, timestamp);
        prop_assert_eq!(&got[0].envelope, &envelope);
        prop_assert!(same_content(&message, &got[0].message), "{:?} vs {:?}", message, got[0].message);
        decoder.finish().unwrap();
    }

    #[test]
    fn any_chunking_of_a_stream_decodes_the_same(
        outgoing in prop::collection::vec(any_outgoing(), 1..6),
        cuts in prop::collection::vec(any::<prop::sample::Index>(), 0..12),
    ) {
        let stream: Vec<u8> = outgoing
            .iter()
            .flat_map(|(d, t, e, m)| encode(d, *t, e, m).unwrap())
            .collect();
        let whole = Decoder::new().feed(&stream).unwrap();
        prop_assert_eq!(whole.len(), outgoing.len());
        for ((_, _, _, sent), got) in outgoing.iter().zip(&whole) {
            prop_assert!(same_content(sent, &got.message));
        }
        let mut at: Vec<usize> = cuts.iter().map(|i| i.index(stream.len() + 1)).collect();
        at.push(0);
        at.push(stream.len());
        at.sort_unstable();
        let mut decoder = Decoder::new();
        let mut chunked = Vec::new();
        for pair in at.windows(2) {
            chunked.extend(decoder.feed(&stream[pair[0]..pair[1]]).unwrap());
        }
        prop_assert_eq!(chunked, whole);
        decoder.finish().unwrap();
    }

    #[test]
    fn a_corrupted_byte_never_panics_and_never_yields_more_messages(
        outgoing in prop::collection::vec(any_outgoing(), 1..4),
        flip in any::<prop::sample::Index>(),
        mask in 1u8..=255,
    ) {
        let mut stream: Vec<u8> = outgoing
            .iter()
            .flat_map(|(d, t, e, m)| encode(d, *t, e, m).unwrap())
            .collect();
        let at = flip.index(stream.len());
        stream[at] ^= mask;
        let mut decoder = Decoder::with_max_body(1 << 20);
        if let Ok(got) = decoder.feed(&stream) {
            prop_assert!(got.len() <= outgoing.len());
        }
    }
}
