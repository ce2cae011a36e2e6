//! The board's end of a pseudo-terminal: a client opens the slave path (or a
//! symlink to it) exactly like /dev/ttyACM0. Raw mode is set on the slave up
//! front, so no line discipline ever touches a frame, and opening the slave is
//! observable (like the Mega's DTR reset).

use std::io;
use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};

use nix::errno::Errno;
use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use nix::pty::openpty;
use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};
use nix::unistd::{read, ttyname, write};

/// What reading the pty found.
#[derive(Debug, PartialEq, Eq)]
pub enum Input {
    /// No client has the slave open.
    NoClient,
    /// A client is connected; these bytes arrived (possibly none).
    Bytes(Vec<u8>),
}

/// The master side of a pty plus the optional symlink pointing at its slave.
#[derive(Debug)]
pub struct Pty {
    master: OwnedFd,
    slave_path: PathBuf,
    symlink: Option<PathBuf>,
    pending: Vec<u8>,
}

/// Most board output kept while the client does not read (then the oldest is lost).
const MAX_PENDING: usize = 64 * 1024;

fn io_error(errno: Errno) -> io::Error {
    io::Error::from_raw_os_error(errno as i32)
}

impl Pty {
    /// Open a pty in raw mode; if `symlink` is given, point it at the slave
    /// (replacing an earlier symlink there, never a regular file).
    pub fn open(symlink: Option<&Path>) -> io::Result<Self> {
        let pair = openpty(None, None).map_err(io_error)?;
        let mut termios = tcgetattr(&pair.slave).map_err(io_error)?;
        cfmakeraw(&mut termios);
        tcsetattr(&pair.slave, SetArg::TCSANOW, &termios).map_err(io_error)?;
        let slave_path = ttyname(pair.slave.as_fd()).map_err(io_error)?;
        drop(pair.slave);
        let flags = fcntl(&pair.master, FcntlArg::F_GETFL).map_err(io_error)?;
        let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
        fcntl(&pair.master, FcntlArg::F_SETFL(flags)).map_err(io_error)?;
        let symlink = match symlink {
            Some(link) => {
                replace_symlink(&slave_path, link)?;
                Some(link.to_path_buf())
            }
            None => None,
        };
        Ok(Self {
            master: pair.master,
            slave_path,
            symlink,
            pending: Vec::new(),
        })
    }

    /// The path a client should open: the symlink if there is one.
    pub fn link_path(&self) -> &Path {
        self.symlink.as_deref().unwrap_or(&self.slave_path)
    }

    /// Read whatever the client sent, or learn that no client is there.
    pub fn read(&mut self) -> io::Result<Input> {
        let mut fds = [PollFd::new(self.master.as_fd(), PollFlags::POLLIN)];
        poll(&mut fds, PollTimeout::ZERO).map_err(io_error)?;
        let revents = fds[0].revents().unwrap_or(PollFlags::empty());
        if revents.contains(PollFlags::POLLHUP) && !revents.contains(PollFlags::POLLIN) {
            return Ok(Input::NoClient);
        }
        let mut bytes = Vec::new();
        let mut buffer = [0u8; 4096];
        loop {
            match read(&self.master, &mut buffer) {
                Ok(0) => break,
                Ok(n) => bytes.extend_from_slice(&buffer[..n]),
                Err(Errno::EAGAIN) => break,
                Err(Errno::EIO) => {
                    return Ok(if bytes.is_empty() {
                        Input::NoClient
                    } else {
                        Input::Bytes(bytes)
                    })
                }
                Err(e) => return Err(io_error(e)),
            }
        }
        Ok(Input::Bytes(bytes))
    }

    /// Send board output to the client, keeping what the pty cannot take yet.
    pub fn write(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.pending.extend_from_slice(bytes);
        if self.pending.len() > MAX_PENDING {
            let excess = self.pending.len() - MAX_PENDING;
            self.pending.drain(..excess);
        }
        while !self.pending.is_empty() {
            match write(&self.master, &self.pending) {
                Ok(n) => {
                    self.pending.drain(..n);
                }
                Err(Errno::EAGAIN) => break,
                Err(Errno::EIO) => {
                    self.pending.clear();
                    break;
                }
                Err(e) => return Err(io_error(e)),
            }
        }
        Ok(())
    }

    /// Drop output that never reached a client (it was meant for a past session).
    pub fn discard_pending(&mut self) {
        self.pending.clear();
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        if let Some(link) = &self.symlink {
            // Only remove the link if it still points at this pty.
            if std::fs::read_link(link).is_ok_and(|target| target == self.slave_path) {
                let _ = std::fs::remove_file(link);
            }
        }
    }
}

fn replace_symlink(target: &Path, link: &Path) -> io::Result<()> {
    match std::fs::symlink_metadata(link) {
        Ok(meta) if meta.file_type().is_symlink() => std::fs::remove_file(link)?,
        Ok(_) => {
            return Err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                format!("{} exists and is not a symlink", link.display()),
            ))
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    std::os::unix::fs::symlink(target, link)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::OpenOptions;
    use std::io::{Read, Write};

    #[test]
    fn a_client_is_seen_and_bytes_cross_both_ways_unchanged() {
        let dir = std::env::temp_dir().join(format!("pcr-board-pty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let link = dir.join("board");
        let mut pty = Pty::open(Some(&link)).unwrap();
        assert_eq!(pty.read().unwrap(), Input::NoClient);
        let mut client = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&link)
            .unwrap();
        // Bytes a cooked tty would mangle: NL, CR, 0x00, ^C, ^D.
        let frame = [0x0A, 0x0D, 0x00, 0x03, 0x04, 0xFF];
        client.write_all(&frame).unwrap();
        let mut got = Vec::new();
        for _ in 0..100 {
            if let Input::Bytes(b) = pty.read().unwrap() {
                got.extend(b);
            }
            if got.len() >= frame.len() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!(got, frame);
        pty.write(&frame).unwrap();
        let mut back = [0u8; 6];
        client.read_exact(&mut back).unwrap();
        assert_eq!(back, frame);
        drop(client);
        assert_eq!(pty.read().unwrap(), Input::NoClient);
        drop(pty);
        assert!(
            std::fs::symlink_metadata(&link).is_err(),
            "symlink removed with the pty"
        );
        std::fs::remove_dir(&dir).unwrap();
    }
}
