//! The messages of our own channels (`/pcr/...`): the record's contract with analysis
//! tools.
//!
//! Every message is JSON with a JSON Schema derived from these types, so any MCAP
//! reader decodes it without this crate. An `Option` that is `None` is left out of the
//! JSON; a non-finite float is written as `null` (serde_json's rule), which the schema
//! (a plain `number`) does not admit: readers should take `null` as NaN. Every message carries [`Stamp`] (flattened:
//! `tick` and `t_ns` at the top level); the MCAP record around it carries the
//! per-channel sequence number the recorder assigns. All values are SI (m, rad, N, s);
//! the unit is in each field name.
//!
//! The types mirror the daemon's (pcr-teleop's) on purpose without depending on them:
//! the daemon converts its values into these, and a change inside the daemon does not
//! silently change the recorded format.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Number of legs (NiTi tubes).
pub const LEGS: usize = 6;
/// Number of jaw-cable actuators.
pub const CABLES: usize = 4;
/// Number of jaws.
pub const JAWS: usize = 2;

/// When a message was produced: which tick, and the monotonic time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Stamp {
    /// The daemon's tick counter (the tick during which this was produced), from 0.
    pub tick: u64,
    /// Monotonic time since the start of the session, ns.
    pub t_ns: u64,
}

/// The teleoperation state, as recorded every tick on `/pcr/state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StateMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The core's state after the tick.
    pub state: StateKind,
    /// The latched fault while `state` is `fault` (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<Fault>,
    /// The serial link's status.
    pub link: LinkState,
}

/// The states of the teleoperation core.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StateKind {
    /// No link to the board.
    Disconnected,
    /// Link open, handshake in progress.
    Handshaking,
    /// Connected and braked, until the commanded state is seeded from the measured one.
    Starting,
    /// Connected after a refused start, the operator holding the deadman: the legs are
    /// driven slowly back towards the last configuration the gate passed.
    WayBack,
    /// Connected, holding the last accepted setpoints.
    Idle,
    /// The operator holds the deadman: the target follows the input.
    Engaged,
    /// A fault is latched (see `fault`).
    Fault,
}

/// The serial link's status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum LinkState {
    /// No port, or the port closed.
    Down,
    /// Handshake in progress.
    Handshaking,
    /// Setpoints flow, telemetry expected.
    Up,
}

/// An actuator by kind and index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", content = "index", rename_all = "snake_case")]
pub enum ActuatorRef {
    /// Leg actuator 0..6.
    Leg(usize),
    /// Cable actuator 0..4.
    Cable(usize),
}

/// Why a fault was latched. Tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Fault {
    /// The link went down while connected.
    LinkLost,
    /// No telemetry within the timeout.
    TelemetryStale,
    /// An actuator did not follow its setpoint.
    TrackingError {
        /// The worst actuator.
        actuator: ActuatorRef,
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
    /// The sensed tip force exceeded the force limit.
    ForceLimit {
        /// The sensed force's magnitude, N.
        force_n: f64,
        /// The limit, N.
        limit_n: f64,
    },
    /// The operator moved with no sensed tip force of the configured age.
    ForceUnsensed,
    /// A fault the daemon raised outside the core (device error, I/O).
    Daemon {
        /// What happened, for the operator.
        detail: String,
    },
}

/// A fault event on `/pcr/faults`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FaultMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// What happened to the fault.
    pub action: FaultAction,
    /// The fault.
    pub fault: Fault,
}

/// What happened to a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FaultAction {
    /// The fault was latched.
    Latched,
    /// The operator cleared it.
    Cleared,
    /// A clear request was refused: the condition persists.
    ClearRefused,
    /// The board's fault flags were acknowledged (FAULT_ACK) for a clear request.
    BoardAcknowledged,
}

/// A rigid pose in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PoseMsg {
    /// Position, m.
    pub position_m: [f64; 3],
    /// Orientation, unit quaternion `[x, y, z, w]`.
    pub orientation_xyzw: [f64; 4],
}

/// The accepted end-effector target after the tick, on `/pcr/target`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TargetMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The target pose of the end effector in the base frame.
    pub pose: PoseMsg,
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// The residual met the tolerance.
    Converged,
    /// The iteration budget ran out.
    NotConverged,
    /// The solve broke down.
    Failed,
}

/// One inverse solve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct IkSolution {
    /// How it ended.
    pub status: SolveStatus,
    /// Leg displacements from home, m (the `q` of `pcr solve --q-mm`).
    pub q_m: [f64; LEGS],
    /// Axial actuator force at each leg base, N.
    pub tau_n: [f64; LEGS],
    /// Largest bending strain along each tube (dimensionless).
    pub strain: [f64; LEGS],
    /// Solver iterations used.
    pub iterations: u32,
    /// With an approximate IK model: how far the Cosserat solution of these legs puts
    /// the end effector from the target, m (absent with the Cosserat inverse).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_error_m: Option<f64>,
    /// The same, the angle between the reached and the target rotation, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_error_rad: Option<f64>,
}

/// The step (or fraction of it) that passed the gate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AcceptedSolution {
    /// Fraction of the straight-line step accepted before sliding, [0, 1].
    pub fraction: f64,
    /// Bit mask of base-frame axes (x, y, z, rx, ry, rz = bits 0..5) whose remainder
    /// was then accepted (sliding along a limit).
    pub slid_axes: u8,
    /// Its solve.
    pub solution: IkSolution,
}

/// The tick's IK search, on `/pcr/ik`: the solve of the full step at the top level.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct IkMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The solve of the full proposed step.
    #[serde(flatten)]
    pub full: IkSolution,
    /// What was accepted, if any fraction above 0 passed the gate (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accepted: Option<AcceptedSolution>,
    /// Solves performed this tick, the full step included.
    pub solves: u32,
    /// Wall time of the whole search on the IK thread, s.
    pub solve_time_s: f64,
    /// Earlier jobs that missed their deadline and that the IK thread then dropped
    /// unsolved, since its previous answer (0 in recordings made before it was kept).
    #[serde(default)]
    pub stale_dropped: u32,
}

/// Why the gate refused a candidate (the first check it failed). Tagged by `kind`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Rejection {
    /// The solver did not converge.
    NotConverged {
        /// How the solve ended.
        status: SolveStatus,
    },
    /// A setpoint or strain is NaN or infinite.
    NonFinite,
    /// A tube would exceed the strain limit.
    StrainLimit {
        /// Tube index.
        tube: usize,
        /// Its maximum strain.
        strain: f64,
    },
    /// A leg would leave its stroke.
    LegStroke {
        /// Leg index.
        leg: usize,
        /// The displacement asked, m.
        q_m: f64,
    },
    /// The equilibrium would be too close to losing its stability, or past it.
    Unstable {
        /// Its softest compliance with the actuators held, m/N; absent when it is not
        /// stable at all.
        compliance_m_per_n: Option<f64>,
    },
    /// A cable actuator would leave its stroke.
    CableStroke {
        /// Cable index.
        cable: usize,
        /// The displacement asked, m.
        position_m: f64,
    },
    /// A leg would move further than it can in one tick.
    LegStep {
        /// Leg index.
        leg: usize,
        /// The move asked, m.
        step_m: f64,
    },
    /// A cable actuator would move further than it can in one tick.
    CableStep {
        /// Cable index.
        cable: usize,
        /// The move asked, m.
        step_m: f64,
    },
    /// A leg would be commanded further from its measured position than it may lag.
    LegLead {
        /// Leg index.
        leg: usize,
        /// Command minus measured position, m.
        lead_m: f64,
    },
    /// A cable actuator would be commanded further from its measured position than it
    /// may lag.
    CableLead {
        /// Cable index.
        cable: usize,
        /// Command minus measured position, m.
        lead_m: f64,
    },
    /// The jaws measured at start-up lie outside their virtual limits.
    JawOutside {
        /// Jaw index.
        jaw: usize,
        /// The limit.
        limit: JawLimitKind,
    },
    /// The solver's answer missed the tick's deadline.
    DeadlineMissed,
}

/// Which virtual limit cut a jaw command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum JawLimitKind {
    /// The jaw's own range.
    Range,
    /// The minimum gap to the other jaw.
    Gap,
}

/// One decision of the gate. Tagged by `decision`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "decision", rename_all = "snake_case")]
pub enum GateDecision {
    /// The step (or a fraction of it) passed and was commanded.
    StepAccepted {
        /// Fraction of the straight-line step, [0, 1].
        fraction: f64,
        /// Axes slid along after bisecting (bit mask, as in [`AcceptedSolution`]).
        slid_axes: u8,
        /// Solves used.
        solves: u32,
    },
    /// The full proposed step failed (a fraction may still be accepted).
    StepRejected {
        /// Why.
        reason: Rejection,
    },
    /// The proposed target was moved into the configured workspace.
    TargetClamped,
    /// The commanded state was seeded from the measured one (start-up, after a clear).
    Seeded,
    /// The measured start-up configuration failed the gate: the board stays braked.
    StartRefused {
        /// Why.
        reason: Rejection,
    },
    /// The operator holds the deadman after a refused start: a way back drives the legs
    /// along the straight line from `from_legs_m` towards `to_legs_m` (the last
    /// configuration the gate passed), never beyond it; the setpoints that follow, until
    /// the next `seeded` or a release, are that line's, not gated solutions.
    WayBack {
        /// The measured legs where the way back starts, m.
        from_legs_m: [f64; LEGS],
        /// The legs of the last configuration the gate passed, m.
        to_legs_m: [f64; LEGS],
    },
    /// A jaw command was cut by a virtual limit.
    JawLimited {
        /// Jaw index, 0 or 1.
        jaw: usize,
        /// The limit.
        limit: JawLimitKind,
    },
    /// The jaw move was refused.
    JawRejected {
        /// Why.
        reason: Rejection,
    },
    /// The passive stiffness mode went on: its gain was designed at the commanded pose.
    StiffnessOn {
        /// The damping `alpha` of eq. 5.12.
        alpha: f64,
        /// The loop's spectral radius with it (filter included).
        loop_radius: f64,
    },
    /// Switching the stiffness mode on was refused.
    StiffnessRefused {
        /// Why (its own key: `reason` is a gate rejection in the other decisions, and a
        /// merged schema gives each key one type).
        refusal: StiffnessRefusalKind,
    },
    /// The stiffness mode went off.
    StiffnessOff {
        /// Why.
        cause: StiffnessOffKind,
    },
    /// The stiffness loop's leg setpoints passed and were commanded.
    StiffnessStep {
        /// The largest leg offset from `q_d`, m.
        largest_offset_m: f64,
        /// A leg was cut to its offset limit or rate.
        clamped: bool,
    },
}

/// Why switching the stiffness mode on was refused. Tagged by `kind`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StiffnessRefusalKind {
    /// The solver had no model to design the gain with.
    NoModel,
    /// The session has no `[teleop.stiffness]`.
    NotConfigured,
    /// The zero-load inverse at the pose did not converge.
    InverseFailed,
    /// Eq. 5.11 has no gain at the pose.
    Singular,
    /// The loop would not settle.
    Unstable {
        /// Its spectral radius.
        radius: f64,
        /// The damping it was computed with.
        alpha: f64,
    },
}

/// Why the stiffness mode went off.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum StiffnessOffKind {
    /// The operator switched it off.
    Operator,
    /// A fault latched.
    Fault,
}

/// A gate decision on `/pcr/gate` (one message per decision; a tick may have several).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct GateMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The decision.
    #[serde(flatten)]
    pub decision: GateDecision,
}

/// The setpoints sent this tick, on `/pcr/setpoints`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SetpointsMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The setpoint sequence number on the wire, +1 per setpoint sent.
    pub seq: u64,
    /// Leg setpoints: q, displacement from home, m (as `pcr solve --q-mm`, in m).
    pub legs_m: [f64; LEGS],
    /// Cable actuator setpoints, displacement from home, m.
    pub cables_m: [f64; CABLES],
    /// The jaw angles these cables realise, rad.
    pub jaw_rad: [f64; JAWS],
}

/// One telemetry sample from the board, on `/pcr/telemetry`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TelemetryMsg {
    /// When (the tick that consumed it).
    #[serde(flatten)]
    pub stamp: Stamp,
    /// Monotonic time the sample arrived, ns since the start of the session.
    pub received_ns: u64,
    /// Measured leg positions, m from home.
    pub legs_m: [f64; LEGS],
    /// Measured cable actuator positions, m from home.
    pub cables_m: [f64; CABLES],
    /// Firmware fault flags; any bit set is a fault.
    pub fault_flags: u32,
}

/// The operator command of one tick after arbitration, on `/pcr/command`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CommandMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// Deadman / enable held.
    pub enabled: bool,
    /// Requested motion.
    pub motion: MotionCommand,
    /// Requested motion of each jaw.
    pub jaws: [JawCommandMsg; JAWS],
    /// The operator asked to clear a latched fault.
    pub clear_fault: bool,
    /// The operator asked to move home at the jog speed.
    #[serde(default)]
    pub go_home: bool,
    /// The operator asked to zero the load cells (absent in recordings made before it
    /// existed).
    #[serde(default)]
    pub zero_forces: bool,
    /// The operator's stiffness-mode switch was held (absent in recordings made before
    /// it existed).
    #[serde(default)]
    pub toggle_stiffness: bool,
}

/// Requested end-effector motion. Tagged by `kind`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MotionCommand {
    /// A twist to integrate.
    Velocity {
        /// Linear velocity, m/s.
        linear_m_s: [f64; 3],
        /// Angular velocity, rad/s.
        angular_rad_s: [f64; 3],
    },
    /// An absolute device pose (device frame).
    DevicePose {
        /// The device pose.
        pose: PoseMsg,
    },
    /// A pose of the robot's base frame to move towards at these speeds (an
    /// experiment's playlist).
    Toward {
        /// Where to go.
        pose: PoseMsg,
        /// Translation speed, m/s.
        speed_m_s: f64,
        /// Rotation speed, rad/s.
        speed_rad_s: f64,
    },
}

/// Requested motion of one jaw. Tagged by `kind`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", content = "value", rename_all = "snake_case")]
pub enum JawCommandMsg {
    /// Keep the current angle.
    Hold,
    /// Turn at this rate, rad/s.
    RateRadS(f64),
    /// Go to this angle, rad.
    AngleRad(f64),
}

/// A raw input event as a device delivered it, on `/pcr/input`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct InputMsg {
    /// When it arrived (the tick then current).
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The configured name of the source (e.g. `gamepad`, `spacemouse`, `script`).
    pub source: String,
    /// The event.
    pub event: InputEvent,
}

/// A raw input event. Tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum InputEvent {
    /// A gamepad appeared.
    GamepadConnected,
    /// The gamepad went away.
    GamepadDisconnected,
    /// A gamepad axis reading in [-1, 1].
    GamepadAxis {
        /// The axis (gilrs name, e.g. `LeftStickX`).
        axis: String,
        /// The reading.
        value: f64,
    },
    /// A gamepad button changed.
    GamepadButton {
        /// The button (gilrs name, e.g. `South`).
        button: String,
        /// True when pressed.
        pressed: bool,
    },
    /// SpaceMouse deflection in device counts.
    SpaceMouseMotion {
        /// Translation x, y, z.
        translation: [i32; 3],
        /// Rotation rx, ry, rz.
        rotation: [i32; 3],
        /// Milliseconds since the previous motion event (spacenavd's period).
        period_ms: i32,
    },
    /// A SpaceMouse button changed.
    SpaceMouseButton {
        /// Button number (spacenavd's).
        button_number: u32,
        /// True on press.
        pressed: bool,
    },
    /// A sample of an absolute pose stream.
    PoseSample {
        /// Device timestamp, s.
        t_s: f64,
        /// Stylus pose in the device frame.
        pose: PoseMsg,
        /// Clutch held.
        clutch: bool,
        /// Other buttons, numbered from 0.
        buttons: Vec<bool>,
    },
    /// A scripted step became active.
    ScriptStep {
        /// Start of the step, s from the start of the session.
        at_s: f64,
        /// Deadman held.
        deadman: bool,
        /// Linear velocity, m/s.
        linear_m_s: [f64; 3],
        /// Angular velocity, rad/s.
        angular_rad_s: [f64; 3],
        /// Jaw target angles, rad, if commanded (absent otherwise).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        jaw_rad: Option<[f64; JAWS]>,
        /// Clear a latched fault.
        clear_fault: bool,
        /// Move home at the jog speed (absent in recordings made before it existed).
        #[serde(default)]
        go_home: bool,
        /// Zero the load cells (absent in recordings made before it existed).
        #[serde(default)]
        zero_forces: bool,
        /// Press the stiffness mode's switch (absent in recordings made before it
        /// existed).
        #[serde(default)]
        toggle_stiffness: bool,
        /// The tip wrench hung on the emulated robot, N and N m (absent: unchanged).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        tip_wrench_n: Option<[f64; 6]>,
    },
    /// The device or its connection went away (gamepad thread, spacenavd socket,
    /// pose-stream client, stdin): the source's command is stop from here.
    SourceLost,
    /// Input refused at the edge or by its decoder (an over-long or non-UTF-8 line,
    /// bad JSON, a non-finite number, a stretched quaternion, an old timestamp): it
    /// changed nothing.
    Rejected {
        /// Why it was refused.
        reason: String,
        /// The first characters of what was received (empty for binary input).
        excerpt: String,
    },
}

/// Frames the host's decoder dropped, by reason (docs/protocol.md Sec. 1.1).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct DecodeDrops {
    /// Malformed COBS.
    pub cobs: u64,
    /// Shorter than header + CRC.
    pub short: u64,
    /// Longer than the maximum frame.
    pub oversize: u64,
    /// CRC mismatch (corrupted bytes).
    pub crc: u64,
    /// Wrong protocol version.
    pub version: u64,
    /// Unknown message type.
    pub msg_type: u64,
    /// Body length wrong for the type.
    pub length: u64,
    /// A field with an undefined value.
    pub field: u64,
}

/// The serial link's counters since the daemon started, on `/pcr/link` once a second:
/// what an auditor needs to judge a line's health (docs/protocol.md Sec. 2.4 says what
/// each counts).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LinkStatsMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The link's status now.
    pub link: LinkState,
    /// The current host session id (0 before the first handshake).
    pub session_id: u32,
    /// Ports opened.
    pub connects: u64,
    /// Failed attempts to open the port.
    pub open_failures: u64,
    /// HELLO frames sent.
    pub hellos_sent: u64,
    /// Completed handshakes.
    pub handshakes: u64,
    /// Handshakes that failed (no READY in time, a refused configuration).
    pub handshake_failures: u64,
    /// CONFIG frames resent for want of an ACK.
    pub config_retries: u64,
    /// Configurations started over (a READY of our session in the middle).
    pub config_restarts: u64,
    /// Valid frames received.
    pub frames_received: u64,
    /// Valid frames that did not belong where they came (ignored).
    pub frames_ignored: u64,
    /// TELEMETRY frames received while up.
    pub telemetry: u64,
    /// Frames dropped by the decoder, by reason.
    pub decode_drops: DecodeDrops,
    /// Link losses (read or write error, silence while up).
    pub losses: u64,
    /// Sessions ended by a board reset or another host.
    pub board_resets: u64,
    /// ERROR replies from the board.
    pub board_errors: u64,
    /// FAULT frames from the board.
    pub board_faults: u64,
    /// SETPOINTS written.
    pub setpoints_sent: u64,
    /// Setpoints refused before encoding (a target with no micrometre value).
    pub setpoints_refused: u64,
    /// BRAKE frames written.
    pub brakes_sent: u64,
    /// FAULT_ACK frames written.
    pub fault_acks_sent: u64,
    /// Outgoing messages dropped (the writer queue full, or the link not in a state
    /// for them).
    pub outgoing_dropped: u64,
    /// Writes to the port that failed.
    pub write_failures: u64,
}

/// The input source's counters since the daemon started, on `/pcr/input_stats` once
/// a second.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct InputStatsMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The source (as on `/pcr/input`).
    pub source: String,
    /// Raw events the decoder accepted.
    pub events: u64,
    /// Lines or packets refused (each is on `/pcr/input` as `rejected`).
    pub rejected: u64,
    /// Raw events dropped because the tick's queue was full.
    pub dropped: u64,
    /// Times the device or its connection went away.
    pub losses: u64,
}

/// The optical tracker as a tick saw it, on `/pcr/tracker` every tick of a session with
/// a `[tracker]`: a measurement of the gripper (calibration, accuracy experiments), never
/// an input of the control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrackerMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The tracker server, `ip:port`.
    pub server: String,
    /// The base marker's stream.
    pub base: TrackerStream,
    /// The tip marker's stream.
    pub tip: TrackerStream,
}

/// The force sensing of one tick, on `/pcr/force` (seed Sec. 5.1: the actuation-based
/// estimate `F_qtau` from the legs' load cells, with its 95 % bound, eq. 5.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ForceMsg {
    /// When (the tick).
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The core acted on the estimate this tick: it was no older than the configured
    /// age. False with no estimate, or a stale one.
    pub in_use: bool,
    /// The newest estimate, of whatever age (absent before the zero).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate: Option<ForceEstimateMsg>,
    /// The zero's offsets in force, N per leg (absent before the first zero).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offsets_n: Option<[f64; LEGS]>,
    /// Estimates and zeros whose solve did not converge, since the start.
    pub failures: u64,
    /// Samples a newer one replaced before the sensing thread took them.
    pub superseded: u64,
    /// The passive stiffness mode, with `[teleop.stiffness]` (absent otherwise, and in
    /// recordings made before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<StiffnessMsg>,
}

/// The passive stiffness mode of one tick (seed Sec. 5.2), on `/pcr/force`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StiffnessMsg {
    /// `off`, `requested` (switched on, its gain not yet designed) or `on`.
    pub mode: String,
    /// Each leg setpoint's offset from `q_d`, m (while on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offsets_m: Option<[f64; LEGS]>,
    /// The legs of the zero-load inverse at the commanded pose, m (while on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_d_m: Option<[f64; LEGS]>,
    /// The damping `alpha` in use (while on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// The loop's spectral radius (while on).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loop_radius: Option<f64>,
}

/// One estimate of the tip wrench.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ForceEstimateMsg {
    /// Monotonic time of the telemetry it was estimated from, ns since the session's
    /// start.
    pub measured_t_ns: u64,
    /// The force on the end effector, N (base frame: what the environment applies).
    pub force_n: [f64; 3],
    /// The moment about the end-effector centroid, N m (base frame).
    pub moment_nm: [f64; 3],
    /// The 95 % bound of each force component, N.
    pub force_bound_n: [f64; 3],
    /// The 95 % bound of each moment component, N m.
    pub moment_bound_nm: [f64; 3],
    /// The filtered load-cell readings, N.
    pub readings_n: [f64; LEGS],
    /// The readings less the zero's offsets (the `tau` of `F_qtau`), N.
    pub tau_n: [f64; LEGS],
    /// Newton iterations of the solve.
    pub iterations: u32,
    /// The sensing thread's time for the solve and the bound, us.
    pub solve_us: u64,
}

/// An experiment's playlist at one of its moments, on `/pcr/experiment`: with
/// `/pcr/tracker`, what the poses file was made from (a measurement window opens and is
/// measured: average the fresh tracker poses between the two stamps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ExperimentMsg {
    /// When.
    #[serde(flatten)]
    pub stamp: Stamp,
    /// The visit's index in playing order.
    pub visit: u64,
    /// The pose's label.
    pub label: String,
    /// The round (0 for a pose's first visit).
    pub round: u32,
    /// What happened.
    pub event: VisitEventKind,
    /// The commanded end-effector pose of the visit (robot base frame).
    pub target: PoseMsg,
}

/// What happened to a visit of a playlist.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum VisitEventKind {
    /// The pose was reached; the dwell started.
    Arrived,
    /// The measurement window (the dwell's last `measure_s`) opened.
    WindowOpened,
    /// The dwell ended at the pose: measured (a row of the poses file, if the tracker saw
    /// the markers).
    Measured,
    /// The dwell ended at a pose that is not measured.
    Passed,
    /// The dwell was cut short (released, a fault): it starts again.
    Interrupted,
    /// Given up: the target came no closer for `unreachable_after_s`.
    Unreachable,
}

/// One tracker stream (a marker's TRANSFORMs, by device name) at the tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrackerStream {
    /// The OpenIGTLink device name, e.g. `BaseToTracker`.
    pub device: String,
    /// What is known of it.
    pub state: TrackerStreamState,
}

/// What is known of a tracker stream: a pose only while it is fresh, never an old one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TrackerStreamState {
    /// A pose received within the stale limit on a live connection.
    Fresh {
        /// The marker's frame in the tracker's reference frame (metres).
        pose: PoseMsg,
        /// The device's timestamp of the pose, ns since the Unix epoch (of the tracker's
        /// clock as the server relays it; never the host's).
        device_time_ns: u64,
        /// Host time since it was received, ns.
        age_ns: u64,
    },
    /// The newest pose is older than the stale limit (the marker is out of view, or the
    /// server stopped sending it): no pose.
    Stale {
        /// The device's timestamp of the newest pose, ns since the Unix epoch.
        device_time_ns: u64,
        /// Host time since it was received, ns.
        age_ns: u64,
    },
    /// The connection to the server is down: no pose.
    Lost {
        /// Why (the connect error, how the connection ended).
        why: String,
        /// For how long, ns.
        down_for_ns: u64,
    },
    /// Connected, but no pose of this stream has arrived since pcrd started.
    NeverSeen,
}
