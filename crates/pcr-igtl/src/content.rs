//! The message contents this crate reads and writes: TRANSFORM (a pose) and STATUS.
//!
//! TRANSFORM content is 12 big-endian float32: the rotation column by column (R11 R21 R31
//! R12 R22 R32 R13 R23 R33), then the translation in millimetres. The API carries poses as
//! [`Isometry3`] in metres; millimetres exist only in these bytes.
//!
//! STATUS content is code (u16), subcode (i64), error name (20 bytes, NUL-padded), then
//! the status message up to a terminating NUL.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use crate::header::{DeviceName, NameError, TypeName};

/// TRANSFORM content bytes.
pub const TRANSFORM_LEN: usize = 48;
/// STATUS content bytes before the status message.
pub const STATUS_FIXED_LEN: usize = 30;
/// Millimetres per metre: TRANSFORM translations are sent in millimetres.
const MM_PER_M: f64 = 1000.0;
/// Largest element of |RᵀR − I| (and largest |det R − 1|) a received rotation may have.
/// Float32 rounding of an exact rotation stays below 1e-6; a tracker's own
/// orthonormalisation well below 1e-4. A larger error is a scaled, sheared or corrupted
/// matrix, not a rotation.
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// The content types this crate decodes; every other type name is skipped and counted.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// A pose (TRANSFORM): the device frame in the reference frame, translation in metres.
    Transform(Isometry3<f64>),
    /// A STATUS.
    Status(Status),
}

/// A STATUS message (3D Slicer and PLUS send them, e.g. in answer to a request).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Status {
    /// Status code (1 is OK; 0 invalid, 2 unknown error, 3 panic, 4 not found, ...).
    pub code: u16,
    /// Device-specific subcode.
    pub subcode: i64,
    /// Short error name (at most 20 ASCII bytes).
    pub error_name: DeviceName,
    /// Free status text (without NUL).
    pub message: String,
}

/// Why content does not decode into a [`Message`] (the message is dropped and counted).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContentError {
    /// The content has the wrong size for its type.
    #[error("{type_name} content of {len} bytes, expected {expected}")]
    Size {
        /// Type of the message.
        type_name: &'static str,
        /// Bytes received.
        len: usize,
        /// Bytes the type needs (the least, for STATUS).
        expected: usize,
    },
    /// A NaN or infinite element.
    #[error("non-finite element in a TRANSFORM")]
    NonFinite,
    /// The 3x3 part is not a proper rotation within [`ROTATION_TOLERANCE`].
    #[error("TRANSFORM rotation off by {error:.3e} (tolerance {ROTATION_TOLERANCE:e})")]
    NotRotation {
        /// Largest element of |RᵀR − I| or |det R − 1|.
        error: f64,
    },
    /// The STATUS error name is not a valid name.
    #[error("STATUS error name: {0}")]
    ErrorName(NameError),
    /// The STATUS message has no terminating NUL or is not UTF-8.
    #[error("STATUS message is not a NUL-terminated UTF-8 string")]
    StatusText,
}

/// Why a message cannot be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// A pose with a NaN or infinite element (or a translation past float32's range).
    #[error("pose with a non-finite element cannot be sent")]
    NonFinite,
    /// The STATUS message contains a NUL.
    #[error("STATUS message contains a NUL byte")]
    StatusNul,
    /// Version-2 metadata past its size fields (65535 entries, keys of 65535 bytes).
    #[error("metadata too large for its size fields")]
    Metadata,
}

impl Message {
    /// The header type name of this content.
    pub fn type_name(&self) -> TypeName {
        match self {
            Message::Transform(_) => transform_type(),
            Message::Status(_) => status_type(),
        }
    }

    /// The content bytes.
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        match self {
            Message::Transform(pose) => encode_transform(pose).map(Vec::from),
            Message::Status(status) => encode_status(status),
        }
    }
}

/// The content types this crate reads, told from a header's type name before the body is
/// read (the body of any other type is skipped unbuffered).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// TRANSFORM.
    Transform,
    /// STATUS.
    Status,
}

impl Kind {
    /// The kind of `type_name`; `None` for a type this crate does not read.
    pub fn of(type_name: &TypeName) -> Option<Self> {
        match type_name.as_str() {
            TRANSFORM => Some(Kind::Transform),
            STATUS => Some(Kind::Status),
            _ => None,
        }
    }

    /// Decodes content of this kind.
    pub fn decode(self, content: &[u8]) -> Result<Message, ContentError> {
        match self {
            Kind::Transform => decode_transform(content).map(Message::Transform),
            Kind::Status => decode_status(content).map(Message::Status),
        }
    }
}

const TRANSFORM: &str = "TRANSFORM";
const STATUS: &str = "STATUS";

fn transform_type() -> TypeName {
    TypeName::constant(TRANSFORM)
}

fn status_type() -> TypeName {
    TypeName::constant(STATUS)
}

/// The 48 content bytes of `pose`.
fn encode_transform(pose: &Isometry3<f64>) -> Result<[u8; TRANSFORM_LEN], EncodeError> {
    let rotation = pose.rotation.to_rotation_matrix();
    let translation_mm = pose.translation.vector * MM_PER_M;
    let values = rotation.matrix().iter().chain(translation_mm.iter());
    let mut out = [0u8; TRANSFORM_LEN];
    for (slot, &value) in out.chunks_exact_mut(4).zip(values) {
        let value = value as f32;
        if !value.is_finite() {
            return Err(EncodeError::NonFinite);
        }
        slot.copy_from_slice(&value.to_be_bytes());
    }
    Ok(out)
}

/// The pose of 48 content bytes, its rotation checked and re-orthonormalised.
fn decode_transform(content: &[u8]) -> Result<Isometry3<f64>, ContentError> {
    if content.len() != TRANSFORM_LEN {
        return Err(ContentError::Size {
            type_name: TRANSFORM,
            len: content.len(),
            expected: TRANSFORM_LEN,
        });
    }
    let mut values = [0.0f64; 12];
    for (value, bytes) in values.iter_mut().zip(content.chunks_exact(4)) {
        let raw = f32::from_be_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]);
        if !raw.is_finite() {
            return Err(ContentError::NonFinite);
        }
        *value = f64::from(raw);
    }
    // Column-major, as nalgebra stores matrices.
    let rotation = Matrix3::from_column_slice(&values[..9]);
    let error = rotation_error(&rotation);
    if error > ROTATION_TOLERANCE {
        return Err(ContentError::NotRotation { error });
    }
    let translation = Vector3::new(values[9], values[10], values[11]) / MM_PER_M;
    Ok(Isometry3::from_parts(
        Translation3::from(translation),
        UnitQuaternion::from_matrix(&rotation),
    ))
}

/// How far `m` is from a proper rotation: the largest of |RᵀR − I| and |det R − 1|.
fn rotation_error(m: &Matrix3<f64>) -> f64 {
    let orthonormality = (m.transpose() * m - Matrix3::identity()).amax();
    orthonormality.max((m.determinant() - 1.0).abs())
}

fn encode_status(status: &Status) -> Result<Vec<u8>, EncodeError> {
    if status.message.contains('\0') {
        return Err(EncodeError::StatusNul);
    }
    let mut out = Vec::with_capacity(STATUS_FIXED_LEN + status.message.len() + 1);
    out.extend_from_slice(&status.code.to_be_bytes());
    out.extend_from_slice(&status.subcode.to_be_bytes());
    let mut name = [0u8; 20];
    let bytes = status.error_name.as_str().as_bytes();
    name[..bytes.len()].copy_from_slice(bytes);
    out.extend_from_slice(&name);
    out.extend_from_slice(status.message.as_bytes());
    out.push(0);
    Ok(out)
}

fn decode_status(content: &[u8]) -> Result<Status, ContentError> {
    if content.len() < STATUS_FIXED_LEN {
        return Err(ContentError::Size {
            type_name: STATUS,
            len: content.len(),
            expected: STATUS_FIXED_LEN,
        });
    }
    let code = u16::from_be_bytes([content[0], content[1]]);
    let subcode = i64::from_be_bytes(crate::header::be_u64(&content[2..10]).to_be_bytes());
    let error_name = name_of_field(&content[10..30])?;
    let text = &content[STATUS_FIXED_LEN..];
    let message = match text.iter().position(|&b| b == 0) {
        Some(end) => std::str::from_utf8(&text[..end]).map_err(|_| ContentError::StatusText)?,
        // An empty message may come without its NUL.
        None if text.is_empty() => "",
        None => return Err(ContentError::StatusText),
    };
    Ok(Status {
        code,
        subcode,
        error_name,
        message: message.to_owned(),
    })
}

/// A NUL-padded 20-byte name field of a STATUS body (padding after the name is not judged:
/// senders leave stale bytes there).
fn name_of_field(field: &[u8]) -> Result<DeviceName, ContentError> {
    let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
    let name = std::str::from_utf8(&field[..end]).map_err(|_| ContentError::StatusText)?;
    DeviceName::new(name).map_err(ContentError::ErrorName)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use nalgebra::Rotation3;

    fn be_floats(values: &[f32]) -> Vec<u8> {
        values.iter().flat_map(|v| v.to_be_bytes()).collect()
    }

    #[test]
    fn transform_is_column_major_rotation_then_translation_in_mm() {
        // 90 degrees about z, translation (10, -20.5, 300.25) mm.
        let pose = Isometry3::from_parts(
            Translation3::new(0.010, -0.0205, 0.30025),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        );
        let bytes = Message::Transform(pose).encode().unwrap();
        let expected = be_floats(&[
            0.0, 1.0, 0.0, // first column
            -1.0, 0.0, 0.0, // second column
            0.0, 0.0, 1.0, // third column
            10.0, -20.5, 300.25,
        ]);
        // cos(pi/2) is 6e-17, not 0, before the float32 rounding; compare as floats.
        let got: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_be_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        let want: Vec<f32> = expected
            .chunks_exact(4)
            .map(|b| f32::from_be_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-6, "{got:?} vs {want:?}");
        }
        let back = decode_transform(&expected).unwrap();
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-9);
        assert!(back.rotation.angle_to(&pose.rotation) < 1e-9);
    }

    #[test]
    fn non_finite_and_non_rotation_matrices_are_rejected() {
        let identity = [1.0f32, 0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0.];
        for (at, bad) in [(0, f32::NAN), (4, f32::INFINITY), (11, f32::NEG_INFINITY)] {
            let mut values = identity;
            values[at] = bad;
            assert_eq!(
                decode_transform(&be_floats(&values)),
                Err(ContentError::NonFinite)
            );
        }
        // Scaled by 1.01: off by 0.02 in RᵀR.
        let mut scaled = identity;
        scaled[0] = 1.01;
        assert!(matches!(
            decode_transform(&be_floats(&scaled)),
            Err(ContentError::NotRotation { .. })
        ));
        // A reflection is orthonormal but has det -1.
        let mut mirrored = identity;
        mirrored[8] = -1.0;
        assert!(matches!(
            decode_transform(&be_floats(&mirrored)),
            Err(ContentError::NotRotation { error }) if (error - 2.0).abs() < 1e-9
        ));
        // A rotation rounded to float32 and off by 1e-4 still passes.
        let mut nearly = identity;
        nearly[1] = 1e-4;
        assert!(decode_transform(&be_floats(&nearly)).is_ok());
        assert!(matches!(
            decode_transform(&be_floats(&identity[..11])),
            Err(ContentError::Size { len: 44, .. })
        ));
    }

    #[test]
    fn a_pose_that_does_not_fit_float32_is_not_encoded() {
        let far = Isometry3::translation(1e36, 0.0, 0.0);
        assert_eq!(
            Message::Transform(far).encode(),
            Err(EncodeError::NonFinite)
        );
        let nan = Isometry3::translation(f64::NAN, 0.0, 0.0);
        assert_eq!(
            Message::Transform(nan).encode(),
            Err(EncodeError::NonFinite)
        );
        let rotation = Rotation3::from_euler_angles(0.1, 0.2, 0.3);
        assert!(Message::Transform(Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_rotation_matrix(&rotation)
        ))
        .encode()
        .is_ok());
    }

    #[test]
    fn status_layout() {
        let status = Status {
            code: 1,
            subcode: -2,
            error_name: DeviceName::new("OK").unwrap(),
            message: "ready".into(),
        };
        let bytes = Message::Status(status.clone()).encode().unwrap();
        let mut expected = vec![0x00, 0x01];
        expected.extend_from_slice(&(-2i64).to_be_bytes());
        expected.extend_from_slice(b"OK\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0");
        expected.extend_from_slice(b"ready\0");
        assert_eq!(bytes, expected);
        assert_eq!(decode_status(&bytes).unwrap(), status);
        // Without any message and without its NUL.
        let short = decode_status(&expected[..STATUS_FIXED_LEN]).unwrap();
        assert_eq!(short.message, "");
        assert_eq!(
            decode_status(&expected[..STATUS_FIXED_LEN + 3]),
            Err(ContentError::StatusText)
        );
        assert!(matches!(
            decode_status(&expected[..29]),
            Err(ContentError::Size { len: 29, .. })
        ));
        let nul = Status {
            message: "a\0b".into(),
            ..status
        };
        assert_eq!(Message::Status(nul).encode(), Err(EncodeError::StatusNul));
    }
}
