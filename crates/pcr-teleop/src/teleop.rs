//! The tick: state machine, target integration, jaw commands and the final gate.
//!
//! Each tick is two calls around the IK thread:
//! [`Teleop::plan`] takes the operator command, the link status and any new telemetry,
//! runs the state machine and returns a [`Job`] when there is solving to do: the
//! forward solve that seeds the commanded state from the measured one, or the step the
//! engaged operator asks for; [`Teleop::complete`] takes the job's [`Answer`] (or
//! `None` when it missed its deadline), re-gates it and emits the tick's
//! [`BoardCommand`]. [`Teleop::step`] does both with a solver in the same thread.
//!
//! States: `Disconnected → Handshaking → Starting → Idle ⇄ Engaged`, `Starting ⇄
//! WayBack`, and `Fault`.
//!
//! * **Nothing moves unless the operator is engaged.** A link session starts braked
//!   (`Starting`): the core sends BRAKE, never SETPOINTS, until fresh telemetry of this
//!   session has arrived and a forward solve of the measured legs has passed the gate
//!   (converged, strain and strokes within limits, jaws inside their limits). Then the
//!   commanded legs, cables and jaws are the measured ones and the target is their
//!   pose (`Idle`); the board stays braked where it was measured until the operator
//!   first engages (its loop would only chase the pots' noise, and an L12 does not
//!   backdrive), and from then on `Idle` holds the accepted setpoints with the position
//!   loop. A start-up configuration that fails the gate is refused in words and the
//!   board stays braked. Moving, home included, needs a deadman press seen after a
//!   release while connected.
//! * **The way back.** A start refused where the robot stands within
//!   `way_back_max_mm` of the last configuration the gate passed (a stall: a leg jammed
//!   short while the others went on, where the model may find no equilibrium) is undone
//!   only by the operator: while the deadman is held (`WayBack`) the legs are driven at
//!   `way_back_speed_mm_s` along the straight line from where they were measured to
//!   that configuration, never beyond it, with the tracking check in force, and the
//!   measured legs are solved along their path every tick; the first solve that passes
//!   the start gate seeds the core, braked, and moving on takes a fresh press. A release
//!   brakes at once. It is the one motion the model does not place: its bounds are the
//!   deadman, the speed, the line's end (which the gate passed) and its length.
//! * **A fault brakes.** Link loss (or a new link session: a board reset however
//!   short), stale telemetry, a tracking error, a firmware fault, repeated IK failure
//!   or a non-finite setpoint latch a fault; from that tick on the core sends BRAKE
//!   until the operator clears it. A clear press with the deadman released asks: once
//!   the core's own cause is gone (fresh telemetry from a board that no longer drives)
//!   the board's fault flags are acknowledged (FAULT_ACK), the fault clears when they
//!   read zero, and the commanded state is seeded again from the measured one. A
//!   cause that outlasts the telemetry timeout refuses the request. Moving again takes
//!   a fresh deadman press.
//! * **The stiffness mode** (`[teleop.stiffness]`, seed Sec. 5.2; `teleop/stiffness_mode.rs`).
//!   Switched on, the engaged operator's ticks move the legs by the passive stiffness
//!   loop on the sensed leg forces instead of following the input, each tick's legs gated
//!   as a step is; any fault switches it off.

use std::time::Duration;

use nalgebra::Isometry3;
use serde::Serialize;

use crate::board::{
    BoardCommand, LinkStatus, Setpoints, Telemetry, CABLES, STROKE_MEASUREMENT_TOLERANCE_M,
};
use crate::gate::{
    check_cables, check_solution, Limits, Positions, Rejection, StepReference, TrackingLimits,
};
use crate::gripper::{next_jaw_angles, CableMap, JawLimit, JawLimits};
use crate::ik::{IkOutcome, IkStatus, InverseKinetostatics, LEGS};
use crate::input::pose_stream::Clutch;
use crate::input::{Motion, OperatorCommand};
use crate::motion::{integrate, step_toward};
use crate::search::{
    run_job, AcceptedStep, Answer, IkJob, Job, SeedJob, SeedReach, SeedResult, StepResult,
};
use crate::sensing::SensedWrench;
use crate::settings::TeleopSettings;
use crate::settings_error::SettingsError;
use crate::stiffness::{StiffnessGain, StiffnessLoop, StiffnessRefusal};

mod stiffness_mode;
use crate::workspace::clamp;

/// How far the measured actuators must move from where a start was refused before the
/// start is tried again on its own, m: beyond the averaged pots' noise at rest (about
/// +-20 um), so a robot the solver cannot seed is not re-solved every tick (the hour's
/// soak: every tick ran a failing cold homotopy, and the tick fell from 25 Hz to 3 Hz).
/// A new link session and a fault clear (the operator asking) try again at once, and a
/// way back tries every tick (along the legs' path only: a tick's worth of solving).
pub const SEED_RETRY_MOVE_M: f64 = 100e-6;

/// How much a force over the limit may grow above the least sensed since the operator
/// cleared its fault, N, before the fault latches again: beyond the filtered estimate's
/// noise (about 0.05 N), well short of a real pull.
pub const RELIEF_GROWTH_N: f64 = 0.25;

/// A requested speed within `[0, cap]`; a speed that is not a finite number is none (a
/// NaN must never read as "no limit").
fn capped_speed(requested: f64, cap: f64) -> f64 {
    if requested.is_finite() {
        requested.clamp(0.0, cap)
    } else {
        0.0
    }
}

/// The state of the core, as recorded on `/pcr/state`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TeleopState {
    /// No link to the board.
    Disconnected,
    /// Link open, handshake in progress.
    Handshaking,
    /// Connected and braked: waiting for telemetry of this session and a forward solve
    /// of the measured legs that passes the gate (or refusing one that does not).
    Starting,
    /// Connected after a refused start, the operator holding the deadman: the legs are
    /// driven slowly back towards the last configuration the gate passed.
    WayBack,
    /// Connected, holding the last accepted setpoints.
    Idle,
    /// The operator holds the deadman: the target follows the input.
    Engaged,
    /// A fault is latched: braked until the operator clears it.
    Fault(FaultReason),
}

/// An actuator, by kind and index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Actuator {
    /// Leg actuator 0..6.
    Leg(usize),
    /// Cable actuator 0..4.
    Cable(usize),
}

/// Why the core latched a fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultReason {
    /// The link went down, back to handshaking, or came up in a new session (the
    /// board reset or another host took it) while connected.
    LinkLost,
    /// No telemetry for `telemetry_timeout_ms` worth of setpoints.
    TelemetryStale,
    /// An actuator did not follow its setpoint.
    TrackingError {
        /// The worst actuator.
        actuator: Actuator,
        /// Measured minus commanded, m.
        error_m: f64,
    },
    /// The firmware reported fault flags.
    FirmwareFault {
        /// The flags.
        flags: u32,
    },
    /// The solver failed this many ticks in a row.
    IkFailures {
        /// Consecutive failures.
        consecutive: u32,
    },
    /// A setpoint to be sent was NaN or infinite: nothing was sent.
    NonFiniteSetpoint,
    /// The sensed tip force exceeded `[teleop.sensing] force_limit_n`.
    ForceLimit {
        /// The sensed force's magnitude, N.
        force_n: f64,
        /// The limit it exceeded, N.
        limit_n: f64,
    },
    /// The operator moved with no sensed force of `[teleop.sensing]`'s age (no zero
    /// yet, a failed estimate, load cells that stopped reporting): the force limit
    /// cannot be kept.
    ForceUnsensed,
}

/// Every decision of a tick, for the record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Event {
    /// The state changed.
    StateChanged {
        /// Before.
        from: TeleopState,
        /// After.
        to: TeleopState,
    },
    /// A fault was latched.
    FaultLatched(FaultReason),
    /// The operator cleared this fault.
    FaultCleared(FaultReason),
    /// A clear request was refused because this condition outlasted its wait.
    ClearRefused(FaultReason),
    /// The operator asked to clear and the core's own cause is gone: the board's fault
    /// flags are acknowledged (FAULT_ACK) this tick.
    BoardFaultsAcknowledged {
        /// The flags acknowledged.
        flags: u32,
    },
    /// The commanded state was seeded from the measured one: the robot holds where it is.
    Seeded,
    /// The measured start-up configuration failed the gate: the board stays braked.
    /// Reported once per kind of problem.
    StartRefused(Rejection),
    /// The operator holds the deadman after a refused start: the legs are driven from
    /// where they were measured towards the last configuration the gate passed.
    WayBackStarted {
        /// The measured legs where it starts, m.
        from_legs_m: [f64; LEGS],
        /// The legs of the last configuration the gate passed, m: it ends there at most.
        to_legs_m: [f64; LEGS],
    },
    /// The proposed target was moved into the configured workspace.
    TargetClamped,
    /// The step (or a fraction of it) passed the gate and was commanded.
    StepAccepted {
        /// Fraction of the straight-line step, [0, 1].
        fraction: f64,
        /// Axes whose remainder was accepted after bisecting (sliding along a limit).
        slid_axes: u8,
        /// Solves used.
        solves: u32,
    },
    /// The full proposed step failed the gate (a fraction may still be accepted).
    StepRejected(Rejection),
    /// A jaw command was cut by a virtual limit.
    JawLimited {
        /// Jaw index, 0 or 1.
        jaw: usize,
        /// The limit.
        limit: JawLimit,
    },
    /// The jaw move was refused (its cables would leave stroke or move too fast).
    JawRejected(Rejection),
    /// The stiffness mode is on: its gain was designed at the commanded pose.
    StiffnessOn {
        /// The damping `alpha` of eq. 5.12 in use.
        alpha: f64,
        /// The loop's spectral radius with it.
        loop_radius: f64,
    },
    /// Switching the stiffness mode on was refused: it stays off.
    StiffnessRefused(StiffnessRefusal),
    /// The stiffness mode went off.
    StiffnessOff(StiffnessOff),
    /// The stiffness loop's leg setpoints passed the gate and were commanded.
    StiffnessStep {
        /// The largest leg offset from `q_d`, m.
        largest_offset_m: f64,
        /// A leg was cut to its offset limit or its rate.
        clamped: bool,
    },
}

/// Why the stiffness mode went off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StiffnessOff {
    /// The operator switched it off.
    Operator,
    /// A fault latched (a stale or missing force estimate among them): switching it on
    /// again takes the operator.
    Fault,
}

/// The passive stiffness mode (`[teleop.stiffness]`), as the core runs it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // one in the core, read a tick; a Box would allocate
pub enum StiffnessMode {
    /// Off: the operator's steps move the robot.
    Off,
    /// Switched on, waiting for its gain (designed once the commanded state is seeded).
    Requested,
    /// On with this gain: while engaged, the legs follow the sensed forces.
    On(StiffnessGain),
}

/// What a tick needs from the outside world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickInput {
    /// The operator's command (after arbitration between sources).
    pub command: OperatorCommand,
    /// The link's status now.
    pub link: LinkStatus,
    /// The link session: a number that changes with every completed handshake. A
    /// change while up means the board was reset or configured by someone else, however
    /// briefly, and latches [`FaultReason::LinkLost`].
    pub link_session: u64,
    /// The newest telemetry received since the last tick, if any.
    pub telemetry: Option<Telemetry>,
    /// The tip wrench sensed from the load cells, when `[teleop.sensing]` has a source
    /// and an estimate no older than its `estimate_max_age_ms` exists.
    pub sensed: Option<SensedWrench>,
}

/// The first half of a tick: a job for the IK thread (if any) and the tick's state.
#[derive(Debug)]
pub struct Plan {
    /// The solving to do on the IK thread, when there is some.
    pub job: Option<Job>,

    /// Hand back to [`Teleop::complete`].
    pub pending: PendingTick,
}

/// A tick between [`Teleop::plan`] and [`Teleop::complete`].
#[derive(Debug)]
pub struct PendingTick {
    events: Vec<Event>,
    job: Option<Job>,
    acknowledge_board_faults: bool,
}

/// What a tick produced.
#[derive(Debug, Clone, PartialEq)]
pub struct TickOutput {
    /// The state after the tick.
    pub state: TeleopState,
    /// The accepted end-effector target after the tick.
    pub target: Isometry3<f64>,
    /// What to send the board, whenever the link is up: setpoints while engaged and
    /// while idle after an engagement (holding), BRAKE while starting, while idle at
    /// the measured state before the first engagement, and while faulted.
    pub board: Option<BoardCommand>,
    /// Send the board its fault acknowledgement (FAULT_ACK) before the command: the
    /// operator asked to clear, the core's own cause is gone and the board reports
    /// fault flags, which it clears once acknowledged.
    pub acknowledge_board_faults: bool,
    /// This tick's IK search (full solve, accepted step) when there was one and it
    /// answered in time, for the record's `/pcr/ik`.
    pub search: Option<StepResult>,
    /// Every decision taken, in order.
    pub events: Vec<Event>,
    /// The start was refused and a deadman press would start a way back.
    pub way_back_offered: bool,
}

impl TickOutput {
    /// The setpoints sent this tick, if the board is driven.
    pub fn setpoints(&self) -> Option<Setpoints> {
        match self.board {
            Some(BoardCommand::Drive(setpoints)) => Some(setpoints),
            _ => None,
        }
    }
}

/// A clear press waiting for the fault's causes to go.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ClearRequest {
    /// Refused when the cause is still there at this time.
    until: Duration,
    /// The board's flags were acknowledged for this request.
    acknowledged: bool,
}

/// The teleoperation core.
#[derive(Debug, Clone)]
pub struct Teleop {
    settings: TeleopSettings,
    limits: Limits,
    cable_map: CableMap,
    jaw_limits: JawLimits,
    home: Isometry3<f64>,
    link: LinkStatus,
    link_session: u64,
    /// Board commands emitted since the last telemetry (or since the link came up).
    unanswered: u32,
    fault: Option<FaultReason>,
    /// The commanded state was seeded from the measured one in this link session and
    /// since the last fault: only then are setpoints sent.
    seeded: bool,
    /// Seeded, and not engaged since: the board stays braked where it was measured
    /// (the position loop would only chase the pots' noise; an L12 does not backdrive).
    resting: bool,
    /// The last start-up refusal since the last start, link session or clear.
    start_refused: Option<StartRefusal>,
    /// The legs of the last configuration the gate passed (a seed or an accepted step):
    /// where a way back ends.
    gated_legs_m: Option<[f64; LEGS]>,
    /// The operator holds the deadman on a way back: `legs_m` moves towards
    /// `gated_legs_m`.
    way_back: bool,
    engaged: bool,
    armed: bool,
    clear_was_held: bool,
    clear: Option<ClearRequest>,
    reported: TeleopState,
    accepted: Isometry3<f64>,
    /// The stability margin of `accepted` (m/N).
    accepted_compliance_m_per_n: f64,
    /// The largest tube strain of `accepted` (see [`StepReference::max_strain`]).
    accepted_max_strain: f64,
    legs_m: [f64; LEGS],
    cables_m: [f64; CABLES],
    jaw_rad: [f64; 2],
    clutch: Clutch,
    telemetry: Option<Telemetry>,
    /// The sensed tip wrench of this tick (a `[teleop.sensing]` source).
    sensed: Option<SensedWrench>,
    /// A force-limit fault was cleared with the force still over the limit: until it
    /// drops below, motion may only go with the force (`relieved`, `command_jaws`), and
    /// this is the smallest force sensed since, N (growing by more than
    /// [`RELIEF_GROWTH_N`] above it latches the fault again).
    relieving: Option<f64>,
    tracking_strikes: u32,
    ik_failures: u32,
    seq: u64,
    next_job: u64,
    /// The stiffness mode's loop, with `[teleop.stiffness]`.
    stiffness_loop: Option<StiffnessLoop>,
    stiffness: StiffnessMode,
    stiffness_was_held: bool,
    /// The loop's last setpoints were cut to a limit.
    stiffness_clamped: bool,
}

impl Teleop {
    /// A disconnected core. `home` is the end-effector pose at q = 0, the target of an
    /// explicit move home; what the robot holds is only known once telemetry of a link
    /// session has seeded it.
    pub fn new(settings: TeleopSettings, home: Isometry3<f64>) -> Result<Self, SettingsError> {
        settings.validate()?;
        let cable_map = settings.gripper.cable_map();
        let jaw_rad = cable_map.jaw_home_rad;
        let tracking = TrackingLimits {
            leg_m: settings.leg_tracking_limit_mm * 1e-3,
            cable_m: settings.cable_tracking_limit_mm * 1e-3,
        };
        let stiffness_loop = settings
            .stiffness
            .map(|s| StiffnessLoop::new(&s, settings.tick_hz));
        let stiffness = match settings.stiffness {
            Some(s) if s.start_on => StiffnessMode::Requested,
            _ => StiffnessMode::Off,
        };
        Ok(Self {
            limits: Limits::new(
                &settings.gate,
                &settings.actuators,
                settings.tick_hz,
                tracking,
            ),
            cable_map,
            jaw_limits: settings.gripper.jaw_limits(),
            clutch: Clutch::new(settings.clutch),
            settings,
            home,
            link: LinkStatus::Down,
            link_session: 0,
            unanswered: 0,
            fault: None,
            seeded: false,
            resting: false,
            start_refused: None,
            gated_legs_m: None,
            way_back: false,
            engaged: false,
            armed: false,
            clear_was_held: false,
            clear: None,
            reported: TeleopState::Disconnected,
            accepted: home,
            accepted_compliance_m_per_n: f64::INFINITY,
            accepted_max_strain: f64::INFINITY,
            legs_m: [0.0; LEGS],
            cables_m: cable_map.cables(&[0.0; LEGS], &jaw_rad),
            jaw_rad,
            telemetry: None,
            sensed: None,
            relieving: None,
            tracking_strikes: 0,
            ik_failures: 0,
            seq: 0,
            next_job: 0,
            stiffness_loop,
            stiffness,
            stiffness_was_held: false,
            stiffness_clamped: false,
        })
    }

    /// The stiffness mode now; none without `[teleop.stiffness]`.
    pub fn stiffness_mode(&self) -> Option<StiffnessMode> {
        self.stiffness_loop.map(|_| self.stiffness)
    }

    /// Each leg setpoint's offset from the gain's `q_d`, m, while the mode is on.
    pub fn stiffness_offsets_m(&self) -> Option<[f64; LEGS]> {
        match self.stiffness {
            StiffnessMode::On(gain) => {
                Some(std::array::from_fn(|i| self.legs_m[i] - gain.q_d_m[i]))
            }
            _ => None,
        }
    }

    /// The current state.
    pub fn state(&self) -> TeleopState {
        match (self.link, self.fault) {
            (LinkStatus::Down, _) => TeleopState::Disconnected,
            (LinkStatus::Handshaking, _) => TeleopState::Handshaking,
            (LinkStatus::Up, Some(reason)) => TeleopState::Fault(reason),
            (LinkStatus::Up, None) if self.way_back => TeleopState::WayBack,
            (LinkStatus::Up, None) if !self.seeded => TeleopState::Starting,
            (LinkStatus::Up, None) if self.engaged => TeleopState::Engaged,
            (LinkStatus::Up, None) => TeleopState::Idle,
        }
    }

    /// The last accepted end-effector target.
    pub fn target(&self) -> Isometry3<f64> {
        self.accepted
    }

    /// The commanded jaw angles, rad.
    pub fn jaw_angles(&self) -> [f64; 2] {
        self.jaw_rad
    }

    /// Whether motion goes only with the sensed force (a force-limit fault was cleared
    /// with the force still over the limit): a zero of the load cells is refused then.
    pub fn relieving(&self) -> bool {
        self.relieving.is_some()
    }

    /// The gate's limits in force.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// One whole tick with `solver` on the caller's thread.
    pub fn step<S: InverseKinetostatics + ?Sized>(
        &mut self,
        now: Duration,
        input: &TickInput,
        solver: &mut S,
    ) -> TickOutput {
        let plan = self.plan(now, input);
        let answer = plan.job.map(|job| run_job(solver, &job));
        self.complete(plan.pending, answer)
    }

    /// First half of a tick at `now`: state machine, target and jaws.
    pub fn plan(&mut self, now: Duration, input: &TickInput) -> Plan {
        let mut events = Vec::new();
        self.observe_link(input.link, input.link_session, &mut events);
        if let Some(telemetry) = input.telemetry {
            self.observe_telemetry(telemetry, &mut events);
        }
        self.check_telemetry_fresh(&mut events);
        let acknowledge_board_faults = self.handle_clear(now, &input.command, &mut events);
        self.update_engagement(&input.command, &mut events);
        self.observe_force(now, input.sensed, &mut events);
        self.switch_stiffness(&input.command, &mut events);
        self.advance_way_back();
        let job = if let Some(seed) = self.seed_job() {
            Some(Job::Seed(seed))
        } else if let Some(design) = self.stiffness_job() {
            Some(Job::Stiffness(design))
        } else if self.engaged {
            self.command_jaws(&input.command, &mut events);
            match self.stiffness {
                StiffnessMode::On(gain) => self.stiffness_step(&gain).map(Job::Legs),
                _ => self.propose(&input.command, &mut events).map(Job::Step),
            }
        } else {
            self.clutch.release();
            None
        };
        self.sync_state(&mut events);
        Plan {
            pending: PendingTick {
                events,
                job,
                acknowledge_board_faults,
            },
            job,
        }
    }

    /// Second half of a tick: the job's answer (None when it missed the deadline) is
    /// gated again and the board command is emitted.
    pub fn complete(&mut self, pending: PendingTick, answer: Option<Answer>) -> TickOutput {
        let mut events = pending.events;
        let answer = pending
            .job
            .and_then(|job| answer.filter(|a| a.job_id() == job.id()));
        let mut search = None;
        match (pending.job, answer) {
            (Some(Job::Seed(job)), Some(Answer::Seed(result))) => {
                self.apply_seed(&job, &result, &mut events)
            }
            (Some(Job::Step(_)), Some(Answer::Step(result))) => {
                search = Some(result);
                self.apply_result(Some(result), &mut events);
            }
            (Some(Job::Step(_)), _) => self.apply_result(None, &mut events),
            (Some(Job::Stiffness(_)), Some(Answer::Stiffness(answer))) => {
                self.apply_stiffness_gain(&answer, &mut events)
            }
            (Some(Job::Legs(job)), Some(Answer::Legs(result))) => {
                self.apply_legs(&job, &result, &mut events)
            }
            (Some(Job::Legs(_)), _) => {
                events.push(Event::StepRejected(Rejection::DeadlineMissed));
                self.count_ik_failure(&mut events);
            }
            // A gain that missed its deadline is designed again on the next tick.
            // A seed that missed its deadline is tried again on the next tick.
            _ => {}
        }
        if self.engaged && !matches!(pending.job, Some(Job::Seed(_))) {
            // What the robot did not follow of a clutched device is forgotten.
            self.clutch.slip_to(&self.accepted);
        }
        let board = (self.link == LinkStatus::Up).then(|| self.board_command(&mut events));
        self.sync_state(&mut events);
        TickOutput {
            state: self.state(),
            target: self.accepted,
            board,
            acknowledge_board_faults: pending.acknowledge_board_faults,
            search,
            events,
            way_back_offered: self.armed && self.way_back_offered().is_some(),
        }
    }

    /// Setpoints from the first engagement after a seed on, while fault-free; BRAKE
    /// otherwise. A non-finite setpoint is never sent: it latches a fault and brakes.
    fn board_command(&mut self, events: &mut Vec<Event>) -> BoardCommand {
        self.unanswered = self.unanswered.saturating_add(1);
        if !self.is_driving() {
            return BoardCommand::Brake;
        }
        self.cables_m = self.cable_map.cables(&self.legs_m, &self.jaw_rad);
        let finite = self
            .legs_m
            .iter()
            .chain(&self.cables_m)
            .chain(&self.jaw_rad)
            .all(|v| v.is_finite());
        if !finite {
            self.latch(FaultReason::NonFiniteSetpoint, events);
            return BoardCommand::Brake;
        }
        self.seq += 1;
        BoardCommand::Drive(Setpoints {
            seq: self.seq,
            legs_m: self.legs_m,
            cables_m: self.cables_m,
            jaw_rad: self.jaw_rad,
        })
    }

    fn latch(&mut self, reason: FaultReason, events: &mut Vec<Event>) {
        self.engaged = false;
        self.way_back = false;
        self.seeded = false;
        self.stiffness_off(StiffnessOff::Fault, events);
        if self.fault.is_none() {
            self.fault = Some(reason);
            events.push(Event::FaultLatched(reason));
        }
    }

    fn sync_state(&mut self, events: &mut Vec<Event>) {
        let now = self.state();
        if now != self.reported {
            events.push(Event::StateChanged {
                from: self.reported,
                to: now,
            });
            self.reported = now;
        }
    }

    /// A new link session (the link coming up, or a new handshake while up) starts
    /// unseeded with no telemetry; losing the link or changing session while up is a
    /// fault.
    fn observe_link(&mut self, link: LinkStatus, session: u64, events: &mut Vec<Event>) {
        let was_up = self.link == LinkStatus::Up;
        let is_up = link == LinkStatus::Up;
        let new_session = session != self.link_session;
        if was_up && (!is_up || new_session) {
            self.latch(FaultReason::LinkLost, events);
        }
        if is_up && (!was_up || new_session) {
            self.unanswered = 0;
            self.telemetry = None;
            self.tracking_strikes = 0;
            self.seeded = false;
            self.start_refused = None;
            self.way_back = false;
        }
        self.link = link;
        self.link_session = session;
    }

    fn observe_telemetry(&mut self, telemetry: Telemetry, events: &mut Vec<Event>) {
        if self.link != LinkStatus::Up {
            return;
        }
        self.telemetry = Some(telemetry);
        self.unanswered = 0;
        if telemetry.fault_flags != 0 {
            self.latch(
                FaultReason::FirmwareFault {
                    flags: telemetry.fault_flags,
                },
                events,
            );
        }
        if !self.is_driving() {
            self.tracking_strikes = 0;
            return;
        }
        match self.worst_tracking_error(&telemetry) {
            Some(fault) => {
                self.tracking_strikes += 1;
                if self.tracking_strikes >= self.settings.tracking_samples() {
                    self.latch(fault, events);
                }
            }
            None => self.tracking_strikes = 0,
        }
    }

    /// True while the core sends setpoints: tracking errors only mean something then.
    fn is_driving(&self) -> bool {
        let commanding = (self.seeded && !self.resting) || self.way_back;
        self.link == LinkStatus::Up && self.fault.is_none() && commanding
    }

    /// The largest tracking error beyond its limit, as a fault, if any.
    fn worst_tracking_error(&self, telemetry: &Telemetry) -> Option<FaultReason> {
        let leg_limit = self.settings.leg_tracking_limit_mm * 1e-3;
        let cable_limit = self.settings.cable_tracking_limit_mm * 1e-3;
        let legs = (0..LEGS).map(|i| {
            (
                Actuator::Leg(i),
                telemetry.legs_m[i] - self.legs_m[i],
                leg_limit,
            )
        });
        let cables = (0..CABLES).map(|i| {
            (
                Actuator::Cable(i),
                telemetry.cables_m[i] - self.cables_m[i],
                cable_limit,
            )
        });
        legs.chain(cables)
            .filter(|(_, error, limit)| error.is_nan() || error.abs() > *limit)
            .max_by(|a, b| (a.1.abs() / a.2).total_cmp(&(b.1.abs() / b.2)))
            .map(|(actuator, error_m, _)| FaultReason::TrackingError { actuator, error_m })
    }

    /// False once the board has left `telemetry_timeout_ms` worth of commands
    /// unanswered.
    fn telemetry_is_fresh(&self) -> bool {
        let frames = self.settings.telemetry_timeout_ms as f64 * self.settings.tick_hz / 1000.0;
        // Rounded up, but 120 ms at 25 Hz is three frames, not four.
        let allowed = ((frames - 1e-9).ceil() as u32).max(1);
        self.unanswered < allowed
    }

    fn check_telemetry_fresh(&mut self, events: &mut Vec<Event>) {
        if self.link == LinkStatus::Up && !self.telemetry_is_fresh() {
            self.latch(FaultReason::TelemetryStale, events);
        }
    }

    /// A rising edge of the clear request (deadman up) asks to clear the latched
    /// fault. While the request stands (up to the telemetry timeout): once the core's
    /// own cause is gone the board's fault flags are acknowledged (once per request,
    /// returned true), and the fault clears when nothing is left; after the timeout
    /// the request is refused with what is left. Holding the deadman or losing the
    /// link cancels the request; a new press starts a new one.
    fn handle_clear(
        &mut self,
        now: Duration,
        command: &OperatorCommand,
        events: &mut Vec<Event>,
    ) -> bool {
        let pressed = command.clear_fault && !self.clear_was_held;
        self.clear_was_held = command.clear_fault;
        let Some(fault) = self
            .fault
            .filter(|_| !command.enabled && self.link == LinkStatus::Up)
        else {
            self.clear = None;
            return false;
        };
        if pressed {
            let wait = Duration::from_millis(self.settings.telemetry_timeout_ms);
            self.clear = Some(ClearRequest {
                until: now + wait,
                acknowledged: false,
            });
        }
        let Some(mut request) = self.clear else {
            return false;
        };
        let board_flags = self.telemetry.map_or(0, |t| t.fault_flags);
        let mut acknowledge = false;
        match self.own_cause(fault) {
            None if board_flags == 0 => {
                self.fault = None;
                self.clear = None;
                self.tracking_strikes = 0;
                self.ik_failures = 0;
                self.start_refused = None;
                self.relieving = match fault {
                    FaultReason::ForceLimit { force_n, .. } => Some(force_n),
                    _ => None,
                };
                events.push(Event::FaultCleared(fault));
                return false;
            }
            None if !request.acknowledged => {
                request.acknowledged = true;
                acknowledge = true;
                events.push(Event::BoardFaultsAcknowledged { flags: board_flags });
            }
            _ => {}
        }
        if now >= request.until {
            let left = self
                .own_cause(fault)
                .unwrap_or(FaultReason::FirmwareFault { flags: board_flags });
            events.push(Event::ClearRefused(left));
            self.clear = None;
        } else {
            self.clear = Some(request);
        }
        acknowledge
    }

    /// What of the core's own making still stands against clearing `fault`: the board
    /// must answer (fresh telemetry) and must have stopped driving its motors (the
    /// BRAKE sent since the fault took effect). Tracking errors, IK failures, link
    /// loss and non-finite setpoints need nothing more: the commanded state is seeded
    /// again from the measured one after the clear.
    fn own_cause(&self, fault: FaultReason) -> Option<FaultReason> {
        match self.telemetry {
            _ if !self.telemetry_is_fresh() => Some(FaultReason::TelemetryStale),
            None => Some(FaultReason::TelemetryStale),
            Some(t) if t.driving => Some(fault),
            Some(_) => None,
        }
    }

    /// The force limit, with a `[teleop.sensing]` source: a sensed force over the limit
    /// latches [`FaultReason::ForceLimit`] (whatever the state: a load that grows while
    /// the robot holds is reported too), unless the operator cleared that fault with the
    /// force still over it: then motion may only go with the force until it drops below
    /// (a gripper pulled by tissue is relieved by following the pull, never by pulling
    /// harder), and a force growing by more than [`RELIEF_GROWTH_N`] above the least
    /// since the clear latches again. Moving with no sensed force, or one that is not
    /// finite or older than `estimate_max_age_ms`, latches [`FaultReason::ForceUnsensed`].
    fn observe_force(
        &mut self,
        now: Duration,
        sensed: Option<SensedWrench>,
        events: &mut Vec<Event>,
    ) {
        if !self.settings.sensing.enabled() {
            return;
        }
        let max_age = Duration::from_millis(self.settings.sensing.estimate_max_age_ms);
        let sensed = sensed
            .filter(SensedWrench::is_finite)
            .filter(|s| now.saturating_sub(s.measured_at) <= max_age);
        self.sensed = sensed;
        let Some(sensed) = sensed else {
            if self.engaged || self.way_back {
                self.latch(FaultReason::ForceUnsensed, events);
            }
            return;
        };
        let force_n = sensed.magnitude_n();
        let limit_n = self.settings.sensing.force_limit_n;
        let over = match self.relieving {
            _ if force_n <= limit_n => {
                self.relieving = None;
                false
            }
            Some(least) => {
                self.relieving = Some(least.min(force_n));
                force_n > least + RELIEF_GROWTH_N
            }
            None => true,
        };
        if over && self.link == LinkStatus::Up {
            self.relieving = None;
            self.latch(FaultReason::ForceLimit { force_n, limit_n }, events);
        }
    }

    /// `pose` while relieving a force over the limit: the accepted orientation, and the
    /// translation from the accepted pose without its part against the sensed force
    /// (rotating about the centroid would swing the jaws, and the tissue they hold,
    /// against it). Otherwise `pose` itself.
    fn relieved(&self, pose: Isometry3<f64>) -> Isometry3<f64> {
        let Some(direction) = self
            .sensed
            .filter(|_| self.relieving.is_some())
            .and_then(|s| s.force_n.try_normalize(1e-12))
        else {
            return pose;
        };
        let step = pose.translation.vector - self.accepted.translation.vector;
        let against = step.dot(&direction).min(0.0);
        Isometry3::from_parts(
            (self.accepted.translation.vector + step - direction * against).into(),
            self.accepted.rotation,
        )
    }

    /// Engages on a deadman press that follows a release seen while connected without
    /// a fault, once the commanded state is seeded, or starts a way back when the start
    /// was refused and one is offered; disengages (ends the way back) on release.
    fn update_engagement(&mut self, command: &OperatorCommand, events: &mut Vec<Event>) {
        if self.link != LinkStatus::Up || self.fault.is_some() {
            self.engaged = false;
            self.way_back = false;
            self.armed = false;
            return;
        }
        if !command.enabled {
            self.engaged = false;
            self.way_back = false;
            self.armed = true;
        } else if !self.engaged && self.armed && self.seeded {
            self.engaged = true;
            self.resting = false;
            self.armed = false;
            self.clutch.release();
        } else if self.armed {
            if let Some((from_legs_m, to_legs_m)) = self.way_back_offered() {
                self.way_back = true;
                self.armed = false;
                self.legs_m = from_legs_m;
                events.push(Event::WayBackStarted {
                    from_legs_m,
                    to_legs_m,
                });
            }
        }
    }

    /// The measured legs and the last configuration the gate passed, when the start
    /// was refused with fresh telemetry and every leg is within `way_back_max_mm` of it.
    fn way_back_offered(&self) -> Option<([f64; LEGS], [f64; LEGS])> {
        // A way back moves the legs whatever the force's direction: not while relieving.
        let target = self
            .gated_legs_m
            .filter(|_| self.start_refused.is_some() && self.relieving.is_none())?;
        let measured = self
            .telemetry
            .filter(|_| !self.seeded && self.telemetry_is_fresh())?
            .legs_m;
        let longest = self.settings.way_back_max_mm * 1e-3;
        let near = measured
            .iter()
            .zip(&target)
            .all(|(m, t)| (m - t).abs() <= longest);
        near.then_some((measured, target))
    }

    /// One tick of a way back: the commanded legs move along the straight line to the
    /// last configuration the gate passed, the farthest by `way_back_speed_mm_s`, and
    /// stop on it.
    fn advance_way_back(&mut self) {
        let Some(target) = self.gated_legs_m.filter(|_| self.way_back) else {
            return;
        };
        let reach = self.settings.way_back_speed_mm_s * 1e-3 * self.dt_s();
        let farthest = self
            .legs_m
            .iter()
            .zip(&target)
            .map(|(q, t)| (t - q).abs())
            .fold(0.0, f64::max);
        if farthest <= reach {
            self.legs_m = target;
            return;
        }
        let share = reach / farthest;
        for (q, t) in self.legs_m.iter_mut().zip(&target) {
            *q += (t - *q) * share;
        }
    }

    /// The forward solve of the measured legs, while the link is up, no fault is
    /// latched, the state is not seeded, telemetry of this session is fresh, and the
    /// actuators have moved since a start was last refused; on every tick of a way back
    /// (along the legs' path only, a tick's worth of solving).
    fn seed_job(&mut self) -> Option<SeedJob> {
        let wanted = self.link == LinkStatus::Up && self.fault.is_none() && !self.seeded;
        let telemetry = self
            .telemetry
            .filter(|_| wanted && self.telemetry_is_fresh())?;
        let measured = Positions {
            legs_m: telemetry.legs_m,
            cables_m: telemetry.cables_m,
        };
        let reach = match self.way_back {
            true => SeedReach::AlongPath,
            false => SeedReach::Anywhere,
        };
        let unmoved = self
            .start_refused
            .is_some_and(|refused| !moved_from(&refused.at, &measured));
        if unmoved && reach == SeedReach::Anywhere {
            return None;
        }
        self.next_job += 1;
        Some(SeedJob {
            id: self.next_job,
            measured,
            reach,
            tip_wrench: self.tip_wrench(),
        })
    }

    /// Adopts the measured state when its forward solve passes the gate.
    fn apply_seed(&mut self, job: &SeedJob, result: &SeedResult, events: &mut Vec<Event>) {
        if self.fault.is_some() || self.seeded {
            return;
        }
        let measured = job.measured;
        let (cable_map, jaw_rad) = self
            .settings
            .gripper
            .cable_map()
            .seeded_at(&measured.legs_m, &measured.cables_m);
        match self.check_seed(result, &measured, &jaw_rad) {
            Ok((settled, jaw_rad)) => {
                self.cable_map = cable_map;
                self.accepted = result.forward.pose;
                self.accepted_compliance_m_per_n = result.forward.outcome.compliance_m_per_n;
                self.accepted_max_strain = result.forward.outcome.worst_strain();
                self.legs_m = settled.legs_m;
                self.cables_m = settled.cables_m;
                self.jaw_rad = jaw_rad;
                self.seeded = true;
                self.resting = true;
                self.way_back = false;
                self.gated_legs_m = Some(settled.legs_m);
                self.start_refused = None;
                self.tracking_strikes = 0;
                self.ik_failures = 0;
                events.push(Event::Seeded);
            }
            Err(rejection) => {
                let kind = std::mem::discriminant(&rejection);
                if self.start_refused.map(|refused| refused.kind) != Some(kind) {
                    events.push(Event::StartRefused(rejection));
                }
                self.start_refused = Some(StartRefusal { at: measured, kind });
            }
        }
    }

    /// The gate for a start-up configuration: the forward solve converged to a finite
    /// pose, strain and stability within limits, every actuator inside its stroke to
    /// within [`STROKE_MEASUREMENT_TOLERANCE_M`] (steps measured from itself: zero), the
    /// jaws inside their virtual limits to within their holding accuracy; the positions
    /// and jaws to command (moved onto a limit they read a hair beyond).
    fn check_seed(
        &self,
        result: &SeedResult,
        measured: &Positions,
        jaw_rad: &[f64; 2],
    ) -> Result<(Positions, [f64; 2]), Rejection> {
        let forward = &result.forward;
        let pose = forward.pose;
        let pose_finite = pose
            .translation
            .vector
            .iter()
            .chain(pose.rotation.coords.iter())
            .all(|v| v.is_finite());
        if forward.status == IkStatus::Converged && !pose_finite {
            return Err(Rejection::NonFinite);
        }
        let tolerance = STROKE_MEASUREMENT_TOLERANCE_M;
        let settled = Positions {
            legs_m: measured
                .legs_m
                .map(|q| self.limits.leg_range.settle(q, tolerance)),
            cables_m: measured
                .cables_m
                .map(|x| self.limits.cable_range.settle(x, tolerance)),
        };
        let outcome = IkOutcome {
            status: forward.status,
            q_m: settled.legs_m,
            ..forward.outcome
        };
        let at_rest = StepReference {
            commanded: settled,
            measured: settled,
            compliance_m_per_n: f64::INFINITY,
            max_strain: f64::INFINITY,
        };
        check_solution(&self.limits, &outcome, &settled.cables_m, &at_rest)?;
        let jaws = self
            .jaw_limits
            .settle_measured(jaw_rad)
            .map_err(|(jaw, limit)| Rejection::JawOutside { jaw, limit })?;
        Ok((settled, jaws))
    }

    fn dt_s(&self) -> f64 {
        1.0 / self.settings.tick_hz
    }

    /// The setpoints last sent and the positions last measured (the setpoints again
    /// when no telemetry has come).
    fn reference(&self) -> StepReference {
        let commanded = Positions {
            legs_m: self.legs_m,
            cables_m: self.cables_m,
        };
        let measured = self.telemetry.map_or(commanded, |t| Positions {
            legs_m: t.legs_m,
            cables_m: t.cables_m,
        });
        StepReference {
            commanded,
            measured,
            compliance_m_per_n: self.accepted_compliance_m_per_n,
            max_strain: self.accepted_max_strain,
        }
    }

    fn command_jaws(&mut self, command: &OperatorCommand, events: &mut Vec<Event>) {
        let (mut next, cuts) =
            next_jaw_angles(&self.jaw_limits, self.jaw_rad, command.jaws, self.dt_s());
        if self.relieving.is_some() {
            // Relieving a pull: a jaw may open (let go), never close (grip harder).
            for (next, now) in next.iter_mut().zip(self.jaw_rad) {
                *next = next.max(now);
            }
        }
        for (jaw, cut) in cuts.iter().enumerate() {
            if let Some(limit) = *cut {
                events.push(Event::JawLimited { jaw, limit });
            }
        }
        if next == self.jaw_rad {
            return;
        }
        let cables = self.cable_map.cables(&self.legs_m, &next);
        match check_cables(&self.limits, &cables, &self.reference()) {
            Ok(()) => self.jaw_rad = next,
            Err(rejection) => events.push(Event::JawRejected(rejection)),
        }
    }

    /// The pose the operator asks for this tick: towards home at the jog speed while
    /// the go-home control is held, else the integrated twist, the clutched device or a
    /// step towards a playlist's pose.
    fn proposed_pose(&mut self, command: &OperatorCommand) -> Option<Isometry3<f64>> {
        let jog_m_s = self.settings.jog_speed_mm_s * 1e-3;
        let jog_rad_s = self.settings.jog_speed_deg_s.to_radians();
        if command.go_home {
            return Some(self.jog_toward(self.home, jog_m_s, jog_rad_s));
        }
        match command.motion {
            Motion::Toward {
                pose,
                linear_m_s,
                angular_rad_s,
            } => Some(self.jog_toward(
                pose,
                capped_speed(linear_m_s, jog_m_s),
                capped_speed(angular_rad_s, jog_rad_s),
            )),
            Motion::Velocity(twist) if twist.is_finite() && !twist.is_zero() => Some(integrate(
                &self.accepted,
                &twist,
                self.dt_s(),
                self.settings.twist_frame,
            )),
            Motion::Velocity(_) => None,
            Motion::DevicePose(device) => Some(self.clutch.map(&device, &self.accepted)),
        }
    }

    /// One tick's step from the accepted pose towards `pose` at these speeds (a move
    /// that is not the clutched device's: the clutch lets go).
    fn jog_toward(
        &mut self,
        pose: Isometry3<f64>,
        linear_m_s: f64,
        angular_rad_s: f64,
    ) -> Isometry3<f64> {
        self.clutch.release();
        let dt = self.dt_s();
        step_toward(&self.accepted, &pose, linear_m_s * dt, angular_rad_s * dt)
    }

    fn propose(&mut self, command: &OperatorCommand, events: &mut Vec<Event>) -> Option<IkJob> {
        let proposed = self.proposed_pose(command)?;
        let finite = proposed
            .translation
            .vector
            .iter()
            .chain(proposed.rotation.coords.iter())
            .all(|v| v.is_finite());
        if !finite {
            return None;
        }
        let clamped = clamp(&self.settings.workspace, &self.home, &proposed);
        if clamped.was_clamped {
            events.push(Event::TargetClamped);
        }
        // After the clamp, which works per axis and could bring back a part against
        // the force.
        let target = self.relieved(clamped.pose);
        if target == self.accepted {
            return None;
        }
        self.next_job += 1;
        Some(IkJob {
            id: self.next_job,
            from: self.accepted,
            to: target,
            reference: self.reference(),
            jaw_rad: self.jaw_rad,
            limits: self.limits,
            cable_map: self.cable_map,
            max_bisections: self.settings.max_bisections,
            tip_wrench: self.tip_wrench(),
        })
    }

    /// The tip wrench the solver is to assume: the sensed one grown by its bound (the
    /// worse case, [`SensedWrench::worst_case`]) with a `[teleop.sensing]` source and an
    /// estimate, else none.
    fn tip_wrench(&self) -> [f64; 6] {
        self.sensed
            .filter(|_| self.settings.sensing.enabled())
            .map_or([0.0; 6], |s| s.worst_case())
    }

    fn apply_result(&mut self, result: Option<StepResult>, events: &mut Vec<Event>) {
        let Some(result) = result else {
            events.push(Event::StepRejected(Rejection::DeadlineMissed));
            self.count_ik_failure(events);
            return;
        };
        for rejection in [result.full_rejection, result.followed_rejection]
            .into_iter()
            .flatten()
        {
            events.push(Event::StepRejected(rejection));
        }
        match result.accepted.map(|step| (step, self.regate(&step))) {
            Some((step, Ok(()))) => {
                self.accepted = step.pose;
                self.accepted_compliance_m_per_n = step.outcome.compliance_m_per_n;
                self.accepted_max_strain = step.outcome.worst_strain();
                self.legs_m = step.outcome.q_m;
                self.gated_legs_m = Some(step.outcome.q_m);
                self.ik_failures = 0;
                events.push(Event::StepAccepted {
                    fraction: step.fraction,
                    slid_axes: step.slid_axes,
                    solves: result.solves,
                });
            }
            Some((_, Err(rejection))) => events.push(Event::StepRejected(rejection)),
            // Not converging where the last pose still solves is the workspace's edge.
            None if result.full_outcome.status != IkStatus::Converged
                && result.held_pose_solves != Some(true) =>
            {
                self.count_ik_failure(events)
            }
            None => self.ik_failures = 0,
        }
    }

    /// Checks an accepted step again here, with cables recomputed: nothing is sent
    /// that this core did not gate itself, whatever ran the search.
    fn regate(&self, step: &AcceptedStep) -> Result<(), Rejection> {
        let cables = self.cable_map.cables(&step.outcome.q_m, &self.jaw_rad);
        check_solution(&self.limits, &step.outcome, &cables, &self.reference())
    }

    fn count_ik_failure(&mut self, events: &mut Vec<Event>) {
        self.ik_failures += 1;
        if self.ik_failures >= self.settings.ik_failure_ticks() {
            self.latch(
                FaultReason::IkFailures {
                    consecutive: self.ik_failures,
                },
                events,
            );
        }
    }
}

/// A start-up refusal: said once per kind, and not tried again in place.
#[derive(Debug, Clone, Copy)]
struct StartRefusal {
    /// Where the actuators were measured: the start is not tried again on its own until
    /// they have moved [`SEED_RETRY_MOVE_M`] from there.
    at: Positions,
    /// The kind of refusal reported, so it is said once.
    kind: std::mem::Discriminant<Rejection>,
}

/// Whether any actuator of `now` is more than [`SEED_RETRY_MOVE_M`] from where it was.
fn moved_from(then: &Positions, now: &Positions) -> bool {
    let legs = then.legs_m.iter().zip(&now.legs_m);
    let cables = then.cables_m.iter().zip(&now.cables_m);
    legs.chain(cables)
        .any(|(a, b)| (a - b).abs() > SEED_RETRY_MOVE_M)
}
