//! The body of a header-version-2 message (OpenIGTLink 3), as pyigtl and the reference
//! library write it:
//!
//! | part | bytes |
//! | --- | --- |
//! | extended header | extended header size (u16, 12), metadata header size (u16), metadata size (u32), message id (u32) |
//! | content | what a version-1 body would be |
//! | metadata header | entry count (u16), then per entry: key size (u16), value encoding (u16, IANA: 3 ASCII, 106 UTF-8), value size (u32) |
//! | metadata | every key then its value, in entry order |
//!
//! The metadata header size counts the entry count too (2 + 8 per entry); 0 means no
//! metadata at all.

use crate::content::EncodeError;

/// Bytes of the extended header this crate writes (and the least it reads).
pub const EXTENDED_HEADER_LEN: usize = 12;
/// Bytes of one metadata header entry.
const ENTRY_LEN: usize = 8;
/// IANA character set number of US-ASCII.
const ASCII: u16 = 3;
/// IANA character set number of UTF-8.
const UTF8: u16 = 106;

/// One metadata key/value pair (text only: ASCII or UTF-8 values).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MetadataEntry {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// How a message is framed around its content.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Envelope {
    /// Header version 1: the body is the content.
    V1,
    /// Header version 2: extended header with a message id, and metadata.
    V2 {
        /// The sender's message id.
        message_id: u32,
        /// The metadata, in order.
        metadata: Vec<MetadataEntry>,
    },
}

/// Why a version-2 body does not split into extended header, content and metadata (the
/// message is dropped and counted; its body size still frames the stream).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ExtendedError {
    /// The extended header size is below 12 or past the body.
    #[error("extended header of {size} bytes in a body of {body}")]
    HeaderSize {
        /// Extended header size field (or the body size when shorter than 12).
        size: usize,
        /// Body bytes.
        body: usize,
    },
    /// The metadata sizes do not fit in the body after the extended header.
    #[error("metadata of {size} bytes does not fit in the {room} bytes after the extended header")]
    MetadataSize {
        /// Metadata header plus metadata bytes.
        size: usize,
        /// Bytes after the extended header.
        room: usize,
    },
    /// The metadata header disagrees with its own entry count or with the metadata size.
    #[error("metadata index inconsistent with its sizes")]
    MetadataIndex,
    /// A value in an encoding other than ASCII or UTF-8.
    #[error("metadata value encoding {0} is neither ASCII (3) nor UTF-8 (106)")]
    Encoding(u16),
    /// A key or value that is not valid text.
    #[error("metadata text is not UTF-8")]
    Text,
}

/// A version-2 body split into its parts.
#[derive(Debug)]
pub(crate) struct Parts<'a> {
    /// The content between extended header and metadata.
    pub(crate) content: &'a [u8],
    /// Message id and metadata.
    pub(crate) envelope: Envelope,
}

/// Splits a version-2 body.
pub(crate) fn split(body: &[u8]) -> Result<Parts<'_>, ExtendedError> {
    if body.len() < EXTENDED_HEADER_LEN {
        return Err(ExtendedError::HeaderSize {
            size: body.len(),
            body: body.len(),
        });
    }
    let header_size = usize::from(be_u16(&body[0..2]));
    let index_size = usize::from(be_u16(&body[2..4]));
    let metadata_size = be_u32(&body[4..8]) as usize;
    let message_id = be_u32(&body[8..12]);
    if !(EXTENDED_HEADER_LEN..=body.len()).contains(&header_size) {
        return Err(ExtendedError::HeaderSize {
            size: header_size,
            body: body.len(),
        });
    }
    let room = body.len() - header_size;
    let size = index_size.saturating_add(metadata_size);
    if size > room {
        return Err(ExtendedError::MetadataSize { size, room });
    }
    let content_end = body.len() - size;
    let metadata = parse_metadata(
        &body[content_end..content_end + index_size],
        &body[content_end + index_size..],
    )?;
    Ok(Parts {
        content: &body[header_size..content_end],
        envelope: Envelope::V2 {
            message_id,
            metadata,
        },
    })
}

/// The entries of a metadata header (`index`) and the keys and values it indexes.
fn parse_metadata(index: &[u8], data: &[u8]) -> Result<Vec<MetadataEntry>, ExtendedError> {
    if index.is_empty() {
        return if data.is_empty() {
            Ok(Vec::new())
        } else {
            Err(ExtendedError::MetadataIndex)
        };
    }
    if index.len() < 2 {
        return Err(ExtendedError::MetadataIndex);
    }
    let count = usize::from(be_u16(&index[0..2]));
    if index.len() != 2 + count * ENTRY_LEN {
        return Err(ExtendedError::MetadataIndex);
    }
    let mut entries = Vec::with_capacity(count);
    let mut rest = data;
    for entry in index[2..].chunks_exact(ENTRY_LEN) {
        let key_size = usize::from(be_u16(&entry[0..2]));
        let encoding = be_u16(&entry[2..4]);
        let value_size = be_u32(&entry[4..8]) as usize;
        if encoding != ASCII && encoding != UTF8 {
            return Err(ExtendedError::Encoding(encoding));
        }
        let key = take_text(&mut rest, key_size)?;
        let value = take_text(&mut rest, value_size)?;
        entries.push(MetadataEntry { key, value });
    }
    if rest.is_empty() {
        Ok(entries)
    } else {
        Err(ExtendedError::MetadataIndex)
    }
}

/// Takes `len` bytes of UTF-8 text off the front of `rest`.
fn take_text(rest: &mut &[u8], len: usize) -> Result<String, ExtendedError> {
    if rest.len() < len {
        return Err(ExtendedError::MetadataIndex);
    }
    let (text, tail) = rest.split_at(len);
    *rest = tail;
    String::from_utf8(text.to_vec()).map_err(|_| ExtendedError::Text)
}

/// The version-2 body around `content`.
pub(crate) fn wrap(
    content: &[u8],
    message_id: u32,
    metadata: &[MetadataEntry],
) -> Result<Vec<u8>, EncodeError> {
    let count = u16::try_from(metadata.len()).map_err(|_| EncodeError::Metadata)?;
    let mut index = count.to_be_bytes().to_vec();
    let mut data = Vec::new();
    for entry in metadata {
        let key_size = u16::try_from(entry.key.len()).map_err(|_| EncodeError::Metadata)?;
        let value_size = u32::try_from(entry.value.len()).map_err(|_| EncodeError::Metadata)?;
        let encoding = if entry.value.is_ascii() { ASCII } else { UTF8 };
        index.extend_from_slice(&key_size.to_be_bytes());
        index.extend_from_slice(&encoding.to_be_bytes());
        index.extend_from_slice(&value_size.to_be_bytes());
        data.extend_from_slice(entry.key.as_bytes());
        data.extend_from_slice(entry.value.as_bytes());
    }
    let index_size = u16::try_from(index.len()).map_err(|_| EncodeError::Metadata)?;
    let data_size = u32::try_from(data.len()).map_err(|_| EncodeError::Metadata)?;
    let mut body =
        Vec::with_capacity(EXTENDED_HEADER_LEN + content.len() + index.len() + data.len());
    body.extend_from_slice(&(EXTENDED_HEADER_LEN as u16).to_be_bytes());
    body.extend_from_slice(&index_size.to_be_bytes());
    body.extend_from_slice(&data_size.to_be_bytes());
    body.extend_from_slice(&message_id.to_be_bytes());
    body.extend_from_slice(content);
    body.extend_from_slice(&index);
    body.extend_from_slice(&data);
    Ok(body)
}

fn be_u16(bytes: &[u8]) -> u16 {
    u16::from_be_bytes([bytes[0], bytes[1]])
}

fn be_u32(bytes: &[u8]) -> u32 {
    u32::from_be_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    fn unit_mm() -> Vec<MetadataEntry> {
        vec![MetadataEntry {
            key: "Unit".into(),
            value: "mm".into(),
        }]
    }

    #[test]
    fn layout_matches_the_table() {
        let body = wrap(b"CONTENT", 7, &unit_mm()).unwrap();
        let mut expected = vec![0, 12, 0, 10, 0, 0, 0, 6, 0, 0, 0, 7];
        expected.extend_from_slice(b"CONTENT");
        expected.extend_from_slice(&[0, 1, 0, 4, 0, 3, 0, 0, 0, 2]);
        expected.extend_from_slice(b"Unitmm");
        assert_eq!(body, expected);
        let parts = split(&body).unwrap();
        assert_eq!(parts.content, b"CONTENT");
        assert_eq!(
            parts.envelope,
            Envelope::V2 {
                message_id: 7,
                metadata: unit_mm()
            }
        );
    }

    #[test]
    fn no_metadata_as_zero_or_as_an_empty_index() {
        let empty = wrap(b"C", 1, &[]).unwrap();
        assert_eq!(&empty[2..4], &[0, 2]);
        assert_eq!(split(&empty).unwrap().content, b"C");
        let mut zero = vec![0, 12, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1];
        zero.push(b'C');
        assert_eq!(split(&zero).unwrap().content, b"C");
    }

    #[test]
    fn inconsistent_sizes_are_errors() {
        let good = wrap(b"CONTENT", 7, &unit_mm()).unwrap();
        assert!(matches!(
            split(&good[..11]),
            Err(ExtendedError::HeaderSize { .. })
        ));
        let mut bad = good.clone();
        bad[1] = 11;
        assert!(matches!(
            split(&bad),
            Err(ExtendedError::HeaderSize { size: 11, .. })
        ));
        let mut bad = good.clone();
        bad[4..8].copy_from_slice(&u32::MAX.to_be_bytes());
        assert!(matches!(
            split(&bad),
            Err(ExtendedError::MetadataSize { .. })
        ));
        let mut bad = good.clone();
        bad[7] = 5; // metadata one byte shorter than its entries say
        assert_eq!(split(&bad).unwrap_err(), ExtendedError::MetadataIndex);
        let mut bad = good.clone();
        let encoding_at = good.len() - 6 - 10 + 4;
        bad[encoding_at..encoding_at + 2].copy_from_slice(&1015u16.to_be_bytes());
        assert_eq!(split(&bad).unwrap_err(), ExtendedError::Encoding(1015));
        let mut bad = good;
        let last = bad.len() - 1;
        bad[last] = 0xFF;
        assert_eq!(split(&bad).unwrap_err(), ExtendedError::Text);
    }
}
