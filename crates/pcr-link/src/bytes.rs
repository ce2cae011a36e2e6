//! Little-endian body writer and reader used by the message encoders and decoders.

use crate::message::MessageError;

/// Appends little-endian fields to a body.
#[derive(Debug, Default)]
pub(crate) struct BodyWriter {
    bytes: Vec<u8>,
}

impl BodyWriter {
    pub(crate) fn u8(&mut self, v: u8) -> &mut Self {
        self.bytes.push(v);
        self
    }
    pub(crate) fn u16(&mut self, v: u16) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub(crate) fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub(crate) fn i16(&mut self, v: i16) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub(crate) fn i32(&mut self, v: i32) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub(crate) fn f32(&mut self, v: f32) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub(crate) fn finish(self) -> Vec<u8> {
        self.bytes
    }
}

/// Reads little-endian fields from a body; reading past the end yields the error given at
/// construction (the body's length error).
#[derive(Debug)]
pub(crate) struct BodyReader<'a> {
    rest: &'a [u8],
    short: MessageError,
}

impl<'a> BodyReader<'a> {
    pub(crate) fn new(body: &'a [u8], short: MessageError) -> Self {
        Self { rest: body, short }
    }
    fn take<const N: usize>(&mut self) -> Result<[u8; N], MessageError> {
        let (head, tail) = self.rest.split_first_chunk::<N>().ok_or(self.short)?;
        self.rest = tail;
        Ok(*head)
    }
    pub(crate) fn u8(&mut self) -> Result<u8, MessageError> {
        self.take::<1>().map(|b| b[0])
    }
    pub(crate) fn u16(&mut self) -> Result<u16, MessageError> {
        self.take().map(u16::from_le_bytes)
    }
    pub(crate) fn u32(&mut self) -> Result<u32, MessageError> {
        self.take().map(u32::from_le_bytes)
    }
    pub(crate) fn i16(&mut self) -> Result<i16, MessageError> {
        self.take().map(i16::from_le_bytes)
    }
    pub(crate) fn i32(&mut self) -> Result<i32, MessageError> {
        self.take().map(i32::from_le_bytes)
    }
    pub(crate) fn f32(&mut self) -> Result<f32, MessageError> {
        self.take().map(f32::from_le_bytes)
    }
}
