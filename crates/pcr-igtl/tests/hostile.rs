//! Hostile input to the stream decoder: what is dropped and counted keeps the stream in
//! sync, what breaks framing is an error that ends the stream, memory stays bounded.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{at, name, transform};
use nalgebra::Isometry3;
use pcr_igtl::header::{Header, HeaderVersion, TypeName, HEADER_LEN};
use pcr_igtl::{encode, Decoder, Envelope, Message, Status, StreamError};

fn good(i: u32) -> Vec<u8> {
    transform(
        "Tip",
        f64::from(i),
        &Isometry3::translation(0.001 * f64::from(i), 0.0, 0.0),
    )
}

/// A message of any type with the given body, its header CRC right.
fn raw(type_name: &str, version: HeaderVersion, body: &[u8]) -> Vec<u8> {
    let header = Header::for_body(
        version,
        TypeName::new(type_name).unwrap(),
        name("Dev"),
        at(1.0),
        body,
    );
    let mut out = header.encode().to_vec();
    out.extend_from_slice(body);
    out
}

/// A TRANSFORM with these twelve floats and a correct CRC.
fn transform_of(values: [f32; 12]) -> Vec<u8> {
    let body: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
    raw("TRANSFORM", HeaderVersion::V1, &body)
}

/// Decodes a whole stream in one chunk: the messages and the counts.
fn decode_all(stream: &[u8]) -> (Vec<pcr_igtl::Received>, pcr_igtl::Counts) {
    let mut decoder = Decoder::new();
    let messages = decoder.feed(stream).unwrap();
    decoder.finish().unwrap();
    (messages, decoder.counts())
}

const IDENTITY: [f32; 12] = [1., 0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0.];

#[test]
fn bad_crc_is_dropped_and_the_next_message_decodes() {
    let mut corrupted = good(1);
    let last = corrupted.len() - 1;
    corrupted[last] ^= 0x01;
    let mut stream = corrupted;
    stream.extend(good(2));
    let (messages, counts) = decode_all(&stream);
    assert_eq!(messages.len(), 1);
    assert_eq!(messages[0].header.timestamp, at(2.0));
    assert_eq!((counts.crc, counts.accepted), (1, 1));
}

#[test]
fn nan_infinite_and_non_rotation_matrices_are_dropped_and_counted() {
    let mut nan = IDENTITY;
    nan[4] = f32::NAN;
    let mut inf = IDENTITY;
    inf[10] = f32::INFINITY;
    let mut sheared = IDENTITY;
    sheared[3] = 0.5;
    let mut zero = IDENTITY;
    zero[..9].fill(0.0);
    let mut stream = Vec::new();
    for values in [nan, inf, sheared, zero] {
        stream.extend(transform_of(values));
    }
    stream.extend(good(3));
    let (messages, counts) = decode_all(&stream);
    assert_eq!(messages.len(), 1);
    assert_eq!((counts.non_finite, counts.not_rotation), (2, 2));
    assert_eq!(counts.dropped(), 4);
}

#[test]
fn wrong_content_sizes_and_bad_version_2_bodies_are_dropped() {
    let mut stream = raw("TRANSFORM", HeaderVersion::V1, &[0u8; 47]);
    stream.extend(raw("STATUS", HeaderVersion::V1, &[0u8; 10]));
    stream.extend(raw("TRANSFORM", HeaderVersion::V2, &[0u8; 5]));
    stream.extend(raw("TRANSFORM", HeaderVersion::V1, &[]));
    stream.extend(good(4));
    let (messages, counts) = decode_all(&stream);
    assert_eq!(messages.len(), 1);
    assert_eq!((counts.malformed, counts.extended), (3, 1));
}

#[test]
fn unknown_types_are_skipped_by_their_body_size() {
    let mut stream = raw("IMAGE", HeaderVersion::V1, &[0xAB; 1000]);
    stream.extend(raw("GET_CAPABIL", HeaderVersion::V2, &[]));
    stream.extend(good(5));
    let mut decoder = Decoder::new();
    // One byte at a time: the skip survives every split.
    let messages: Vec<_> = stream
        .iter()
        .flat_map(|b| decoder.feed(std::slice::from_ref(b)).unwrap())
        .collect();
    assert_eq!(messages.len(), 1);
    assert_eq!(decoder.counts().unknown_type, 2);
    decoder.finish().unwrap();
}

#[test]
fn status_messages_decode() {
    let status = Status {
        code: 1,
        subcode: 0,
        error_name: name(""),
        message: "OK".into(),
    };
    let bytes = encode(
        &name("Slicer"),
        at(3.0),
        &Envelope::V1,
        &Message::Status(status.clone()),
    )
    .unwrap();
    let messages = Decoder::new().feed(&bytes).unwrap();
    assert_eq!(messages[0].message, Message::Status(status));
}

#[test]
fn a_body_size_over_the_cap_ends_the_stream() {
    let mut header = raw("IMAGE", HeaderVersion::V1, &[])[..HEADER_LEN].to_vec();
    header[42..50].copy_from_slice(&(u64::MAX).to_be_bytes());
    let mut decoder = Decoder::new();
    let error = decoder.feed(&header).unwrap_err();
    assert!(
        matches!(error, StreamError::BodyTooLarge { size: u64::MAX, .. }),
        "{error}"
    );
    // The stream is over: even a good message is refused now.
    assert_eq!(decoder.feed(&good(1)).unwrap_err(), error);
    assert_eq!(decoder.finish().unwrap_err(), error);

    // The cap is the stated one, and settable.
    let mut small = Decoder::with_max_body(100);
    let big = raw("IMAGE", HeaderVersion::V1, &[0; 101]);
    assert!(matches!(
        small.feed(&big),
        Err(StreamError::BodyTooLarge {
            size: 101,
            max: 100,
            ..
        })
    ));
    let mut exact = Decoder::with_max_body(100);
    exact
        .feed(&raw("IMAGE", HeaderVersion::V1, &[0; 100]))
        .unwrap();
    assert_eq!(exact.counts().unknown_type, 1);
}

#[test]
fn garbage_bytes_are_a_malformed_header() {
    // Bytes that are no header: version 0x4745 ("GE" of an HTTP GET).
    let garbage = b"GET / HTTP/1.1\r\nHost: localhost\r\n\r\n----------------------------";
    let error = Decoder::new().feed(garbage).unwrap_err();
    assert!(matches!(error, StreamError::Header(_)), "{error}");
    // Random-looking bytes with a plausible version: the type name gives them away.
    let mut noise: Vec<u8> = (0..200u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8)
        .collect();
    noise[0] = 0;
    noise[1] = 1;
    assert!(matches!(
        Decoder::new().feed(&noise),
        Err(StreamError::Header(_))
    ));
}

#[test]
fn a_truncated_header_then_close_is_reported() {
    let bytes = good(1);
    let mut decoder = Decoder::new();
    assert!(decoder.feed(&bytes[..20]).unwrap().is_empty());
    assert_eq!(
        decoder.finish(),
        Err(StreamError::Truncated { missing: 38 })
    );
    let mut decoder = Decoder::new();
    assert!(decoder.feed(&bytes[..HEADER_LEN + 10]).unwrap().is_empty());
    assert_eq!(
        decoder.finish(),
        Err(StreamError::Truncated { missing: 38 })
    );
    let mut decoder = Decoder::new();
    let skipped = raw("IMAGE", HeaderVersion::V1, &[0; 64]);
    decoder.feed(&skipped[..HEADER_LEN + 4]).unwrap();
    assert_eq!(
        decoder.finish(),
        Err(StreamError::Truncated { missing: 60 })
    );
}

#[test]
fn an_endless_stream_of_unknown_messages_uses_bounded_memory() {
    // 1 GiB of unknown bodies announced in 64 KiB chunks: nothing is buffered.
    let body_size: u64 = 15 * 1024 * 1024;
    let mut header = raw("VIDEO", HeaderVersion::V1, &[])[..HEADER_LEN].to_vec();
    header[42..50].copy_from_slice(&body_size.to_be_bytes());
    let chunk = vec![0x5Au8; 64 * 1024];
    let mut decoder = Decoder::new();
    let messages_count = 64u64;
    for _ in 0..messages_count {
        assert!(decoder.feed(&header).unwrap().is_empty());
        let mut left = body_size as usize;
        while left > 0 {
            let n = left.min(chunk.len());
            assert!(decoder.feed(&chunk[..n]).unwrap().is_empty());
            assert!(decoder.buffered() <= HEADER_LEN, "{}", decoder.buffered());
            left -= n;
        }
    }
    assert_eq!(decoder.counts().unknown_type, messages_count);
    decoder.finish().unwrap();
    // And it still decodes what follows.
    assert_eq!(decoder.feed(&good(6)).unwrap().len(), 1);
}
