//! Byte vectors written by pyigtl 0.3.4 (an independent OpenIGTLink implementation), decoded
//! by our codec, and our encoder's bytes compared with them.
//!
//! Made with `pyigtl.TransformMessage(matrix, timestamp=..., device_name=...).pack()`
//! (and `header_version = 2`, `message_id`, `metadata = {"Unit": "mm"}` for version 2).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{at, close, hex, name, pose};
use nalgebra::{Isometry3, Vector3};
use pcr_igtl::header::{HeaderVersion, CRC64, HEADER_LEN};
use pcr_igtl::{encode, Decoder, Envelope, Message, MetadataEntry};

/// Rotation 90 degrees about z, translation (10, -20.5, 300.25) mm, device `Tip`, 1.5 s.
const PYIGTL_V1_ROTATED: &str = "00015452414e53464f524d0000005469700000000000000000000000000000000000000000018000000000000000000000305a2d9844a855a7fc000000003f80000000000000bf800000000000000000000000000000000000003f80000041200000c1a4000043962000";
/// The same as version 2, message id 7, metadata Unit = mm.
const PYIGTL_V2_ROTATED: &str = "00025452414e53464f524d00000054697000000000000000000000000000000000000000000180000000000000000000004c7a2a2fa5ed215fb9000c000a0000000600000007000000003f80000000000000bf800000000000000000000000000000000000003f80000041200000c1a400004396200000010004000300000002556e69746d6d";
/// Identity rotation, translation (1, 2, 3) mm, device `GripperToRobotBase`, 2.25 s.
const PYIGTL_V1_IDENTITY: &str = "00015452414e53464f524d00000047726970706572546f526f626f7442617365000000000002400000000000000000000030acf68624880f705e3f8000000000000000000000000000003f8000000000000000000000000000003f8000003f8000004000000040400000";
/// The same as version 2, message id 9, metadata Unit = mm.
const PYIGTL_V2_IDENTITY: &str = "00025452414e53464f524d00000047726970706572546f526f626f744261736500000000000240000000000000000000004ce6c8f3acb63da998000c000a00000006000000093f8000000000000000000000000000003f8000000000000000000000000000003f8000003f800000400000004040000000010004000300000002556e69746d6d";
/// A STRING message `hello` of device `Note` (a type this crate does not read).
const PYIGTL_STRING: &str = "0001535452494e470000000000004e6f7465000000000000000000000000000000000000000100000000000000000000000911bb731ffe0317650003000568656c6c6f";

fn unit_mm() -> Vec<MetadataEntry> {
    vec![MetadataEntry {
        key: "Unit".into(),
        value: "mm".into(),
    }]
}

fn decode_one(bytes: &[u8]) -> pcr_igtl::Received {
    let mut decoder = Decoder::new();
    let mut messages = decoder.feed(bytes).unwrap();
    assert_eq!(messages.len(), 1, "{:?}", decoder.counts());
    decoder.finish().unwrap();
    messages.remove(0)
}

#[test]
fn pyigtl_crc_is_our_crc64_of_the_body() {
    let bytes = hex(PYIGTL_V1_ROTATED);
    let crc = u64::from_be_bytes(bytes[50..58].try_into().unwrap());
    assert_eq!(crc, 0x5a2d_9844_a855_a7fc);
    assert_eq!(CRC64.checksum(&bytes[HEADER_LEN..]), crc);
}

#[test]
fn decodes_a_pyigtl_version_1_transform() {
    let received = decode_one(&hex(PYIGTL_V1_ROTATED));
    assert_eq!(received.header.version, HeaderVersion::V1);
    assert_eq!(received.header.device, name("Tip"));
    assert_eq!(received.header.timestamp, at(1.5));
    assert_eq!(received.header.body_size, 48);
    assert_eq!(received.envelope, Envelope::V1);
    let expected = pose(
        0.010,
        -0.0205,
        0.30025,
        Vector3::z(),
        std::f64::consts::FRAC_PI_2,
    );
    let Message::Transform(got) = received.message else {
        panic!("not a transform: {received:?}");
    };
    assert!(close(&got, &expected, 1e-9), "{got:?}");
}

#[test]
fn decodes_a_pyigtl_version_2_transform_with_metadata() {
    let received = decode_one(&hex(PYIGTL_V2_ROTATED));
    assert_eq!(received.header.version, HeaderVersion::V2);
    assert_eq!(
        received.envelope,
        Envelope::V2 {
            message_id: 7,
            metadata: unit_mm()
        }
    );
    assert_eq!(
        received.message,
        decode_one(&hex(PYIGTL_V1_ROTATED)).message
    );
}

#[test]
fn encodes_the_same_bytes_as_pyigtl() {
    let pose = Isometry3::translation(0.001, 0.002, 0.003);
    let device = name("GripperToRobotBase");
    let message = Message::Transform(pose);
    let v1 = encode(&device, at(2.25), &Envelope::V1, &message).unwrap();
    assert_eq!(v1, hex(PYIGTL_V1_IDENTITY));
    let v2 = Envelope::V2 {
        message_id: 9,
        metadata: unit_mm(),
    };
    assert_eq!(
        encode(&device, at(2.25), &v2, &message).unwrap(),
        hex(PYIGTL_V2_IDENTITY)
    );
}

#[test]
fn a_pyigtl_string_message_is_skipped_and_counted() {
    let mut stream = hex(PYIGTL_STRING);
    stream.extend(hex(PYIGTL_V1_ROTATED));
    let mut decoder = Decoder::new();
    let messages = decoder.feed(&stream).unwrap();
    assert_eq!(messages.len(), 1);
    assert_eq!(decoder.counts().unknown_type, 1);
    assert_eq!(decoder.last_unknown_type().unwrap().as_str(), "STRING");
    decoder.finish().unwrap();
}
