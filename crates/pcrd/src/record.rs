//! The tick observer that records every tick with pcr-record (MCAP file and/or the
//! Foxglove live view): the daemon's values converted into the record's own message
//! types. Recording never blocks the tick: pcr-record queues and drops (and counts).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use nalgebra::Isometry3;
use pcr_igtl::StreamState;
use pcr_record::messages::{
    AcceptedSolution, ActuatorRef, CommandMsg, DecodeDrops, ExperimentMsg, Fault, FaultAction,
    FaultMsg, ForceEstimateMsg, ForceMsg, GateDecision, GateMsg, IkMsg, IkSolution, InputEvent,
    InputMsg, InputStatsMsg, JawCommandMsg, JawLimitKind, LinkState, LinkStatsMsg, MotionCommand,
    PoseMsg, Rejection as RecRejection, SetpointsMsg, SolveStatus, StateKind, StateMsg,
    StiffnessMsg, StiffnessOffKind, StiffnessRefusalKind, TargetMsg, TelemetryMsg, TrackerMsg,
    TrackerStream, TrackerStreamState, VisitEventKind,
};
use pcr_record::scene::{ForceView, RobotView, Rod, SceneStyle};
use pcr_record::{LiveViewConfig, RecordError, RecordStats, Recorder, RecorderConfig, Stamp};
use pcr_teleop::gate::Rejection;
use pcr_teleop::gripper::JawLimit;
use pcr_teleop::input::gamepad::GamepadEvent;
use pcr_teleop::input::playlist::{PlaylistTick, Visit, VisitEvent};
use pcr_teleop::input::spacemouse::SpnavEvent;
use pcr_teleop::input::{JawCommand, Motion};
use pcr_teleop::stiffness::StiffnessRefusal;
use pcr_teleop::teleop::{Actuator, Event, FaultReason, StiffnessMode, StiffnessOff};
use pcr_teleop::{IkOutcome, IkStatus, LinkStatus, TeleopState};

use crate::daemon::{TickObserver, TickReport};
use crate::ik::Rods;
use crate::link::LinkSnapshot;
use crate::sensing::SensingSnapshot;
use crate::sources::RawInput;
use crate::tracker::{StreamReading, TrackerReading};

/// Where to record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordOptions {
    /// The MCAP file, if any.
    pub path: Option<PathBuf>,
    /// The live view's loopback port, if any.
    pub live_view_port: Option<u16>,
    /// Flush period.
    pub flush_interval: Duration,
    /// Queue capacity.
    pub queue_capacity: usize,
    /// Session metadata (config path, versions).
    pub session: BTreeMap<String, String>,
}

/// How often the link's and the input's counters are recorded.
pub const STATS_PERIOD: Duration = Duration::from_secs(1);

/// Records every tick.
pub struct TickRecorder {
    recorder: Recorder,
    strain_limit: f64,
    source: String,
    /// When the counters were last recorded.
    stats_at: Option<Duration>,
    /// The file's write failure, once reported.
    failure: Option<String>,
    /// An experiment's visits, when the input is a playlist.
    experiment: Option<ExperimentLog>,
}

/// What `/pcr/experiment` needs of a playlist: each visit's label, round and target, and
/// whether the last tick was inside a measurement window.
#[derive(Debug, Default)]
struct ExperimentLog {
    visits: Vec<(String, u32, PoseMsg)>,
    measuring: bool,
}

impl std::fmt::Debug for TickRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TickRecorder")
            .field("source", &self.source)
            .finish_non_exhaustive()
    }
}

impl TickRecorder {
    /// Starts the recorder thread (and the live view).
    pub fn start(
        options: RecordOptions,
        strain_limit: f64,
        source: String,
    ) -> Result<Self, RecordError> {
        let recorder = Recorder::start(RecorderConfig {
            path: options.path,
            live_view: options.live_view_port.map(|port| LiveViewConfig { port }),
            queue_capacity: options.queue_capacity,
            flush_interval: options.flush_interval,
            session: options.session,
        })?;
        Ok(Self {
            recorder,
            strain_limit,
            source,
            stats_at: None,
            failure: None,
            experiment: None,
        })
    }

    /// Records an experiment's moments on `/pcr/experiment`: its `visits` in playing
    /// order.
    pub fn record_experiment(&mut self, visits: &[Visit]) {
        self.experiment = Some(ExperimentLog {
            visits: visits
                .iter()
                .map(|v| (v.label.clone(), v.round, pose_msg(&v.target)))
                .collect(),
            measuring: false,
        });
    }

    fn record_playlist(&mut self, stamp: Stamp, tick: &PlaylistTick) {
        let Some(log) = &mut self.experiment else {
            return;
        };
        let record = |visit: usize, event: VisitEventKind| {
            if let Some((label, round, target)) = log.visits.get(visit) {
                self.recorder.record(&ExperimentMsg {
                    stamp,
                    visit: visit as u64,
                    label: label.clone(),
                    round: *round,
                    event,
                    target: *target,
                });
            }
        };
        if let Some((visit, event)) = tick.event {
            record(visit, visit_event(event));
        }
        if tick.measuring && !log.measuring {
            record(tick.visit, VisitEventKind::WindowOpened);
        }
        log.measuring = tick.measuring;
    }

    /// The live view's bound port, when it runs.
    pub fn live_view_port(&self) -> Option<u16> {
        self.recorder.live_view_port()
    }

    /// A handle on the file's write failure, for the status line.
    pub fn failure_probe(&self) -> pcr_record::FailureProbe {
        self.recorder.failure_probe()
    }

    /// Logs a write failure of the file (`file: cause`) the first tick it shows: the
    /// session goes on unrecorded (motion matters more than the record) and the live
    /// view goes on.
    fn check_failure(&mut self) {
        if self.failure.is_some() {
            return;
        }
        self.failure = self.recorder.failure();
        if let Some(why) = &self.failure {
            tracing::error!(%why, "recording failed: the session goes on unrecorded");
        }
    }

    /// Drains the queue and finishes the file.
    pub fn finish(self) -> Result<RecordStats, RecordError> {
        self.recorder.finish()
    }
}

impl TickObserver for TickRecorder {
    fn observe(&mut self, report: &TickReport) {
        let stamp = Stamp {
            tick: report.tick,
            t_ns: nanos(report.now),
        };
        let rec = &self.recorder;
        let out = &report.output;
        for event in &report.inputs {
            if let Some(event) = input_event(event) {
                rec.record(&InputMsg {
                    stamp,
                    source: self.source.clone(),
                    event,
                });
            }
        }
        rec.record(&command_msg(stamp, report));
        rec.record(&state_msg(stamp, out.state, report.link.status));
        rec.record(&TargetMsg {
            stamp,
            pose: pose_msg(&out.target),
        });
        if let Some((search, ik)) = out.search.zip(report.ik) {
            rec.record(&IkMsg {
                stamp,
                full: solution(&search.full_outcome),
                accepted: search.accepted.map(|a| AcceptedSolution {
                    fraction: a.fraction,
                    slid_axes: a.slid_axes,
                    solution: solution(&a.outcome),
                }),
                solves: search.solves,
                solve_time_s: ik.solve_time.as_secs_f64(),
                stale_dropped: ik.stale_dropped,
            });
        }
        for event in &out.events {
            record_event(rec, stamp, event);
        }
        if let Some(s) = out.setpoints() {
            rec.record(&SetpointsMsg {
                stamp,
                seq: s.seq,
                legs_m: s.legs_m,
                cables_m: s.cables_m,
                jaw_rad: s.jaw_rad,
            });
        }
        if let Some(t) = report.link.telemetry {
            rec.record(&TelemetryMsg {
                stamp,
                received_ns: nanos(t.received_at),
                legs_m: t.legs_m,
                cables_m: t.cables_m,
                fault_flags: t.fault_flags,
            });
        }
        let jaw_rad = report.jaw_rad;
        let view = RobotView {
            force: report.sensing.map(|_| ForceView {
                force_n: report.sensed.map(|s| s.force_n.into()),
                bound_n: report.sensed.map_or([0.0; 3], |s| s.force_bound_n.into()),
            }),
            stamp,
            ee_pose: pose_msg(&out.target),
            rods: rods(&report.rods),
            jaw_rad,
            strain_limit: self.strain_limit,
            style: SceneStyle::default(),
        };
        rec.record(&view.transforms());
        rec.record(&view.scene());
        if let Some(tracker) = &report.tracker {
            rec.record(&tracker_msg(stamp, tracker));
        }
        if let Some(sensing) = &report.sensing {
            let mut msg = force_msg(stamp, sensing, report.sensed.is_some());
            msg.stiffness = stiffness_msg(report);
            rec.record(&msg);
        }
        if let Some(tick) = &report.experiment {
            self.record_playlist(stamp, tick);
        }
        self.record_stats(stamp, report);
        self.check_failure();
    }
}

impl TickRecorder {
    /// The link's and the input's counters, on the first tick and then every
    /// [`STATS_PERIOD`].
    fn record_stats(&mut self, stamp: Stamp, report: &TickReport) {
        if self
            .stats_at
            .is_some_and(|at| report.now.saturating_sub(at) < STATS_PERIOD)
        {
            return;
        }
        self.stats_at = Some(report.now);
        self.recorder.record(&link_stats(stamp, &report.link));
        let input = report.input_stats;
        self.recorder.record(&InputStatsMsg {
            stamp,
            source: self.source.clone(),
            events: input.events,
            rejected: input.rejected,
            dropped: input.dropped,
            losses: input.losses,
        });
    }
}

fn link_stats(stamp: Stamp, link: &LinkSnapshot) -> LinkStatsMsg {
    let c = &link.counters;
    let d = &c.decode_drops;
    LinkStatsMsg {
        stamp,
        link: link_state(link.status),
        session_id: link.session_id,
        connects: c.connects,
        open_failures: link.open_failures,
        hellos_sent: c.hellos_sent,
        handshakes: c.handshakes,
        handshake_failures: c.handshake_failures,
        config_retries: c.config_retries,
        config_restarts: c.config_restarts,
        frames_received: c.frames_received,
        frames_ignored: c.frames_ignored,
        telemetry: c.telemetry,
        decode_drops: DecodeDrops {
            cobs: d.cobs,
            short: d.short,
            oversize: d.oversize,
            crc: d.crc,
            version: d.version,
            msg_type: d.msg_type,
            length: d.length,
            field: d.field,
        },
        losses: c.losses,
        board_resets: c.board_resets,
        board_errors: c.board_errors,
        board_faults: c.board_faults,
        setpoints_sent: c.setpoints_sent,
        setpoints_refused: c.setpoints_refused,
        brakes_sent: c.brakes_sent,
        fault_acks_sent: c.fault_acks_sent,
        outgoing_dropped: c.outgoing_dropped + link.queue_dropped,
        write_failures: c.write_failures,
    }
}

fn visit_event(event: VisitEvent) -> VisitEventKind {
    match event {
        VisitEvent::Arrived => VisitEventKind::Arrived,
        VisitEvent::Measured => VisitEventKind::Measured,
        VisitEvent::Passed => VisitEventKind::Passed,
        VisitEvent::Interrupted => VisitEventKind::Interrupted,
        VisitEvent::Unreachable => VisitEventKind::Unreachable,
    }
}

fn force_msg(stamp: Stamp, sensing: &SensingSnapshot, in_use: bool) -> ForceMsg {
    ForceMsg {
        stamp,
        in_use,
        estimate: sensing.estimate.as_ref().map(|e| ForceEstimateMsg {
            measured_t_ns: nanos(e.wrench.measured_at),
            force_n: e.wrench.force_n.into(),
            moment_nm: e.wrench.moment_nm.into(),
            force_bound_n: e.wrench.force_bound_n.into(),
            moment_bound_nm: e.wrench.moment_bound_nm.into(),
            readings_n: e.readings_n,
            tau_n: e.tau_n,
            iterations: e.iterations,
            solve_us: u64::try_from(e.solve_time.as_micros()).unwrap_or(u64::MAX),
        }),
        offsets_n: sensing.offsets_n,
        failures: sensing.failures,
        superseded: sensing.superseded,
        stiffness: None,
    }
}

/// The stiffness mode of the tick, when the session has `[teleop.stiffness]` (the
/// mode is only ever on with it: off without the section is no news).
fn stiffness_msg(report: &TickReport) -> Option<StiffnessMsg> {
    let (mode, gain) = match report.stiffness? {
        StiffnessMode::Off => ("off", None),
        StiffnessMode::Requested => ("requested", None),
        StiffnessMode::On(gain) => ("on", Some(gain)),
    };
    Some(StiffnessMsg {
        mode: mode.into(),
        offsets_m: report.stiffness_offsets_m,
        q_d_m: gain.map(|g| g.q_d_m),
        alpha: gain.map(|g| g.alpha),
        loop_radius: gain.map(|g| g.loop_radius),
    })
}

fn tracker_msg(stamp: Stamp, tracker: &TrackerReading) -> TrackerMsg {
    TrackerMsg {
        stamp,
        server: tracker.server.to_string(),
        base: tracker_stream(&tracker.base),
        tip: tracker_stream(&tracker.tip),
    }
}

/// A stream's state; a stream the client was not configured for cannot occur (the
/// daemon asks only for the two it configured) and would read as never seen.
fn tracker_stream(stream: &StreamReading) -> TrackerStream {
    let state = match &stream.state {
        StreamState::Fresh {
            pose,
            device_time,
            age,
        } => TrackerStreamState::Fresh {
            pose: pose_msg(pose),
            device_time_ns: nanos(device_time.to_duration()),
            age_ns: nanos(*age),
        },
        StreamState::Stale { device_time, age } => TrackerStreamState::Stale {
            device_time_ns: nanos(device_time.to_duration()),
            age_ns: nanos(*age),
        },
        StreamState::Lost { why, down_for } => TrackerStreamState::Lost {
            why: why.clone(),
            down_for_ns: nanos(*down_for),
        },
        StreamState::NeverSeen | StreamState::NotConfigured => TrackerStreamState::NeverSeen,
    };
    TrackerStream {
        device: stream.device.to_string(),
        state,
    }
}

fn rods(rods: &Rods) -> Vec<Rod> {
    rods.points_m
        .iter()
        .zip(rods.strain)
        .map(|(points, strain)| Rod {
            points_m: points.iter().map(|p| [p.x, p.y, p.z]).collect(),
            strain,
        })
        .collect()
}

fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

fn pose_msg(pose: &Isometry3<f64>) -> PoseMsg {
    let t = pose.translation.vector;
    let q = pose.rotation.coords;
    PoseMsg {
        position_m: [t.x, t.y, t.z],
        orientation_xyzw: [q.x, q.y, q.z, q.w],
    }
}

fn link_state(link: LinkStatus) -> LinkState {
    match link {
        LinkStatus::Down => LinkState::Down,
        LinkStatus::Handshaking => LinkState::Handshaking,
        LinkStatus::Up => LinkState::Up,
    }
}

fn state_msg(stamp: Stamp, state: TeleopState, link: LinkStatus) -> StateMsg {
    let (state, fault) = match state {
        TeleopState::Disconnected => (StateKind::Disconnected, None),
        TeleopState::Handshaking => (StateKind::Handshaking, None),
        TeleopState::Starting => (StateKind::Starting, None),
        TeleopState::WayBack => (StateKind::WayBack, None),
        TeleopState::Idle => (StateKind::Idle, None),
        TeleopState::Engaged => (StateKind::Engaged, None),
        TeleopState::Fault(reason) => (StateKind::Fault, Some(fault(reason))),
    };
    let link = link_state(link);
    StateMsg {
        stamp,
        state,
        fault,
        link,
    }
}

fn fault(reason: FaultReason) -> Fault {
    match reason {
        FaultReason::LinkLost => Fault::LinkLost,
        FaultReason::TelemetryStale => Fault::TelemetryStale,
        FaultReason::TrackingError { actuator, error_m } => Fault::TrackingError {
            actuator: match actuator {
                Actuator::Leg(i) => ActuatorRef::Leg(i),
                Actuator::Cable(i) => ActuatorRef::Cable(i),
            },
            error_m,
        },
        FaultReason::FirmwareFault { flags } => Fault::FirmwareFault { flags },
        FaultReason::IkFailures { consecutive } => Fault::IkFailures { consecutive },
        FaultReason::NonFiniteSetpoint => Fault::NonFiniteSetpoint,
        FaultReason::ForceLimit { force_n, limit_n } => Fault::ForceLimit { force_n, limit_n },
        FaultReason::ForceUnsensed => Fault::ForceUnsensed,
    }
}

fn status(status: IkStatus) -> SolveStatus {
    match status {
        IkStatus::Converged => SolveStatus::Converged,
        IkStatus::NotConverged => SolveStatus::NotConverged,
        IkStatus::Failed => SolveStatus::Failed,
    }
}

fn solution(outcome: &IkOutcome) -> IkSolution {
    IkSolution {
        status: status(outcome.status),
        q_m: outcome.q_m,
        tau_n: outcome.tau_n,
        strain: outcome.max_strain,
        iterations: outcome.iterations,
        model_error_m: outcome.model_error.map(|e| e.position_m),
        model_error_rad: outcome.model_error.map(|e| e.angle_rad),
    }
}

fn rejection(r: Rejection) -> RecRejection {
    match r {
        Rejection::NotConverged(s) => RecRejection::NotConverged { status: status(s) },
        Rejection::NonFinite => RecRejection::NonFinite,
        Rejection::StrainLimit { tube, strain } => RecRejection::StrainLimit { tube, strain },
        Rejection::Unstable { compliance_m_per_n } => RecRejection::Unstable {
            compliance_m_per_n: compliance_m_per_n.is_finite().then_some(compliance_m_per_n),
        },
        Rejection::LegStroke { leg, q_m } => RecRejection::LegStroke { leg, q_m },
        Rejection::CableStroke { cable, position_m } => {
            RecRejection::CableStroke { cable, position_m }
        }
        Rejection::LegStep { leg, step_m } => RecRejection::LegStep { leg, step_m },
        Rejection::CableStep { cable, step_m } => RecRejection::CableStep { cable, step_m },
        Rejection::LegLead { leg, lead_m } => RecRejection::LegLead { leg, lead_m },
        Rejection::CableLead { cable, lead_m } => RecRejection::CableLead { cable, lead_m },
        Rejection::JawOutside { jaw, limit } => RecRejection::JawOutside {
            jaw,
            limit: jaw_limit(limit),
        },
        Rejection::DeadlineMissed => RecRejection::DeadlineMissed,
    }
}

fn stiffness_refusal(why: StiffnessRefusal) -> StiffnessRefusalKind {
    match why {
        StiffnessRefusal::NoModel => StiffnessRefusalKind::NoModel,
        StiffnessRefusal::NotConfigured => StiffnessRefusalKind::NotConfigured,
        StiffnessRefusal::InverseFailed => StiffnessRefusalKind::InverseFailed,
        StiffnessRefusal::Singular => StiffnessRefusalKind::Singular,
        StiffnessRefusal::Unstable { radius, alpha } => {
            StiffnessRefusalKind::Unstable { radius, alpha }
        }
    }
}

fn jaw_limit(limit: JawLimit) -> JawLimitKind {
    match limit {
        JawLimit::Range => JawLimitKind::Range,
        JawLimit::Gap => JawLimitKind::Gap,
    }
}

fn record_event(rec: &Recorder, stamp: Stamp, event: &Event) {
    let gate = |decision| {
        rec.record(&GateMsg { stamp, decision });
    };
    let faults = |action, reason: &FaultReason| {
        rec.record(&FaultMsg {
            stamp,
            action,
            fault: fault(*reason),
        });
    };
    match event {
        Event::StateChanged { .. } => {}
        Event::FaultLatched(r) => faults(FaultAction::Latched, r),
        Event::FaultCleared(r) => faults(FaultAction::Cleared, r),
        Event::ClearRefused(r) => faults(FaultAction::ClearRefused, r),
        Event::TargetClamped => gate(GateDecision::TargetClamped),
        Event::StepAccepted {
            fraction,
            slid_axes,
            solves,
        } => gate(GateDecision::StepAccepted {
            fraction: *fraction,
            slid_axes: *slid_axes,
            solves: *solves,
        }),
        Event::StepRejected(r) => gate(GateDecision::StepRejected {
            reason: rejection(*r),
        }),
        Event::JawLimited { jaw, limit } => gate(GateDecision::JawLimited {
            jaw: *jaw,
            limit: jaw_limit(*limit),
        }),
        Event::BoardFaultsAcknowledged { flags } => faults(
            FaultAction::BoardAcknowledged,
            &FaultReason::FirmwareFault { flags: *flags },
        ),
        Event::Seeded => gate(GateDecision::Seeded),
        Event::StartRefused(r) => gate(GateDecision::StartRefused {
            reason: rejection(*r),
        }),
        Event::WayBackStarted {
            from_legs_m,
            to_legs_m,
        } => gate(GateDecision::WayBack {
            from_legs_m: *from_legs_m,
            to_legs_m: *to_legs_m,
        }),
        Event::JawRejected(r) => gate(GateDecision::JawRejected {
            reason: rejection(*r),
        }),
        Event::StiffnessOn { alpha, loop_radius } => gate(GateDecision::StiffnessOn {
            alpha: *alpha,
            loop_radius: *loop_radius,
        }),
        Event::StiffnessRefused(why) => gate(GateDecision::StiffnessRefused {
            refusal: stiffness_refusal(*why),
        }),
        Event::StiffnessOff(why) => gate(GateDecision::StiffnessOff {
            cause: match why {
                StiffnessOff::Operator => StiffnessOffKind::Operator,
                StiffnessOff::Fault => StiffnessOffKind::Fault,
            },
        }),
        Event::StiffnessStep {
            largest_offset_m,
            clamped,
        } => gate(GateDecision::StiffnessStep {
            largest_offset_m: *largest_offset_m,
            clamped: *clamped,
        }),
    }
}

fn command_msg(stamp: Stamp, report: &TickReport) -> CommandMsg {
    let c = &report.command;
    let motion = match c.motion {
        Motion::Velocity(t) => MotionCommand::Velocity {
            linear_m_s: [t.linear.x, t.linear.y, t.linear.z],
            angular_rad_s: [t.angular.x, t.angular.y, t.angular.z],
        },
        Motion::DevicePose(pose) => MotionCommand::DevicePose {
            pose: pose_msg(&pose),
        },
        Motion::Toward {
            pose,
            linear_m_s,
            angular_rad_s,
        } => MotionCommand::Toward {
            pose: pose_msg(&pose),
            speed_m_s: linear_m_s,
            speed_rad_s: angular_rad_s,
        },
    };
    CommandMsg {
        stamp,
        enabled: c.enabled,
        motion,
        jaws: c.jaws.map(|j| match j {
            JawCommand::Hold => JawCommandMsg::Hold,
            JawCommand::Rate(r) => JawCommandMsg::RateRadS(r),
            JawCommand::Angle(a) => JawCommandMsg::AngleRad(a),
        }),
        clear_fault: c.clear_fault,
        go_home: c.go_home,
        zero_forces: c.zero_forces,
        toggle_stiffness: c.toggle_stiffness,
    }
}

fn input_event(raw: &RawInput) -> Option<InputEvent> {
    Some(match raw {
        RawInput::Gamepad(GamepadEvent::Connected) => InputEvent::GamepadConnected,
        RawInput::Gamepad(GamepadEvent::Disconnected) => InputEvent::GamepadDisconnected,
        RawInput::Gamepad(GamepadEvent::Axis { axis, value }) => InputEvent::GamepadAxis {
            axis: format!("{axis:?}"),
            value: *value,
        },
        RawInput::Gamepad(GamepadEvent::Button { button, pressed }) => InputEvent::GamepadButton {
            button: format!("{button:?}"),
            pressed: *pressed,
        },
        RawInput::Spnav(SpnavEvent::Motion {
            translation,
            rotation,
            period_ms,
        }) => InputEvent::SpaceMouseMotion {
            translation: *translation,
            rotation: *rotation,
            period_ms: *period_ms,
        },
        RawInput::Spnav(SpnavEvent::Button { button, pressed }) => InputEvent::SpaceMouseButton {
            button_number: *button,
            pressed: *pressed,
        },
        RawInput::Line(line) => {
            let sample = pcr_teleop::input::pose_stream::PoseSample::parse(line).ok()?;
            InputEvent::PoseSample {
                t_s: sample.t_s,
                pose: pose_msg(&sample.pose()),
                clutch: sample.clutch,
                buttons: sample.buttons,
            }
        }
        RawInput::Script(step) => InputEvent::ScriptStep {
            at_s: step.at_s,
            deadman: step.deadman,
            linear_m_s: [
                step.twist.linear.x,
                step.twist.linear.y,
                step.twist.linear.z,
            ],
            angular_rad_s: [
                step.twist.angular.x,
                step.twist.angular.y,
                step.twist.angular.z,
            ],
            jaw_rad: step.jaw_rad,
            clear_fault: step.clear_fault,
            go_home: step.go_home,
            zero_forces: step.zero_forces,
            toggle_stiffness: step.toggle_stiffness,
            tip_wrench_n: step.tip_wrench_n,
        },
        RawInput::Lost => InputEvent::SourceLost,
        RawInput::Rejected(r) => InputEvent::Rejected {
            reason: r.reason.clone(),
            excerpt: r.excerpt.clone(),
        },
    })
}
