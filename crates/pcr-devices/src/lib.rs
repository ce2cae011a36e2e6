//! The operator's input devices at the edge: the I/O that pcr-teleop's sans-IO decoders
//! (`pcr_teleop::input`) are fed from, shared by the daemon (`pcrd`) and the bring-up
//! jog (`pcr board jog`) so that neither keeps its own copy.
//!
//! - [`gamepad`]: the loop that follows one pad through a gamepad library ([`gamepad::Pads`],
//!   gilrs in [`gamepad::GilrsPads`], a scripted fake for tests with the `fake` feature).
//! - [`spacenav`]: spacenavd's Unix socket, read blocking on a thread, reconnecting.
//!
//! Both hand each event on through a callback; the caller stamps it with its own clock.

pub mod gamepad;
pub mod spacenav;
