//! Reading a recording record by record up to the first damage, for summary and
//! recovery of complete and truncated files alike.

use std::io::Read;
use std::path::Path;

use mcap::records::Record;

use crate::error::RecordError;

/// A recording read into memory.
pub(crate) struct RecordingBytes {
    bytes: Vec<u8>,
}

impl RecordingBytes {
    /// Reads `path`, checking that it is a regular file (a device or pipe that never ends,
    /// `/dev/zero`, is refused instead of read for ever) that starts with the MCAP magic.
    pub(crate) fn read(path: &Path) -> Result<Self, RecordError> {
        let failed = |e| RecordError::io(path, e);
        let mut file = std::fs::File::open(path).map_err(failed)?;
        if !file.metadata().map_err(failed)?.is_file() {
            return Err(failed(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "not a regular file (a recording is one)",
            )));
        }
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(failed)?;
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
