//! The sans-IO teleoperation core of the gripper PCR: operator input, the deadman and
//! fault state machine, SE(3) velocity integration, the jaw cables and the safety gate.
//!
//! Nothing here opens a device, reads a clock or spawns a thread. Time is a
//! [`std::time::Duration`] since an arbitrary origin of the daemon's monotonic clock,
//! passed in as `now`; devices are bytes and events passed in; the solver is a trait.
//!
//! # Data flow of one tick
//!
//! ```text
//!  gamepad events ─► input::gamepad::Gamepad ───┐
//!  spacenavd bytes ─► input::spacemouse ─────────┤  each: command(now) -> OperatorCommand
//!  JSON lines ─► input::pose_stream::PoseStream ─┤  (stale / deadman up => stop)
//!  timeline ─► input::script::ScriptPlayer ──────┘
//!                         │ input::arbitrate
//!                         ▼
//!  link status, telemetry ─► Teleop::plan(now, TickInput)            (tick thread)
//!        state machine (faults, deadman edge) ─► jaws: gripper::next_jaw_angles
//!        target: motion::integrate or Clutch::map ─► workspace::clamp
//!                         │ Job: Seed (forward solve of the measured legs, at
//!                         │ start-up and after a clear) or Step (last accepted
//!                         │ pose -> proposed pose)
//!                         ▼
//!        search::run_job(solver, job)                                (IK thread)
//!        seed: forward solve; step: solve the full step; gate::check_solution;
//!        on rejection bisect for the largest passing fraction (0 = hold)
//!                         │ Answer (within the tick's deadline, or None)
//!                         ▼
//!  Teleop::complete(pending, answer)                                 (tick thread)
//!        seed: gate the measured state, adopt it; step: re-gate, accept or hold;
//!        cables = legs + jaw wrap
//!                         ▼
//!  TickOutput { state, target, board: Drive(setpoints) | Brake, fault ack,
//!               events } ─► link, record
//! ```
//!
//! The target never runs ahead of what was accepted: each tick integrates from the last
//! accepted pose, so a rejected step is simply forgotten and reversing is immediate.
//! Every decision (state change, fault, clamp, rejection with its reason, accepted
//! fraction, jaw limit) is a [`teleop::Event`] in the tick's output for the record.
//!
//! Units are SI inside (m, rad, N); settings sections take mm and deg with the unit in
//! the key name. Every settings struct derives `serde::Deserialize` with
//! `deny_unknown_fields` and has a `validate()` for what serde cannot check.

pub mod board;
pub mod calibration;
pub mod gate;
pub mod gripper;
pub mod ik;
pub mod input;
pub mod motion;
pub mod search;
pub mod sensing;
pub mod settings;
pub mod settings_error;
pub mod stiffness;
pub mod teleop;
pub mod text;
pub mod workspace;

pub use board::{BoardCommand, LinkStatus, Setpoints, Telemetry};
pub use ik::{IkOutcome, IkStatus, InverseKinetostatics};
pub use input::OperatorCommand;
pub use settings::TeleopSettings;
pub use teleop::{Event, Teleop, TeleopState, TickInput, TickOutput};
