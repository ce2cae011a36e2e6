//! Reading a recording record by record up to the first damage, for summary and
//! recovery of complete and truncated files alike.

use std::path::Path;

use mcap::records::Record;

use crate::error::RecordError;

/// A recording read into memory.
pub(crate) struct RecordingBytes {
    bytes: Vec<u8>,
}

impl RecordingBytes {
    /// Reads `path`, checking that it starts with the MCAP magic.
    pub(crate) fn read(path: &Path) -> Result<Self, RecordError> {
        let bytes = std::fs::read(path).map_err(|e| RecordError::io(path, e))?;
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(RecordError::NotMcap {
                path: path.to_path_buf(),
            });
        }
        Ok(Self { bytes })
    }

    /// Whether the file ends with a valid footer and summary section.
    pub(crate) fn is_complete(&self) -> bool {
        matches!(mcap::Summary::read(&self.bytes), Ok(Some(_)))
    }

    /// Calls `visit` with every readable record, chunk contents flattened, in file
    /// order. Returns why reading stopped early, or `None` when the whole file was read.
    pub(crate) fn scan(
        &self,
        mut visit: impl FnMut(Record<'_>) -> Result<(), RecordError>,
    ) -> Result<Option<String>, RecordError> {
        let options = mcap::read::Options::IgnoreEndMagic.into();
        let records = match mcap::read::ChunkFlattener::new_with_options(&self.bytes, options) {
            Ok(records) => records,
            Err(e) => return Ok(Some(e.to_string())),
        };
        for record in records {
            match record {
                Ok(record) => visit(record)?,
                Err(e) => return Ok(Some(e.to_string())),
            }
        }
        Ok(None)
    }
}
