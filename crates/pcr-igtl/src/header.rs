//! The 58-byte OpenIGTLink header (all fields big-endian), the names it carries, its
//! 32.32 fixed-point timestamp and the CRC-64 of the body.
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 2 | header version (1: OpenIGTLink 1 and 2; 2: version 3 extended header) |
//! | 2 | 12 | type name, ASCII, NUL-padded |
//! | 14 | 20 | device name, ASCII, NUL-padded |
//! | 34 | 8 | timestamp: seconds (u32) then fraction of a second (u32, units of 2^-32 s) |
//! | 42 | 8 | body size in bytes |
//! | 50 | 8 | CRC-64 (ECMA-182) of the body |

use std::fmt;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use crc::{Crc, CRC_64_ECMA_182};

/// Header bytes in front of every body.
pub const HEADER_LEN: usize = 58;
/// Most bytes of a type name.
pub const TYPE_NAME_LEN: usize = 12;
/// Most bytes of a device name.
pub const DEVICE_NAME_LEN: usize = 20;

/// The body checksum of OpenIGTLink: CRC-64 with the ECMA-182 polynomial
/// 0x42F0E1EBA9EA3693, not reflected, init and xorout 0 (check value 0x6C40DF5F0B497347),
/// the same parameters as the reference library's `igtl_util` and pyigtl's `crcmod` setup.
pub const CRC64: Crc<u64> = Crc::<u64>::new(&CRC_64_ECMA_182);

/// The header format: version 1 (OpenIGTLink 1 and 2) has the body alone, version 2
/// (OpenIGTLink 3) an extended header and metadata around the content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HeaderVersion {
    /// Header version 1: the body is the content.
    V1,
    /// Header version 2: extended header, content, metadata header, metadata.
    V2,
}

impl HeaderVersion {
    /// The number in the header's first field.
    pub fn number(self) -> u16 {
        match self {
            HeaderVersion::V1 => 1,
            HeaderVersion::V2 => 2,
        }
    }

    fn from_number(number: u16) -> Result<Self, HeaderError> {
        match number {
            1 => Ok(HeaderVersion::V1),
            2 => Ok(HeaderVersion::V2),
            other => Err(HeaderError::Version(other)),
        }
    }
}

/// Why a name cannot go into a header field.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    /// Longer than the field.
    #[error("name of {len} bytes does not fit the {max}-byte field")]
    TooLong {
        /// Bytes of the name.
        len: usize,
        /// Bytes of the field.
        max: usize,
    },
    /// A byte that is not printable ASCII (space to `~`).
    #[error("byte {byte:#04x} at {at} is not printable ASCII")]
    NotAscii {
        /// The byte.
        byte: u8,
        /// Its index in the name.
        at: usize,
    },
    /// A byte other than NUL after the NUL that ends the name in the field.
    #[error("byte {byte:#04x} at {at} follows the NUL that ends the name")]
    Padding {
        /// The byte.
        byte: u8,
        /// Its index in the field.
        at: usize,
    },
}

/// A name of at most `MAX` printable ASCII bytes, as the header's fixed-size, NUL-padded
/// name fields hold them. Checked when made, so every name encodes.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct AsciiName<const MAX: usize>(String);

/// A device name (the stream a message belongs to, e.g. `StylusToTracker`): at most 20
/// ASCII bytes.
pub type DeviceName = AsciiName<DEVICE_NAME_LEN>;
/// A message type name (`TRANSFORM`, `STATUS`, ...): at most 12 ASCII bytes.
pub type TypeName = AsciiName<TYPE_NAME_LEN>;

impl<const MAX: usize> AsciiName<MAX> {
    /// Checks `name`: at most `MAX` bytes, each printable ASCII.
    pub fn new(name: &str) -> Result<Self, NameError> {
        if name.len() > MAX {
            return Err(NameError::TooLong {
                len: name.len(),
                max: MAX,
            });
        }
        if let Some((at, &byte)) = name
            .as_bytes()
            .iter()
            .enumerate()
            .find(|(_, b)| !(b' '..=b'~').contains(*b))
        {
            return Err(NameError::NotAscii { byte, at });
        }
        Ok(Self(name.to_owned()))
    }

    /// A name this crate spells as a constant (a type name such as `TRANSFORM`); checked
    /// in debug builds and tests.
    pub(crate) fn constant(name: &'static str) -> Self {
        debug_assert!(Self::new(name).is_ok(), "invalid constant name {name}");
        Self(name.to_owned())
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The field as sent: the name, then NUL bytes up to `MAX`.
    fn to_field(&self) -> [u8; MAX] {
        let mut field = [0u8; MAX];
        field[..self.0.len()].copy_from_slice(self.0.as_bytes());
        field
    }

    /// Reads a received field: the name ends at the first NUL (or fills the field) and only
    /// NULs may follow it.
    fn from_field(field: &[u8]) -> Result<Self, NameError> {
        let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
        if let Some((at, &byte)) = field.iter().enumerate().skip(end).find(|(_, &b)| b != 0) {
            return Err(NameError::Padding { byte, at });
        }
        // Printable ASCII was checked byte by byte, so this is valid UTF-8.
        let name = String::from_utf8_lossy(&field[..end]);
        Self::new(&name)
    }
}

impl<const MAX: usize> fmt::Display for AsciiName<MAX> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// A header timestamp: 32.32 fixed-point seconds (OpenIGTLink sends the seconds since the
/// Unix epoch of the sender's clock, or of the tracker's own clock as PLUS relays it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct Timestamp(u64);

impl Timestamp {
    /// The timestamp of the raw 64-bit field (seconds in the high 32 bits).
    pub fn from_bits(bits: u64) -> Self {
        Self(bits)
    }

    /// The raw 64-bit field.
    pub fn to_bits(self) -> u64 {
        self.0
    }

    /// The nearest timestamp to `time` since the epoch; `None` past 2^32 s.
    pub fn from_duration(time: Duration) -> Option<Self> {
        let seconds = u32::try_from(time.as_secs()).ok()?;
        // Nanoseconds to units of 2^-32 s, rounded; below 10^9 ns it stays below 2^32.
        let fraction = (u64::from(time.subsec_nanos()) << 32).div_ceil(1_000_000_000);
        let fraction = u32::try_from(fraction).unwrap_or(u32::MAX);
        Some(Self((u64::from(seconds) << 32) | u64::from(fraction)))
    }

    /// The time since the epoch, to the nanosecond below.
    pub fn to_duration(self) -> Duration {
        let nanos = ((self.0 & u64::from(u32::MAX)) * 1_000_000_000) >> 32;
        // `nanos` < 10^9 because the fraction is below 2^32.
        Duration::new(self.0 >> 32, u32::try_from(nanos).unwrap_or(999_999_999))
    }

    /// The timestamp of `time` (a clock before the epoch or past 2106 gives `None`).
    pub fn from_system_time(time: SystemTime) -> Option<Self> {
        Self::from_duration(time.duration_since(UNIX_EPOCH).ok()?)
    }

    /// Seconds since the epoch as a float (for logs and JSON).
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / 4_294_967_296.0
    }
}

/// A parsed header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// Header format of the message.
    pub version: HeaderVersion,
    /// Message type.
    pub type_name: TypeName,
    /// Device (stream) name.
    pub device: DeviceName,
    /// The sender's timestamp.
    pub timestamp: Timestamp,
    /// Bytes of body after the header.
    pub body_size: u64,
    /// CRC-64 of the body as sent.
    pub crc: u64,
}

/// Why 58 bytes are not a header. Framing cannot be trusted after one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HeaderError {
    /// A header version other than 1 or 2.
    #[error("header version {0} is neither 1 nor 2")]
    Version(u16),
    /// An empty or malformed type name.
    #[error("type name: {0}")]
    TypeName(NameError),
    /// The type name field is all NUL.
    #[error("empty type name")]
    EmptyType,
    /// A malformed device name.
    #[error("device name: {0}")]
    DeviceName(NameError),
}

impl Header {
    /// A header for `body` of the given type, device and time, with its size and CRC.
    pub fn for_body(
        version: HeaderVersion,
        type_name: TypeName,
        device: DeviceName,
        timestamp: Timestamp,
        body: &[u8],
    ) -> Self {
        Self {
            version,
            type_name,
            device,
            timestamp,
            body_size: body.len() as u64,
            crc: CRC64.checksum(body),
        }
    }

    /// The 58 wire bytes.
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let mut out = [0u8; HEADER_LEN];
        out[0..2].copy_from_slice(&self.version.number().to_be_bytes());
        out[2..14].copy_from_slice(&self.type_name.to_field());
        out[14..34].copy_from_slice(&self.device.to_field());
        out[34..42].copy_from_slice(&self.timestamp.to_bits().to_be_bytes());
        out[42..50].copy_from_slice(&self.body_size.to_be_bytes());
        out[50..58].copy_from_slice(&self.crc.to_be_bytes());
        out
    }

    /// Parses the 58 wire bytes.
    pub fn decode(bytes: &[u8; HEADER_LEN]) -> Result<Self, HeaderError> {
        let version = HeaderVersion::from_number(u16::from_be_bytes([bytes[0], bytes[1]]))?;
        let type_name = TypeName::from_field(&bytes[2..14]).map_err(HeaderError::TypeName)?;
        if type_name.as_str().is_empty() {
            return Err(HeaderError::EmptyType);
        }
        let device = DeviceName::from_field(&bytes[14..34]).map_err(HeaderError::DeviceName)?;
        Ok(Self {
            version,
            type_name,
            device,
            timestamp: Timestamp::from_bits(be_u64(&bytes[34..42])),
            body_size: be_u64(&bytes[42..50]),
            crc: be_u64(&bytes[50..58]),
        })
    }
}

/// The big-endian u64 of 8 bytes.
pub(crate) fn be_u64(bytes: &[u8]) -> u64 {
    let mut word = [0u8; 8];
    word.copy_from_slice(&bytes[..8]);
    u64::from_be_bytes(word)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    #[test]
    fn crc64_is_the_ecma_182_check_value() {
        assert_eq!(CRC64.checksum(b"123456789"), 0x6C40_DF5F_0B49_7347);
    }

    #[test]
    fn names_are_checked() {
        assert!(DeviceName::new("GripperToRobotBase").is_ok());
        assert!(DeviceName::new("").is_ok());
        assert_eq!(
            DeviceName::new("ABCDEFGHIJKLMNOPQRSTU"),
            Err(NameError::TooLong { len: 21, max: 20 })
        );
        assert_eq!(
            DeviceName::new("Tipé"),
            Err(NameError::NotAscii { byte: 0xC3, at: 3 })
        );
        assert_eq!(
            DeviceName::new("a\tb"),
            Err(NameError::NotAscii { byte: 0x09, at: 1 })
        );
        // A full-width name has no NUL at all.
        let full = DeviceName::new("ABCDEFGHIJKLMNOPQRST").unwrap();
        assert_eq!(DeviceName::from_field(&full.to_field()).unwrap(), full);
    }

    #[test]
    fn a_byte_after_the_terminating_nul_is_malformed() {
        let mut field = DeviceName::new("Tip").unwrap().to_field();
        field[10] = b'x';
        assert_eq!(
            DeviceName::from_field(&field),
            Err(NameError::Padding { byte: b'x', at: 10 })
        );
    }

    #[test]
    fn timestamp_is_32_32_fixed_point() {
        let t = Timestamp::from_duration(Duration::from_millis(1500)).unwrap();
        assert_eq!(t.to_bits(), 0x0000_0001_8000_0000);
        assert_eq!(t.to_duration(), Duration::from_millis(1500));
        assert_eq!(t.as_secs_f64(), 1.5);
        let t = Timestamp::from_duration(Duration::new(1_766_000_000, 123_456_789)).unwrap();
        assert_eq!(t.to_duration(), Duration::new(1_766_000_000, 123_456_789));
        assert_eq!(Timestamp::from_duration(Duration::from_secs(1 << 32)), None);
    }

    #[test]
    fn header_layout_is_big_endian_at_the_documented_offsets() {
        let header = Header {
            version: HeaderVersion::V2,
            type_name: TypeName::new("STATUS").unwrap(),
            device: DeviceName::new("Dev").unwrap(),
            timestamp: Timestamp::from_bits(0x0102_0304_0506_0708),
            body_size: 0x1122,
            crc: 0xA1A2_A3A4_A5A6_A7A8,
        };
        let bytes = header.encode();
        let mut expected = Vec::new();
        expected.extend_from_slice(&[0x00, 0x02]);
        expected.extend_from_slice(b"STATUS\0\0\0\0\0\0");
        expected.extend_from_slice(b"Dev\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0");
        expected.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8]);
        expected.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0x11, 0x22]);
        expected.extend_from_slice(&[0xA1, 0xA2, 0xA3, 0xA4, 0xA5, 0xA6, 0xA7, 0xA8]);
        assert_eq!(bytes.to_vec(), expected);
        assert_eq!(Header::decode(&bytes).unwrap(), header);
    }

    #[test]
    fn malformed_headers_are_errors() {
        let good = Header::for_body(
            HeaderVersion::V1,
            TypeName::new("TRANSFORM").unwrap(),
            DeviceName::new("Tip").unwrap(),
            Timestamp::default(),
            &[],
        )
        .encode();
        let mut bad = good;
        bad[1] = 3;
        assert_eq!(Header::decode(&bad), Err(HeaderError::Version(3)));
        let mut bad = good;
        bad[2..14].fill(0);
        assert_eq!(Header::decode(&bad), Err(HeaderError::EmptyType));
        let mut bad = good;
        bad[3] = 0xFF;
        assert!(matches!(
            Header::decode(&bad),
            Err(HeaderError::TypeName(NameError::NotAscii { .. }))
        ));
        let mut bad = good;
        bad[20] = 0x01;
        assert!(matches!(
            Header::decode(&bad),
            Err(HeaderError::DeviceName(NameError::Padding { .. }))
        ));
    }
}
