//! The actuator-board wire protocol (COBS frames with CRC, sans-IO codec), the host's
//! sans-IO link session, and a blocking serial transport driving it.
//!
//! The specification is `docs/protocol.md`; `docs/protocol-vectors.txt` holds test vectors
//! shared with the firmware's host tests.
//!
//! * [`frame`]: CRC-32C + COBS framing and the incremental frame receiver.
//! * [`message`]: the typed messages and their little-endian bodies.
//! * [`codec`]: [`encode`] a [`Message`] with a seq; [`Decoder`] turns byte chunks into
//!   [`Frame`]s or counted [`DecodeError`]s.
//! * [`reset`]: [`ResetDetector`], which tells from received frames that the board reset
//!   or serves another host session.
//! * [`session`]: [`Session`], the one host session state machine (handshake,
//!   configuration with ACK and retries, loss and reset detection, [`LinkCounters`]), fed
//!   bytes and time; [`fresh_session_id`].
//! * [`port`]: opening a serial device, telling a port that can never be a board from
//!   one that is only absent for now.
//! * [`transport`]: [`BoardLink`], the blocking serial transport (device or pty) driving a
//!   [`Session`], for tools and tests.

mod bytes;
pub mod codec;
pub mod frame;
pub mod message;
pub mod port;
pub mod reset;
pub mod session;
pub mod transport;

pub use codec::{encode, DecodeError, Decoder, DropCounts, Frame};
pub use message::Message;
pub use port::{open_port, OpenError};
pub use reset::{ResetDetector, ResetEvidence};
pub use session::{
    fresh_session_id, Configuration, Event, LinkCounters, Session, SessionSettings, SessionState,
};
pub use transport::{BoardLink, LinkError, LinkSettings};
