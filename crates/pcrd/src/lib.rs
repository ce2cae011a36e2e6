//! `pcrd`, the teleoperation daemon of the gripper PCR: its runtime pieces.
//!
//! ```text
//!  sources (gamepad thread, spacenavd / pose stream / stdin tasks, script, replay)
//!        │ bounded queues, drained each tick
//!        ▼
//!  daemon::TickLoop (tokio interval, 25 Hz default)
//!        │ pcr_teleop::Teleop::plan ──► ik::IkThread (pcr-model F_gw, warm start,
//!        │                               answer within 60 % of the period)
//!        │ pcr_teleop::Teleop::complete (the gate) ──► link::Link (serial threads:
//!        │                               READY, CONFIG, SETPOINTS, TELEMETRY, loss)
//!        └► status line (watch channel), tracing (non-blocking writer), observers
//!           (record::TickRecorder: MCAP + Foxglove live view through pcr-record;
//!           slicer::SlicerPublisher: the end-effector pose over OpenIGTLink)
//!  tracker::Tracker (pcr-igtl client of a PLUS server), read each tick: recorded and
//!        shown, never an input of the control
//!  zero_signal::ZeroSignal (SIGUSR1 from `pcr zero-forces`): one press of the operator's
//!        zero command on the next tick
//! ```
//!
//! `app` wires them from a configuration file (`pcr_config::load_session`).

pub mod app;
pub mod board_frames;
pub mod cli;
pub mod daemon;
pub mod experiment;
pub mod ik;
pub mod link;
pub mod outcome;
pub mod record;
pub mod replay;
pub mod sensing;
pub mod slicer;
pub mod sources;
pub mod status;
pub mod stiffness;
pub mod tracker;
pub mod zero_signal;
