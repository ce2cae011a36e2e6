//! The tick: every period, input → core plan → IK thread (within the deadline) → core
//! complete → link, status and observers. It never waits on disk, network or logging:
//! the link, the status line and the observers sit behind bounded queues that drop
//! and count.

use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use pcr_teleop::search::{Job, SeedJob, SeedReach};
use pcr_teleop::sensing::SensedWrench;
use pcr_teleop::teleop::{Event, StiffnessMode};
use pcr_teleop::{
    BoardCommand, OperatorCommand, Telemetry, Teleop, TeleopState, TickInput, TickOutput,
};
use tokio::sync::watch;

use crate::ik::{IkThread, Rods, TimedResult};
use crate::link::{Link, LinkSnapshot};
use crate::sensing::{ForceSensing, SensingSnapshot};
use crate::sources::RawInput;
use crate::sources::Source;
use crate::status::StatusLine;
use crate::tracker::{Tracker, TrackerReading};
use crate::zero_signal::{ZeroSignal, ZERO_SIGNAL};
use pcr_board::WrenchHandle;

/// Fraction of the tick period the IK thread has to answer a step.
pub const IK_DEADLINE_FRACTION: f64 = 0.6;

/// How long the tick waits for the forward solve that seeds the commanded state (a cold
/// solve can outlast a step's deadline on a loaded machine). The board is braked
/// meanwhile and sends its idle telemetry, so a longer tick costs nothing; a seed that
/// takes longer still is tried again. The design of the stiffness mode's gain (an
/// inverse solve, the matrices and the loop's eigenvalues, once when the mode is switched
/// on) waits as long: the board holds its setpoints meanwhile.
pub const SEED_DEADLINE: Duration = Duration::from_millis(500);

/// How long a scripted or replayed session waits for the board to come up (link up,
/// start-up state seeded) before it gives up ([`StopReason::NeverStarted`]): a Mega's
/// bootloader, five handshake timeouts and their back-off fit well within it.
pub const START_DEADLINE: Duration = Duration::from_secs(30);

/// One tick's facts, handed to observers (recorder, tests, measurements).
#[derive(Debug, Clone)]
pub struct TickReport {
    /// Tick counter from 0.
    pub tick: u64,
    /// Daemon time at the tick's start.
    pub now: Duration,
    /// The operator command the core acted on.
    pub command: OperatorCommand,
    /// The link as the tick saw it.
    pub link: LinkSnapshot,
    /// The core's output.
    pub output: TickOutput,
    /// The IK thread's answer and its compute time, when there was a job in time.
    pub ik: Option<TimedResult>,
    /// The commanded jaw angles after this tick, rad.
    pub jaw_rad: [f64; 2],
    /// The rods of the accepted solution after this tick (the home pose's until the
    /// first step is accepted).
    pub rods: Rods,
    /// Raw input events drained this tick.
    pub inputs: Vec<crate::sources::RawInput>,
    /// The input source's counters after this tick.
    pub input_stats: crate::sources::InputStats,
    /// Tick start relative to its scheduled time.
    pub lateness: Duration,
    /// Tick start to setpoints handed to the link writer.
    pub compute: Duration,
    /// The optical tracker's streams, read after the setpoints went out (a measurement,
    /// no input of the tick), when a tracker is configured.
    pub tracker: Option<TrackerReading>,
    /// An experiment's playlist this tick, when the input is one.
    pub experiment: Option<pcr_teleop::input::playlist::PlaylistTick>,
    /// The force sensing as this tick read it (the estimate it acted on, when in use),
    /// when `[teleop.sensing]` has a source.
    pub sensing: Option<SensingSnapshot>,
    /// The sensed wrench the core acted on this tick (none when stale or absent).
    pub sensed: Option<SensedWrench>,
    /// The stiffness mode after this tick, with `[teleop.stiffness]`.
    pub stiffness: Option<StiffnessMode>,
    /// Each leg setpoint's offset from the stiffness gain's `q_d` after this tick, m,
    /// while the mode is on.
    pub stiffness_offsets_m: Option<[f64; pcr_teleop::ik::LEGS]>,
}

/// Something that sees every tick; must not block (queue and drop instead).
pub trait TickObserver {
    /// Called once per tick after the setpoints went to the link.
    fn observe(&mut self, report: &TickReport);
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The scripted session reached its end.
    ScriptFinished,
    /// SIGINT or SIGTERM.
    Signal,
    /// A scripted or replayed session whose board was not up within [`START_DEADLINE`].
    NeverStarted,
    /// The port turned out to be something that can never be a board (a directory, a
    /// plain file, `/dev/null`): the link stopped retrying ([`LinkSnapshot::fatal`]).
    PortUnusable,
}

/// The pieces the tick drives.
pub struct TickLoop {
    /// The teleop core.
    pub core: Teleop,
    /// The IK thread.
    pub ik: IkThread,
    /// The link.
    pub link: Link,
    /// The active input source.
    pub source: Source,
    /// Tick period.
    pub period: Duration,
    /// The daemon's clock origin.
    pub origin: Instant,
    /// The latest status for the terminal.
    pub status: watch::Sender<StatusLine>,
    /// The rods of the accepted solution.
    pub rods: Rods,
    /// The buffer the IK thread samples the next accepted solution's rods into.
    pub spare_rods: Rods,
    /// The recorder's file failure, shown on the status line (none when not recording).
    pub recording: Option<pcr_record::FailureProbe>,
    /// The optical tracker, when `[tracker]` is enabled.
    pub tracker: Option<Tracker>,
    /// The load cells and the tip wrench's estimate, when `[teleop.sensing]` has a
    /// source.
    pub sensing: Option<ForceSensing>,
    /// The in-process emulator's hand on the robot, when it has load cells: a script
    /// step's `tip_wrench_n` is hung through it.
    pub tip_load: Option<WrenchHandle>,
    /// Zero requests from outside the session (`pcr zero-forces`), when SIGUSR1 is
    /// handled.
    pub zero_signal: Option<ZeroSignal>,
}

impl std::fmt::Debug for TickLoop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TickLoop")
            .field("period", &self.period)
            .finish_non_exhaustive()
    }
}

impl TickLoop {
    /// Runs ticks until the script ends or `shutdown` resolves; then holds once more
    /// (setpoints unchanged) and returns.
    pub async fn run(
        &mut self,
        observers: &mut [&mut dyn TickObserver],
        shutdown: impl std::future::Future<Output = ()>,
    ) -> StopReason {
        let mut interval = tokio::time::interval(self.period);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        tokio::pin!(shutdown);
        let mut tick = 0u64;
        let mut script_started = false;
        loop {
            let scheduled = tokio::select! {
                instant = interval.tick() => instant.into_std(),
                () = &mut shutdown => return StopReason::Signal,
            };
            let started = Instant::now();
            let now = started.duration_since(self.origin);
            // A script or replay starts once the board is up, so that its timeline is
            // the session's.
            script_started |= self.core.state() == TeleopState::Idle;
            if script_started {
                self.source.start(now);
            }
            self.source.drain(now);
            self.hang_scripted_loads();
            let link = self.link.snapshot();
            let port_unusable = link.fatal.is_some();
            let (sensing, sensed) = self.sense(now, link.telemetry.as_ref()).unzip();
            let sensed = sensed.flatten();
            let mut command = if self.source.is_timed() && !script_started {
                OperatorCommand::stop()
            } else {
                self.source.command(now)
            };
            command.zero_forces |= self.zero_requested();
            let plan = self.core.plan(
                now,
                &TickInput {
                    command,
                    link: link.status,
                    link_session: link.counters.handshakes,
                    telemetry: link.telemetry,
                    sensed,
                },
            );
            let deadline = match plan.job {
                Some(Job::Seed(SeedJob {
                    reach: SeedReach::Anywhere,
                    ..
                }))
                | Some(Job::Stiffness(_)) => SEED_DEADLINE,
                _ => self.period.mul_f64(IK_DEADLINE_FRACTION),
            };
            let answer = match plan.job {
                Some(job) => {
                    let rods = std::mem::take(&mut self.spare_rods);
                    self.ik.run(job, rods, deadline).await
                }
                None => None,
            };
            let ik = answer.as_ref().map(|a| a.timed);
            let output = self.core.complete(plan.pending, ik.map(|t| t.result));
            self.source.observe_core(output.state, output.target);
            if let Some(sensing) = self.sensing.as_mut() {
                sensing.after_tick(
                    &command,
                    output.state,
                    self.core.relieving(),
                    sensed.as_ref(),
                );
                self.source.feed_back(now, sensed.map(|s| s.force_n));
            }
            if let Some(answer) = answer {
                self.adopt_rods(answer.rods, &output);
            }
            if output.acknowledge_board_faults {
                self.link.acknowledge_faults();
            }
            match output.board {
                Some(BoardCommand::Drive(setpoints)) => self.link.send_setpoints(setpoints),
                Some(BoardCommand::Brake) => self.link.brake(),
                None => {}
            }
            let compute = started.elapsed();
            log_events(&output.events);
            let report = TickReport {
                tick,
                now,
                command,
                inputs: std::mem::take(&mut self.source.last_events),
                input_stats: self.source.stats(),
                link,
                output,
                ik,
                jaw_rad: self.core.jaw_angles(),
                rods: std::mem::take(&mut self.rods),
                lateness: started.saturating_duration_since(scheduled),
                compute,
                tracker: self.tracker.as_mut().map(Tracker::read),
                experiment: self.source.experiment_tick(),
                sensing,
                sensed,
                stiffness: self.core.stiffness_mode(),
                stiffness_offsets_m: self.core.stiffness_offsets_m(),
            };
            let mut status = StatusLine::of(&report);
            status.recording_failed = self.recording.as_ref().and_then(|r| r.failure());
            self.status.send_replace(status);
            for observer in observers.iter_mut() {
                observer.observe(&report);
            }
            self.rods = report.rods;
            tick += 1;
            if script_started && self.source.is_finished(now) {
                return StopReason::ScriptFinished;
            }
            if self.source.is_timed() && !script_started && now > START_DEADLINE {
                return StopReason::NeverStarted;
            }
            if port_unusable {
                return StopReason::PortUnusable;
            }
        }
    }

    /// Whether `pcr zero-forces` asked for a zero since the last tick; a request this
    /// session cannot act on is logged and dropped.
    fn zero_requested(&self) -> bool {
        if !self.zero_signal.as_ref().is_some_and(ZeroSignal::take) {
            return false;
        }
        match (&self.sensing, self.core.state()) {
            (None, _) => {
                tracing::warn!("{ZERO_SIGNAL}: no load cells in this session, nothing to zero");
                false
            }
            (Some(sensing), TeleopState::Idle) if sensing.zeroing() => {
                tracing::info!("{ZERO_SIGNAL}: a zero is being taken now: it answers this request");
                false
            }
            (Some(_), TeleopState::Idle) => {
                tracing::info!("{ZERO_SIGNAL}: zero of the load cells requested");
                true
            }
            (Some(_), state) => {
                tracing::warn!(
                    ?state,
                    "{ZERO_SIGNAL}: zero refused: the robot must rest idle (release the \
                     deadman, clear any fault) and be asked again"
                );
                false
            }
        }
    }

    /// Hangs the tip wrench of a script step that took effect this tick on the emulated
    /// robot; without an emulator with load cells the step's load is logged and ignored.
    fn hang_scripted_loads(&self) {
        let loads = self
            .source
            .last_events
            .iter()
            .filter_map(|event| match event {
                RawInput::Script(step) => step.tip_wrench_n,
                _ => None,
            });
        for wrench in loads {
            match &self.tip_load {
                Some(hand) => {
                    tracing::info!(?wrench, "hanging a tip wrench on the emulated robot");
                    hand.hang(nalgebra::Vector6::from(wrench));
                }
                None => tracing::warn!(
                    ?wrench,
                    "a script step's tip_wrench_n needs --emulate with [teleop.sensing] \
                     source = \"board\": ignored"
                ),
            }
        }
    }

    /// Feeds this tick's telemetry to the load cells; what the sensing thread has done and
    /// the sensed wrench for the core (none without sensing; no wrench when the newest
    /// estimate is past its age).
    fn sense(
        &mut self,
        now: Duration,
        telemetry: Option<&Telemetry>,
    ) -> Option<(SensingSnapshot, Option<SensedWrench>)> {
        let sensing = self.sensing.as_mut()?;
        if let Some(telemetry) = telemetry {
            sensing.observe(telemetry, self.core.state());
        }
        Some(sensing.read(now))
    }

    /// The accepted target now.
    pub fn target(&self) -> Isometry3<f64> {
        self.core.target()
    }

    /// Takes the IK thread's rods when the core adopted the step or seed they belong
    /// to (the core gates again, so a solution the thread accepted may still be
    /// refused); the buffer left over becomes the spare.
    fn adopt_rods(&mut self, rods: Rods, output: &TickOutput) {
        let commanded = output.events.iter().any(|e| {
            matches!(
                e,
                Event::StepAccepted { .. } | Event::Seeded | Event::StiffnessStep { .. }
            )
        });
        self.spare_rods = if commanded {
            std::mem::replace(&mut self.rods, rods)
        } else {
            rods
        };
    }
}

fn log_events(events: &[Event]) {
    for event in events {
        match event {
            Event::StateChanged { from, to } => tracing::info!(%from, %to, "state"),
            Event::FaultLatched(reason) => tracing::warn!(%reason, "fault latched: braking"),
            Event::FaultCleared(reason) => tracing::info!(%reason, "fault cleared"),
            Event::ClearRefused(reason) => tracing::warn!(%reason, "fault clear refused"),
            Event::BoardFaultsAcknowledged { flags } => tracing::info!(
                faults = %pcr_teleop::text::board_faults(*flags),
                "acknowledging the board's faults"
            ),
            Event::Seeded => tracing::info!("holding the measured position"),
            Event::StartRefused(why) => {
                tracing::warn!(%why, "start refused: the board stays braked")
            }
            Event::WayBackStarted {
                from_legs_m,
                to_legs_m,
            } => {
                let farthest_mm = from_legs_m
                    .iter()
                    .zip(to_legs_m)
                    .map(|(from, to)| (to - from).abs() * 1e3)
                    .fold(0.0, f64::max);
                tracing::info!(
                    farthest_mm,
                    "way back: driving the legs slowly to the last accepted configuration"
                )
            }
            Event::StepRejected(rejection) => tracing::debug!(%rejection, "step rejected"),
            Event::StiffnessOn { alpha, loop_radius } => tracing::info!(
                alpha,
                loop_radius,
                "stiffness mode on: the legs follow the sensed forces while engaged"
            ),
            Event::StiffnessRefused(why) => {
                tracing::warn!(%why, "stiffness mode refused: it stays off")
            }
            Event::StiffnessOff(why) => tracing::info!(?why, "stiffness mode off"),
            _ => {}
        }
    }
}

/// Timing of the ticks, for the closing log line and measurements.
#[derive(Debug, Clone, Default)]
pub struct TickStats {
    period: Duration,
    last_start: Option<Duration>,
    jitter: Vec<Duration>,
    compute: Vec<Duration>,
    ik: Vec<Duration>,
}

/// Samples kept per series (an hour at 100 Hz, a few MB).
const MAX_SAMPLES: usize = 360_000;

/// Percentiles of one series.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Percentiles {
    /// Samples.
    pub count: usize,
    /// Median.
    pub p50: Duration,
    /// 99th percentile.
    pub p99: Duration,
    /// Largest.
    pub max: Duration,
}

fn percentiles(samples: &[Duration]) -> Percentiles {
    let mut sorted = samples.to_vec();
    sorted.sort_unstable();
    let at = |q: f64| {
        let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
        sorted.get(i).copied().unwrap_or_default()
    };
    Percentiles {
        count: sorted.len(),
        p50: at(0.5),
        p99: at(0.99),
        max: sorted.last().copied().unwrap_or_default(),
    }
}

impl TickStats {
    /// Statistics of ticks meant to come every `period`.
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            ..Self::default()
        }
    }

    /// `|tick start − previous tick start − period|`.
    pub fn jitter(&self) -> Percentiles {
        percentiles(&self.jitter)
    }

    /// Tick start to setpoints handed to the link writer.
    pub fn compute(&self) -> Percentiles {
        percentiles(&self.compute)
    }

    /// The IK thread's search time, on ticks with a job.
    pub fn ik(&self) -> Percentiles {
        percentiles(&self.ik)
    }
}

impl TickObserver for TickStats {
    fn observe(&mut self, report: &TickReport) {
        if self.compute.len() >= MAX_SAMPLES {
            return;
        }
        if let Some(last) = self.last_start {
            let gap = report.now.saturating_sub(last);
            self.jitter.push(gap.abs_diff(self.period));
        }
        self.last_start = Some(report.now);
        self.compute.push(report.compute);
        if let Some(ik) = report.ik {
            self.ik.push(ik.solve_time);
        }
    }
}
