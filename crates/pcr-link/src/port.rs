//! Opening the board's serial port, and telling a port that can never be a board (a
//! directory, a plain file, `/dev/null`: not a terminal) from one that is only absent or
//! busy for now (an unplugged USB cable, a device node udev has not given us yet).
//! The first kind is permanent: retrying it forever would only hide a wrong path.

use std::fs::OpenOptions;
use std::io::IsTerminal;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;
use std::time::Duration;

/// A port that did not open.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("cannot open {path}: {reason}")]
pub struct OpenError {
    /// The path given.
    pub path: String,
    /// Why, as the OS or the check said.
    pub reason: String,
    /// True when `path` can never be a board's port (see [`never_a_board`]): do not retry.
    pub permanent: bool,
}

/// Opens the serial device (or pty) at `path` at `baud`, its reads and writes blocking
/// at most `timeout`. A failure says whether it is [`OpenError::permanent`].
pub fn open_port(
    path: &str,
    baud: u32,
    timeout: Duration,
) -> Result<Box<dyn serialport::SerialPort>, OpenError> {
    serialport::new(path, baud)
        .timeout(timeout)
        .open()
        .map_err(|e| match never_a_board(Path::new(path)) {
            Some(reason) => OpenError {
                path: path.to_owned(),
                reason: format!("{reason} ({e})"),
                permanent: true,
            },
            None => OpenError {
                path: path.to_owned(),
                reason: e.to_string(),
                permanent: false,
            },
        })
}

/// Why `path` can never be a board's port, or `None` when it might be one (it exists as
/// a terminal device, or does not exist now, or cannot be looked at now).
///
/// Only called after an open failed: opening a real board's port pulses DTR and resets it.
pub fn never_a_board(path: &Path) -> Option<String> {
    let kind = std::fs::metadata(path).ok()?.file_type();
    if kind.is_dir() {
        return Some("a directory, not a serial device".into());
    }
    if !kind.is_char_device() {
        return Some("not a character device (a plain file, a pipe or a socket)".into());
    }
    let device = OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .ok()?;
    (!device.is_terminal())
        .then(|| "a character device that is not a terminal (ENOTTY, \"Not a typewriter\")".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directories_plain_files_and_dev_null_are_never_a_board() {
        let dir = std::env::temp_dir();
        let file = dir.join(format!("pcr-port-test-{}", std::process::id()));
        std::fs::write(&file, b"not a board").unwrap();
        for path in [dir.as_path(), file.as_path(), Path::new("/dev/null")] {
            let error = open_port(
                &path.display().to_string(),
                115_200,
                Duration::from_millis(5),
            )
            .map(|_| ())
            .unwrap_err();
            assert!(error.permanent, "{error}");
        }
        std::fs::remove_file(&file).unwrap();
    }

    #[test]
    fn a_missing_device_may_appear_later() {
        let error = open_port("/dev/pcr-no-such-board", 115_200, Duration::from_millis(5))
            .map(|_| ())
            .unwrap_err();
        assert!(!error.permanent, "{error}");
        assert_eq!(never_a_board(Path::new("/dev/pcr-no-such-board")), None);
    }

    #[test]
    fn a_pty_may_be_a_board() {
        let (_master, slave) = serialport::TTYPort::pair().unwrap();
        let path = serialport::SerialPort::name(&slave).unwrap();
        assert_eq!(never_a_board(Path::new(&path)), None);
    }
}
