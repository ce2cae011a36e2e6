//! Opening the data files the commands read (CSV measurements, a sweep's poses and parts,
//! batch lines) so that no input makes a command read for ever: a device or pipe that
//! never ends (`/dev/zero`) is refused, and so is a measurement file larger than any
//! bench produces.

use std::fs::File;
use std::io::{BufRead, Read};
use std::path::Path;

use crate::CliError;

/// The largest measurement file (calibration readings, a tracker's poses file) read,
/// bytes: a bench session writes kilobytes; a sweep's `poses.csv` and part files are not
/// capped, being written by `pcr workspace` at whatever size the sweep has.
pub const MAX_MEASUREMENT_FILE_BYTES: u64 = pcr_config::MAX_TEXT_FILE_BYTES;

/// The longest line of a batch file, bytes (a request is some hundred).
pub const MAX_BATCH_LINE_BYTES: u64 = 64 << 10;

/// Opens `path` if it is a regular file of at most `max_bytes` (`None`: any size).
pub fn open_regular(path: &Path, max_bytes: Option<u64>) -> Result<File, CliError> {
    let failed = |source| CliError::Read {
        path: path.display().to_string(),
        source,
    };
    let refused = |why: String| failed(std::io::Error::new(std::io::ErrorKind::InvalidInput, why));
    let file = File::open(path).map_err(failed)?;
    let metadata = file.metadata().map_err(failed)?;
    if !metadata.is_file() {
        return Err(refused("not a regular file".to_owned()));
    }
    match max_bytes {
        Some(max) if metadata.len() > max => Err(refused(format!(
            "{} bytes, more than the {} MiB a file of measurements has",
            metadata.len(),
            max >> 20
        ))),
        _ => Ok(file),
    }
}

/// Reads the next line of `reader` into `line` (cleared first), at most
/// [`MAX_BATCH_LINE_BYTES`]: `Ok(false)` at the end of the input, an error naming the
/// limit for a longer line (an endless one included).
pub fn read_bounded_line(reader: &mut impl BufRead, line: &mut String) -> std::io::Result<bool> {
    line.clear();
    let read = reader.take(MAX_BATCH_LINE_BYTES + 1).read_line(line)?;
    if read as u64 > MAX_BATCH_LINE_BYTES {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("a line longer than {} KiB", MAX_BATCH_LINE_BYTES >> 10),
        ));
    }
    Ok(read > 0)
}
