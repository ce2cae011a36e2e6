//! The tip wrench from the legs' load cells, estimated live on a thread of its own (seed
//! Sec. 5.1: actuation-based sensing `F_qtau`, leg positions and forces known, tip pose
//! and wrench unknown; its 95 % bound by eq. 5.2).
//!
//! The tick feeds [`ForceSensing::observe`] every telemetry sample; the filtered
//! readings (pcr-teleop's [`LoadCellReadings`]) go to the sensing thread through a
//! one-slot mailbox whose newest sample replaces an unsolved one, so a slow solve never
//! queues work and never delays the tick. The thread solves `F_qtau` warm from its last
//! solution (through the inverse from there, `pcr_model::ThroughInverse`, when the legs
//! moved too far for the direct solve; never cold), takes
//! the bound at that pose, and leaves the newest [`ForceEstimate`] where the tick reads
//! it without waiting. **Deadline**: an estimate whose telemetry is older than
//! `[teleop.sensing] estimate_max_age_ms` is not given to the core; the core then has no
//! sensed force, and moving without one latches `ForceUnsensed` (a late estimate stops
//! motion, it is never used in place of a fresh one).
//!
//! With `source = "daq"` the forces come from a DAQ bridge on a loopback socket instead
//! of the telemetry (`DaqStream`): the newest forces no older than the estimate's age
//! go with each telemetry sample's leg positions.
//!
//! The zero (pcr-teleop's [`ZeroRequests`](pcr_teleop::sensing::ZeroRequests): the first rest after start-up, and the
//! operator's command while idle) is solved on the same thread: the forward problem
//! `F_qw` at the measured legs with no tip load gives what the rods carry there, and
//! each cell's offset is its mean raw reading over the zero's window minus that.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::{Vector3, Vector6};
use pcr_analysis::sensing::{wrench_bound, InputRanges, Sensing};
use pcr_model::params::RobotParams;
use pcr_model::scenario::benchmark_options;
use pcr_model::{Formulation, MatrixWorkspace, Robot, RobotState, Solver, ThroughInverse};
use pcr_teleop::ik::LEGS;
use pcr_teleop::sensing::{
    zero_offsets, DaqSample, LoadCellReadings, LoadCellSource, SensedWrench, SensingSample,
    SensingSettings, ZeroDue,
};
use pcr_teleop::{OperatorCommand, Telemetry, TeleopState};

use crate::ik::{home_state, step_options, IkSetupError};
use crate::sources::read_lines;

/// One estimate of the tip wrench, with what it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceEstimate {
    /// The wrench and its bound, as the core takes it.
    pub wrench: SensedWrench,
    /// The filtered load-cell readings it was estimated from, N.
    pub readings_n: [f64; LEGS],
    /// Those readings with the zero's offsets taken off: the `tau` of `F_qtau`, N.
    pub tau_n: [f64; LEGS],
    /// The solve's Newton iterations.
    pub iterations: u32,
    /// The thread's time for the solve and the bound.
    pub solve_time: Duration,
}

/// What the sensing thread last did, for the tick, the status line and the record.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensingSnapshot {
    /// The newest estimate, of whatever age.
    pub estimate: Option<ForceEstimate>,
    /// The offsets of the zero in force, N (none before the first zero).
    pub offsets_n: Option<[f64; LEGS]>,
    /// Estimates and zeros whose solve did not converge (the estimate is then the last
    /// good one, aging towards the deadline).
    pub failures: u64,
    /// Samples replaced in the mailbox before the thread took them.
    pub superseded: u64,
}

/// The load cells, the zero's schedule and the sensing thread, as the tick drives them.
pub struct ForceSensing {
    readings: LoadCellReadings,
    /// The DAQ bridge's stream, with `source = "daq"` (else the forces are the
    /// telemetry's).
    daq: Option<DaqStream>,
    max_age: Duration,
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for ForceSensing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ForceSensing")
            .field("max_age", &self.max_age)
            .finish_non_exhaustive()
    }
}

/// The mailbox and the thread's results.
#[derive(Default)]
struct Shared {
    inbox: Mutex<Inbox>,
    wake: Condvar,
    outbox: Mutex<SensingSnapshot>,
}

#[derive(Default)]
struct Inbox {
    zero: Option<SensingSample>,
    estimate: Option<SensingSample>,
    stop: bool,
}

/// A lock that a panicking holder left poisoned is still the data (plain values).
fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl ForceSensing {
    /// Sensing for the robot `params` with `settings` at `tick_hz` (the telemetry rate),
    /// its thread started (and, with `source = "daq"`, the DAQ bridge's socket
    /// listening, its lines stamped on the daemon's clock from `origin`; call within the
    /// tokio runtime); `None` when `settings` has no source.
    pub fn start(
        params: RobotParams,
        settings: &SensingSettings,
        tick_hz: f64,
        origin: Instant,
    ) -> Result<Option<Self>, IkSetupError> {
        if !settings.enabled() {
            return Ok(None);
        }
        let daq = match (settings.source, settings.daq_listen) {
            (LoadCellSource::Daq, Some(addr)) => Some(DaqStream::listen(addr, origin)?),
            _ => None,
        };
        let readings = LoadCellReadings::new(settings, tick_hz).ok_or_else(|| {
            IkSetupError::Sensing(format!(
                "no Butterworth filter of order {} at {} Hz for {tick_hz} Hz",
                settings.filter_order, settings.filter_cutoff_hz
            ))
        })?;
        let estimator = ForceEstimator::new(params, settings)?;
        let shared = Arc::new(Shared::default());
        let thread_shared = Arc::clone(&shared);
        let handle = std::thread::Builder::new()
            .name("pcrd-sensing".into())
            .spawn(move || estimator.run(&thread_shared))?;
        Ok(Some(Self {
            readings,
            daq,
            max_age: Duration::from_millis(settings.estimate_max_age_ms),
            shared,
            handle: Some(handle),
        }))
    }

    /// Feeds one telemetry sample, seen in the core's `state` of the previous tick:
    /// its filtered readings become the thread's next estimate, and a zero whose window
    /// closes with it the thread's next zero.
    pub fn observe(&mut self, telemetry: &Telemetry, state: TeleopState) {
        let mut telemetry = *telemetry;
        if let Some(daq) = &self.daq {
            telemetry.leg_forces_n = daq.forces(telemetry.received_at, self.max_age);
        }
        let update = self.readings.observe(&telemetry, state);
        let mut inbox = lock(&self.shared.inbox);
        if let Some(zero) = update.zero {
            inbox.zero = Some(zero);
        }
        if let Some(sample) = update.estimate {
            if inbox.estimate.replace(sample).is_some() {
                lock(&self.shared.outbox).superseded += 1;
            }
        }
        drop(inbox);
        self.shared.wake.notify_one();
    }

    /// What the thread has done by `now`, and the sensed wrench for the core from it:
    /// the newest estimate, when its telemetry is no older than the deadline. One read
    /// of the thread's outbox, so the record holds the estimate the core acted on.
    pub fn read(&self, now: Duration) -> (SensingSnapshot, Option<SensedWrench>) {
        let snapshot = *lock(&self.shared.outbox);
        let sensed = snapshot
            .estimate
            .map(|e| e.wrench)
            .filter(|wrench| now.saturating_sub(wrench.measured_at) <= self.max_age);
        (snapshot, sensed)
    }

    /// After the tick: opens a zero's window when one is due (the first rest after
    /// start-up, the operator's command while idle). The operator's is refused while
    /// the robot is loaded: `relieving` a force-limit fault, or a sensed force (`sensed`,
    /// this tick's) beyond the length of its bound.
    pub fn after_tick(
        &mut self,
        command: &OperatorCommand,
        state: TeleopState,
        relieving: bool,
        sensed: Option<&SensedWrench>,
    ) {
        let loaded = relieving || sensed.is_some_and(|s| s.magnitude_n() > s.force_bound_n.norm());
        match self.readings.after_tick(command, state, loaded) {
            ZeroDue::Automatic | ZeroDue::Pressed => {
                tracing::info!("zeroing the load cells here: the robot must rest unloaded");
            }
            ZeroDue::RefusedLoaded => tracing::warn!(
                force_n = sensed.map(SensedWrench::magnitude_n),
                "zero refused: the robot is loaded (a zero would hide the load from the \
                 force limit); unload it and press again"
            ),
            ZeroDue::No => {}
        }
    }

    /// Whether a zero's window is open (a new request then has its answer coming).
    pub fn zeroing(&self) -> bool {
        self.readings.zeroing()
    }

    /// What the thread last did.
    pub fn snapshot(&self) -> SensingSnapshot {
        *lock(&self.shared.outbox)
    }

    /// DAQ lines refused so far (0 without a DAQ source).
    pub fn daq_rejected(&self) -> u64 {
        self.daq.as_ref().map_or(0, DaqStream::rejected)
    }
}

/// The newest leg forces of the DAQ bridge, stamped with the daemon's clock.
#[derive(Debug, Default)]
struct DaqLatest {
    forces: Option<(Duration, [f64; LEGS])>,
    /// The bridge's time of the last accepted line (per connection).
    last_t_s: Option<f64>,
    rejected: u64,
}

/// A DAQ bridge's leg forces (`[teleop.sensing] source = "daq"`): a loopback TCP
/// socket, one client at a time, JSON lines ([`DaqSample`]) bounded by the pose
/// stream's framer; a refused line is counted and dropped, the stream goes on.
struct DaqStream {
    latest: Arc<Mutex<DaqLatest>>,
    task: tokio::task::JoinHandle<()>,
}

impl DaqStream {
    /// Listens on `addr` (bound now: a port it cannot have is a start-up error).
    fn listen(addr: std::net::SocketAddr, origin: Instant) -> Result<Self, IkSetupError> {
        let cannot = |e: std::io::Error| IkSetupError::Sensing(format!("daq_listen {addr}: {e}"));
        let listener = std::net::TcpListener::bind(addr).map_err(cannot)?;
        listener.set_nonblocking(true).map_err(cannot)?;
        let listener = tokio::net::TcpListener::from_std(listener).map_err(cannot)?;
        let latest = Arc::new(Mutex::new(DaqLatest::default()));
        let task = tokio::spawn(daq_task(listener, Arc::clone(&latest), origin));
        Ok(Self { latest, task })
    }

    /// The newest forces if they arrived no more than `max_age` before `at`.
    fn forces(&self, at: Duration, max_age: Duration) -> Option<[f64; LEGS]> {
        let (received, forces) = lock(&self.latest).forces?;
        (at.saturating_sub(received) <= max_age).then_some(forces)
    }

    fn rejected(&self) -> u64 {
        lock(&self.latest).rejected
    }
}

impl Drop for DaqStream {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn daq_task(
    listener: tokio::net::TcpListener,
    latest: Arc<Mutex<DaqLatest>>,
    origin: Instant,
) {
    loop {
        let (stream, peer) = match listener.accept().await {
            Ok(accepted) => accepted,
            Err(e) => {
                tracing::warn!(%e, "DAQ stream: accept failed");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        tracing::info!(%peer, "DAQ stream connected");
        let mut warned = false;
        let read = read_lines(stream, |line| {
            let mut latest = lock(&latest);
            let parsed = line.map_err(|e| e.to_string()).and_then(|text| {
                DaqSample::parse(text, latest.last_t_s).map_err(|e| e.to_string())
            });
            match parsed {
                Ok(sample) => {
                    latest.last_t_s = Some(sample.t_s);
                    latest.forces = Some((origin.elapsed(), sample.forces_n));
                }
                Err(why) => {
                    latest.rejected += 1;
                    if !std::mem::replace(&mut warned, true) {
                        tracing::warn!(
                            %peer,
                            %why,
                            "DAQ stream: line refused (counted; the stream goes on)"
                        );
                    }
                }
            }
        })
        .await;
        if let Err(e) = read {
            tracing::warn!(%peer, %e, "DAQ stream: read failed");
        }
        tracing::warn!(%peer, "DAQ stream lost: the forces are stale from now");
        let mut latest = lock(&latest);
        latest.forces = None;
        latest.last_t_s = None;
    }
}

impl Drop for ForceSensing {
    fn drop(&mut self) {
        lock(&self.shared.inbox).stop = true;
        self.shared.wake.notify_one();
        if let Some(handle) = self.handle.take() {
            if handle.join().is_err() {
                tracing::error!("the sensing thread panicked");
            }
        }
    }
}

/// The sensing thread's solvers and state: the zero (`F_qw` at the measured legs, no
/// load) and the estimate (`F_qtau` warm from the last solution, the bound at its pose).
/// Public for the benchmark of the sensing step (`cargo bench -p pcrd --bench sensing`).
pub struct ForceEstimator {
    sensing: Solver,
    forward: Solver,
    /// Where a warm solve fails (the legs moved millimetres since the last solution, a
    /// load came on): the same problem solved through inverse solves, still warm.
    through: ThroughInverse,
    matrices: MatrixWorkspace,
    /// The last solution (of the zero's `F_qw` or an estimate's `F_qtau`): the warm
    /// start of the next estimate.
    state: RobotState,
    /// The state being solved (kept so that an estimate allocates no state).
    trial: RobotState,
    offsets_n: Option<[f64; LEGS]>,
    inputs: InputRanges,
}

impl ForceEstimator {
    /// Solvers for the robot `params`, the bound's inputs from `settings`, warm-started
    /// at home (every leg at q = 0, no load; the first zero solves from there).
    pub fn new(params: RobotParams, settings: &SensingSettings) -> Result<Self, IkSetupError> {
        let robot = Robot::new(params)?;
        if robot.leg_count() != LEGS {
            return Err(IkSetupError::LegCount(robot.leg_count()));
        }
        let state = home_state(&robot)?;
        // The warm solves continue coarsely, as a teleoperation step does: where that
        // fails, the solve through the inverse is faster than a fine continuation
        // (on the gripper, legs 1 mm off: 4-6 ms against 25-200 ms).
        Ok(Self {
            sensing: Solver::new(robot.clone(), Formulation::SensingQTau, step_options()),
            forward: Solver::new(robot.clone(), Formulation::ForwardQW, step_options()),
            through: ThroughInverse::new(robot.clone(), benchmark_options()),
            matrices: MatrixWorkspace::new(robot),
            trial: state.clone(),
            state,
            offsets_n: None,
            inputs: InputRanges {
                tau_n: settings.tau_range_n,
                q_m: settings.q_range_mm * 1e-3,
                ..InputRanges::default()
            },
        })
    }

    fn run(mut self, shared: &Shared) {
        loop {
            let (zero, estimate) = {
                let mut inbox = lock(&shared.inbox);
                while !inbox.stop && inbox.zero.is_none() && inbox.estimate.is_none() {
                    inbox = shared
                        .wake
                        .wait(inbox)
                        .unwrap_or_else(|poisoned| poisoned.into_inner());
                }
                if inbox.stop {
                    return;
                }
                (inbox.zero.take(), inbox.estimate.take())
            };
            if let Some(sample) = zero {
                let offsets = self.zero(&sample);
                let mut out = lock(&shared.outbox);
                match offsets {
                    Some(offsets) => out.offsets_n = Some(offsets),
                    None => out.failures += 1,
                }
            }
            if let Some(sample) = estimate.filter(|_| self.offsets_n.is_some()) {
                let estimate = self.estimate(&sample);
                let mut out = lock(&shared.outbox);
                match estimate {
                    Some(estimate) => out.estimate = Some(estimate),
                    None => out.failures += 1,
                }
            }
        }
    }

    /// Takes a zero at `sample` and returns its offsets: the forward solve of its legs
    /// with no load, warm from the last solution, through the inverse from there when
    /// that fails (never cold); `None` (the zero in force kept) when neither converges.
    pub fn zero(&mut self, sample: &SensingSample) -> Option<[f64; LEGS]> {
        let mut trial = self.state.clone();
        for (leg, q) in trial.legs.iter_mut().zip(&sample.legs_m) {
            leg.q_m = *q;
        }
        trial.wrench = Vector6::zeros();
        let solved = self.forward_at(trial, &sample.legs_m);
        let Some(solved) = solved else {
            tracing::warn!("zeroing the load cells failed: no equilibrium at the measured legs");
            return None;
        };
        let model_tau_n = std::array::from_fn(|i| solved.legs[i].tau_n);
        let offsets = zero_offsets(&sample.readings_n, &model_tau_n);
        tracing::info!(?offsets, "load cells zeroed (offsets in N)");
        self.state = solved;
        self.offsets_n = Some(offsets);
        Some(offsets)
    }

    /// `trial` (legs at `legs_m`, no load) solved forward warm from the last solution, and
    /// through the inverse from there when that does not converge.
    fn forward_at(&mut self, mut trial: RobotState, legs_m: &[f64; LEGS]) -> Option<RobotState> {
        self.forward.set_anchor(&self.state);
        if let Ok(stats) = self.forward.solve(&mut trial) {
            if stats.residual_norm <= 1.0 {
                return Some(trial);
            }
        }
        let mut state = self.state.clone();
        state.wrench = Vector6::zeros();
        let stats = self.through.solve_forward(&mut state, legs_m).ok()?;
        tracing::debug!(?stats, "zero solved through the inverse");
        Some(state)
    }

    /// `F_qtau` at `sample` warm from the last solution (through the inverse from there
    /// when the direct solve fails), with its bound there; `None`
    /// before the first zero or when the solve does not converge (the warm start is
    /// then kept).
    pub fn estimate(&mut self, sample: &SensingSample) -> Option<ForceEstimate> {
        let offsets = self.offsets_n?;
        let started = Instant::now();
        let tau_n: [f64; LEGS] = std::array::from_fn(|i| sample.readings_n[i] - offsets[i]);
        let trial = &mut self.trial;
        trial.clone_from(&self.state);
        for ((leg, q), tau) in trial.legs.iter_mut().zip(&sample.legs_m).zip(&tau_n) {
            leg.q_m = *q;
            leg.tau_n = *tau;
        }
        self.sensing.set_anchor(&self.state);
        let iterations = match self.sensing.solve(trial) {
            Ok(stats) if stats.residual_norm <= 1.0 => stats.iterations,
            _ => {
                trial.clone_from(&self.state);
                let stats = self
                    .through
                    .solve_sensing(trial, &sample.legs_m, &tau_n)
                    .ok()?;
                tracing::debug!(?stats, "force estimate solved through the inverse");
                stats.inverse_iterations + stats.polish_iterations
            }
        };
        let matrices = self.matrices.compute(trial)?;
        let bound = wrench_bound(Sensing::ActuationQTau, &matrices, &self.inputs);
        // An unbounded estimate (a singular W) is no estimate: the IK would take its
        // worse case as no load at all.
        if !(bound.range.iter().all(|r| r.is_finite())
            && trial.wrench.iter().all(|w| w.is_finite()))
        {
            return None;
        }
        let w = trial.wrench;
        std::mem::swap(&mut self.state, trial);
        Some(ForceEstimate {
            wrench: SensedWrench {
                measured_at: sample.measured_at,
                force_n: Vector3::new(w[0], w[1], w[2]),
                moment_nm: Vector3::new(w[3], w[4], w[5]),
                force_bound_n: Vector3::new(bound.range[0], bound.range[1], bound.range[2]),
                moment_bound_nm: Vector3::new(bound.range[3], bound.range[4], bound.range[5]),
                tau_n,
            },
            readings_n: sample.readings_n,
            tau_n,
            iterations: u32::try_from(iterations).unwrap_or(u32::MAX),
            solve_time: started.elapsed(),
        })
    }
}
