//! The tip wrench from the legs' load cells, estimated live on a thread of its own (seed
//! Sec. 5.1: actuation-based sensing `F_qtau`, leg positions and forces known, tip pose
//! and wrench unknown; its 95 % bound by eq. 5.2).
//!
//! The tick feeds [`ForceSensing::observe`] every telemetry sample; the filtered
//! readings (pcr-teleop's [`LoadCellReadings`]) go to the sensing thread through a
//! one-slot mailbox whose newest sample replaces an unsolved one, so a slow solve never
//! queues work and never delays the tick. The thread solves `F_qtau` warm from its last
//! solution (the same formulation every time: no warm start across formulations), takes
//! the bound at that pose, and leaves the newest [`ForceEstimate`] where the tick reads
//! it without waiting. **Deadline**: an estimate whose telemetry is older than
//! `[teleop.sensing] estimate_max_age_ms` is not given to the core; the core then has no
//! sensed force, and moving without one latches `ForceUnsensed` (a late estimate stops
//! motion, it is never used in place of a fresh one).
//!
//! The zero (pcr-teleop's [`ZeroRequests`]: the first rest after start-up, and the
//! operator's command while idle) is solved on the same thread: the forward problem
//! `F_qw` at the measured legs with no tip load gives what the rods carry there, and
//! each cell's offset is its filtered reading minus that.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Vector3, Vector6};
use pcr_analysis::sensing::{wrench_bound, InputRanges, Sensing};
use pcr_model::params::RobotParams;
use pcr_model::scenario::benchmark_options;
use pcr_model::{Formulation, MatrixWorkspace, Robot, RobotState, Solver};
use pcr_teleop::ik::LEGS;
use pcr_teleop::sensing::{
    zero_offsets, LoadCellReadings, SensedWrench, SensingSample, SensingSettings,
};
use pcr_teleop::{OperatorCommand, Telemetry, TeleopState};

use crate::ik::IkSetupError;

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
    /// its thread started; `None` when `settings` has no source.
    pub fn start(
        params: RobotParams,
        settings: &SensingSettings,
        tick_hz: f64,
    ) -> Result<Option<Self>, IkSetupError> {
        if !settings.enabled() {
            return Ok(None);
        }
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
            max_age: Duration::from_millis(settings.estimate_max_age_ms),
            shared,
            handle: Some(handle),
        }))
    }

    /// Feeds one telemetry sample, seen in the core's `state` of the previous tick:
    /// its filtered readings become the thread's next estimate, and a zero whose window
    /// closes with it the thread's next zero.
    pub fn observe(&mut self, telemetry: &Telemetry, state: TeleopState) {
        let update = self.readings.observe(telemetry, state);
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

    /// The sensed wrench for the core at `now`: the newest estimate, when its telemetry
    /// is no older than the deadline.
    pub fn sensed(&self, now: Duration) -> Option<SensedWrench> {
        let estimate = lock(&self.shared.outbox).estimate?;
        (now.saturating_sub(estimate.wrench.measured_at) <= self.max_age).then_some(estimate.wrench)
    }

    /// After the tick: opens a zero's window when one is due (the first rest after
    /// start-up, the operator's command while idle).
    pub fn after_tick(&mut self, command: &OperatorCommand, state: TeleopState) {
        let was_zeroing = self.readings.zeroing();
        self.readings.after_tick(command, state);
        if self.readings.zeroing() && !was_zeroing {
            tracing::info!("zeroing the load cells here: the robot must rest unloaded");
        }
    }

    /// What the thread last did.
    pub fn snapshot(&self) -> SensingSnapshot {
        *lock(&self.shared.outbox)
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
    matrices: MatrixWorkspace,
    /// The last solution (of the zero's `F_qw` or an estimate's `F_qtau`): the warm
    /// start of the next estimate.
    state: RobotState,
    offsets_n: Option<[f64; LEGS]>,
    inputs: InputRanges,
}

impl ForceEstimator {
    /// Solvers for the robot `params`, the bound's inputs from `settings`, warm-started
    /// at straight legs (the first zero solves from there).
    pub fn new(params: RobotParams, settings: &SensingSettings) -> Result<Self, IkSetupError> {
        let robot = Robot::new(params)?;
        if robot.leg_count() != LEGS {
            return Err(IkSetupError::LegCount(robot.leg_count()));
        }
        let z = robot.params().nominal_length_m;
        let state = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), &[0.0; LEGS]);
        Ok(Self {
            sensing: Solver::new(robot.clone(), Formulation::SensingQTau, benchmark_options()),
            forward: Solver::new(robot.clone(), Formulation::ForwardQW, benchmark_options()),
            matrices: MatrixWorkspace::new(robot),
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
    /// with no load, warm from the last solution, cold when that fails; `None` (the
    /// zero in force kept) when neither converges.
    pub fn zero(&mut self, sample: &SensingSample) -> Option<[f64; LEGS]> {
        let mut trial = self.state.clone();
        for (leg, q) in trial.legs.iter_mut().zip(&sample.legs_m) {
            leg.q_m = *q;
        }
        trial.wrench = Vector6::zeros();
        self.forward.set_anchor(&self.state);
        let solved = match self.forward.solve(&mut trial) {
            Ok(_) => Some(trial),
            Err(_) => self.forward.solve_cold(&trial).ok().map(|(state, _)| state),
        };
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

    /// `F_qtau` at `sample` warm from the last solution, with its bound there; `None`
    /// before the first zero or when the solve does not converge (the warm start is
    /// then kept).
    pub fn estimate(&mut self, sample: &SensingSample) -> Option<ForceEstimate> {
        let offsets = self.offsets_n?;
        let started = Instant::now();
        let tau_n: [f64; LEGS] = std::array::from_fn(|i| sample.readings_n[i] - offsets[i]);
        let mut trial = self.state.clone();
        for ((leg, q), tau) in trial.legs.iter_mut().zip(&sample.legs_m).zip(&tau_n) {
            leg.q_m = *q;
            leg.tau_n = *tau;
        }
        self.sensing.set_anchor(&self.state);
        let stats = self.sensing.solve(&mut trial).ok()?;
        let matrices = self.matrices.compute(&trial)?;
        let bound = wrench_bound(Sensing::ActuationQTau, &matrices, &self.inputs);
        let w = trial.wrench;
        self.state = trial;
        Some(ForceEstimate {
            wrench: SensedWrench {
                measured_at: sample.measured_at,
                force_n: Vector3::new(w[0], w[1], w[2]),
                moment_nm: Vector3::new(w[3], w[4], w[5]),
                force_bound_n: Vector3::new(bound.range[0], bound.range[1], bound.range[2]),
                moment_bound_nm: Vector3::new(bound.range[3], bound.range[4], bound.range[5]),
            },
            readings_n: sample.readings_n,
            tau_n,
            iterations: u32::try_from(stats.iterations).unwrap_or(u32::MAX),
            solve_time: started.elapsed(),
        })
    }
}
