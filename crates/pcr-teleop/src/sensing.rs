//! Force sensing from the legs' load cells (seed Sec. 5.1), the parts without a model:
//! the `[teleop.sensing]` settings, the low-pass filter on the readings, the zero, and
//! the sensed wrench the core checks against the force limit.
//!
//! The estimate itself, the actuation-based `F_qtau` of seed eq. 3.x (leg positions and
//! forces known, tip pose and wrench unknown) and its 95 % bound (eq. 5.2), needs the
//! Cosserat model: the daemon solves it on a thread of its own from the
//! [`SensingSample`]s this module makes, and hands the core a [`SensedWrench`] each tick.
//!
//! * **Filter.** Each leg's reading goes through a Butterworth low-pass of the configured
//!   order and cut-off ([`LowPass`], biquad sections from the `biquad` crate), sampled at
//!   the telemetry rate (one sample a tick). The first reading sets the filter's steady
//!   state, so a zero taken at once is not a start-up transient.
//! * **Zero** (as in the seed, Sec. 5.1.3: readings in a reference configuration taken
//!   as zero). A load cell reads the rod's axial force plus an offset of its own; in an
//!   unloaded reference configuration the rods carry what the model says they carry
//!   there at zero tip load, so `offset = reading - tau_model(q, w = 0)`, and afterwards
//!   `tau = reading - offset` ([`zero_offsets`]). The daemon zeroes at the first rest
//!   after start-up (the robot must be unloaded then, docs/force-sensing.md) and on the
//!   operator's zero command while idle ([`ZeroRequests`]).
//! * **Force limit.** A sensed force above `force_limit_n` latches a fault; after its
//!   clear, while the force is still over the limit, the operator may only move with the
//!   force, never against it (see [`crate::teleop`]).

use std::time::Duration;

use biquad::{Biquad, Coefficients, DirectForm2Transposed, ToHertz, Type};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::board::Telemetry;
use crate::ik::LEGS;
use crate::input::OperatorCommand;
use crate::settings_error::{check_count, check_range, SettingsError};
use crate::teleop::TeleopState;

/// Highest force limit a configuration may set, N: colon perforation starts near 7 N
/// (traction in submucosal dissection averages about 2.5 N, 5 N at most).
pub const FORCE_LIMIT_MAX_N: f64 = 7.0;

/// Highest filter order: eight poles already delay a 2 Hz filter by about half a second.
pub const FILTER_ORDER_MAX: u32 = 8;

/// Oldest estimate a configuration may accept, ms: an estimate is what the force limit
/// acts on, so it must be no older than a fault may take to latch.
pub const ESTIMATE_AGE_MAX_MS: u64 = 500;

/// Where the leg forces come from (`[teleop.sensing] source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LoadCellSource {
    /// No load cells: no estimate, no force limit (the gripper PCR of seed Sec. 3.8).
    #[default]
    None,
    /// The board's telemetry carries one load-cell force per leg (seed Sec. 5.1).
    Board,
    /// A DAQ bridge streams the leg forces over a loopback TCP socket (`daq_listen`), as
    /// the seed's separate USB DAQ did: JSON lines, [`DaqSample`].
    Daq,
}

/// The `[teleop.sensing]` section.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensingSettings {
    /// Where the leg forces come from. Default `none`.
    #[serde(default)]
    pub source: LoadCellSource,
    /// The loopback address the daemon listens on for a DAQ bridge (`source = "daq"`
    /// only; one client at a time).
    #[serde(default)]
    pub daq_listen: Option<std::net::SocketAddr>,
    /// A sensed tip force above this latches a fault, N. Default 5 (the most traction of
    /// submucosal dissection); at most [`FORCE_LIMIT_MAX_N`].
    #[serde(default = "default_force_limit_n")]
    pub force_limit_n: f64,
    /// Order of the Butterworth low-pass on each leg's reading. Default 2.
    #[serde(default = "default_filter_order")]
    pub filter_order: u32,
    /// Its cut-off, Hz; below half the tick rate (the readings come once a tick).
    /// Default 2.
    #[serde(default = "default_filter_cutoff_hz")]
    pub filter_cutoff_hz: f64,
    /// The load cells' 95 % accuracy, N: an input of the bound (seed Sec. 5.1: 0.1 N).
    #[serde(default = "default_tau_range_n")]
    pub tau_range_n: f64,
    /// The actuators' 95 % position accuracy, mm: the other input of the bound (seed Sec.
    /// 5.1: 0.5 mm, the L12's repeatability).
    #[serde(default = "default_q_range_mm")]
    pub q_range_mm: f64,
    /// An estimate of telemetry older than this is not used, ms: the core then has no
    /// sensed force, and moving without one latches a fault. Default 120 (three ticks
    /// at 25 Hz).
    #[serde(default = "default_estimate_max_age_ms")]
    pub estimate_max_age_ms: u64,
    /// A zero is the mean of the raw readings (and the measured legs) over this long at
    /// rest, s: the cells' noise averaged out of every later estimate. Default 1.
    #[serde(default = "default_zero_average_s")]
    pub zero_average_s: f64,
}

fn default_force_limit_n() -> f64 {
    5.0
}
fn default_filter_order() -> u32 {
    2
}
fn default_filter_cutoff_hz() -> f64 {
    2.0
}
fn default_tau_range_n() -> f64 {
    0.1
}
fn default_q_range_mm() -> f64 {
    0.5
}
fn default_estimate_max_age_ms() -> u64 {
    120
}
fn default_zero_average_s() -> f64 {
    1.0
}

impl Default for SensingSettings {
    fn default() -> Self {
        Self {
            source: LoadCellSource::default(),
            daq_listen: None,
            force_limit_n: default_force_limit_n(),
            filter_order: default_filter_order(),
            filter_cutoff_hz: default_filter_cutoff_hz(),
            tau_range_n: default_tau_range_n(),
            q_range_mm: default_q_range_mm(),
            estimate_max_age_ms: default_estimate_max_age_ms(),
            zero_average_s: default_zero_average_s(),
        }
    }
}

impl SensingSettings {
    /// Checks every value at the tick rate `tick_hz` (the filter's sample rate). Checked
    /// with `source = "none"` too, so switching the source on cannot bring in a limit
    /// that was never checked.
    pub fn validate(&self, tick_hz: f64) -> Result<(), SettingsError> {
        match (self.source, self.daq_listen) {
            (LoadCellSource::Daq, None) => {
                // Named at the key that is written (a missing one has no line).
                return Err(SettingsError::new(
                    "source",
                    "\"daq\" needs `daq_listen`, the loopback address to listen \
                              on, e.g. \"127.0.0.1:7010\""
                        .into(),
                ));
            }
            (LoadCellSource::Daq, Some(addr)) if !addr.ip().is_loopback() => {
                return Err(SettingsError::new(
                    "daq_listen",
                    format!("{addr} is not a loopback address"),
                ))
            }
            (LoadCellSource::None | LoadCellSource::Board, Some(addr)) => {
                return Err(SettingsError::new(
                    "daq_listen",
                    format!("{addr} is given but `source` is not \"daq\""),
                ))
            }
            _ => {}
        }
        check_range(
            "force_limit_n",
            self.force_limit_n,
            0.1,
            FORCE_LIMIT_MAX_N,
            &format!("a force in [0.1, {FORCE_LIMIT_MAX_N}] N"),
        )?;
        check_count(
            "filter_order",
            u64::from(self.filter_order),
            1,
            u64::from(FILTER_ORDER_MAX),
            &format!("an order in 1..={FILTER_ORDER_MAX}"),
        )?;
        check_range(
            "filter_cutoff_hz",
            self.filter_cutoff_hz,
            0.01,
            0.45 * tick_hz,
            &format!(
                "a cut-off in [0.01, {}] Hz (below half the tick rate)",
                0.45 * tick_hz
            ),
        )?;
        check_range(
            "tau_range_n",
            self.tau_range_n,
            1e-6,
            10.0,
            "a load-cell accuracy in (0, 10] N",
        )?;
        check_range(
            "q_range_mm",
            self.q_range_mm,
            1e-6,
            5.0,
            "a position accuracy in (0, 5] mm",
        )?;
        let period_ms = (1000.0 / tick_hz).ceil() as u64;
        check_count(
            "estimate_max_age_ms",
            self.estimate_max_age_ms,
            period_ms,
            ESTIMATE_AGE_MAX_MS,
            &format!("an age in {period_ms}..={ESTIMATE_AGE_MAX_MS} ms (a tick to the fault latch bound)"),
        )?;
        let delay_s = LowPass::dc_delay_s(self.filter_order, self.filter_cutoff_hz);
        let latest_s = delay_s + self.estimate_max_age_ms as f64 * 1e-3;
        if latest_s > crate::settings::FAULT_LATCH_MAX_S {
            return Err(SettingsError::new(
                "filter_cutoff_hz",
                format!(
                    "{} Hz: a filter of order {} delays the force by {:.0} ms, which with \
                     estimate_max_age_ms ({}) is more than the 500 ms a fault may take to \
                     latch: raise the cut-off or lower the order",
                    self.filter_cutoff_hz,
                    self.filter_order,
                    delay_s * 1e3,
                    self.estimate_max_age_ms
                ),
            ));
        }
        check_range(
            "zero_average_s",
            self.zero_average_s,
            0.1,
            10.0,
            "a time in [0.1, 10] s",
        )
    }

    /// Whether the load cells are read at all.
    pub fn enabled(&self) -> bool {
        self.source != LoadCellSource::None
    }
}

/// A Butterworth low-pass: cascaded biquad sections (and one first-order section for an
/// odd order), each the bilinear transform of the analogue prototype's pole pair with
/// the cut-off pre-warped, so the cascade is the digital Butterworth filter.
#[derive(Debug, Clone)]
pub struct LowPass {
    /// Each section with its coefficients (the section keeps its own private copy).
    sections: Vec<(Coefficients<f64>, DirectForm2Transposed<f64>)>,
    started: bool,
}

impl LowPass {
    /// A filter of `order` (>= 1) with its -3 dB point at `cutoff_hz`, sampled at
    /// `sample_hz`; `None` for an order of 0 or a cut-off not below the Nyquist rate.
    pub fn butterworth(order: u32, cutoff_hz: f64, sample_hz: f64) -> Option<Self> {
        if order == 0 || !(cutoff_hz > 0.0 && cutoff_hz < sample_hz / 2.0) {
            return None;
        }
        let n = f64::from(order);
        let mut sections = Vec::new();
        for k in 0..order / 2 {
            // The k-th pole pair of the analogue prototype lies at angle
            // theta = pi (n - 1 - 2k) / (2n) from the negative real axis (for an odd
            // order the real pole is the first-order section below); its quality
            // factor is 1 / (2 cos theta).
            let theta = std::f64::consts::PI * (n - 1.0 - 2.0 * f64::from(k)) / (2.0 * n);
            let q = 1.0 / (2.0 * theta.cos());
            let coefficients =
                Coefficients::<f64>::from_params(Type::LowPass, sample_hz.hz(), cutoff_hz.hz(), q)
                    .ok()?;
            sections.push((
                coefficients,
                DirectForm2Transposed::<f64>::new(coefficients),
            ));
        }
        if order % 2 == 1 {
            // The real pole, by the same bilinear transform: H(s) = 1 / (1 + s).
            let k = (std::f64::consts::PI * cutoff_hz / sample_hz).tan();
            let coefficients = Coefficients {
                a1: (k - 1.0) / (k + 1.0),
                a2: 0.0,
                b0: k / (k + 1.0),
                b1: k / (k + 1.0),
                b2: 0.0,
            };
            sections.push((
                coefficients,
                DirectForm2Transposed::<f64>::new(coefficients),
            ));
        }
        Some(Self {
            sections,
            started: false,
        })
    }

    /// The group delay at DC of a Butterworth low-pass of `order` and `cutoff_hz`, s:
    /// how late a slowly rising force shows, `sum_k sin((2k - 1) pi / 2n) / (2 pi f_c)`
    /// over the analogue prototype's poles (the bilinear transform keeps it at low
    /// frequencies). 0.11 s for the default order 2 at 2 Hz.
    pub fn dc_delay_s(order: u32, cutoff_hz: f64) -> f64 {
        let n = f64::from(order);
        let sum: f64 = (1..=order)
            .map(|k| (std::f64::consts::PI * (2.0 * f64::from(k) - 1.0) / (2.0 * n)).sin())
            .sum();
        sum / (2.0 * std::f64::consts::PI * cutoff_hz)
    }

    /// Each section's coefficients `[b0, b1, b2, a1, a2]` in cascade order (a section's
    /// output is `y = b0 x + b1 x' + b2 x'' - a1 y' - a2 y''`, primes one and two samples
    /// back): the filter for a loop analysis that has to include its lag (passive
    /// stiffness control, `pcr_analysis::stiffness::SampledFilter`).
    pub fn sections(&self) -> Vec<[f64; 5]> {
        self.sections
            .iter()
            .map(|(c, _)| [c.b0, c.b1, c.b2, c.a1, c.a2])
            .collect()
    }

    /// Filters one sample. The first sets every section's steady state at its value
    /// (each has unit gain at DC), as if it had always read it.
    pub fn run(&mut self, x: f64) -> f64 {
        if !self.started {
            self.started = true;
            for (c, section) in &mut self.sections {
                section.s2 = (c.b2 - c.a2) * x;
                section.s1 = (c.b1 - c.a1) * x + section.s2;
            }
        }
        self.sections.iter_mut().fold(x, |y, (_, s)| s.run(y))
    }
}

/// The legs' load cells as the daemon reads them: each reading filtered for the
/// estimate, and averaged raw over a window at rest for a zero.
#[derive(Debug, Clone)]
pub struct LoadCellReadings {
    filters: Vec<LowPass>,
    requests: ZeroRequests,
    /// Raw readings per zero.
    window: u32,
    collecting: Option<ZeroWindow>,
}

/// The sums of a zero's window so far.
#[derive(Debug, Clone, Copy)]
struct ZeroWindow {
    readings_n: [f64; LEGS],
    legs_m: [f64; LEGS],
    samples: u32,
    /// The first rest's zero (given up, it is due again at the next rest), not an
    /// operator's (given up, it takes a new press).
    automatic: bool,
}

/// What one telemetry sample gave.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CellUpdate {
    /// The filtered readings with their legs: the estimate's next input.
    pub estimate: Option<SensingSample>,
    /// A zero's window just closed: its mean readings and legs.
    pub zero: Option<SensingSample>,
}

impl LoadCellReadings {
    /// The filter of `settings` on each leg, sampled at `tick_hz`, and its zero window;
    /// `None` when the settings' filter does not exist at that rate (validated settings
    /// always do).
    pub fn new(settings: &SensingSettings, tick_hz: f64) -> Option<Self> {
        let filter =
            LowPass::butterworth(settings.filter_order, settings.filter_cutoff_hz, tick_hz)?;
        Some(Self {
            filters: vec![filter; LEGS],
            requests: ZeroRequests::default(),
            window: ((settings.zero_average_s * tick_hz).round() as u32).max(1),
            collecting: None,
        })
    }

    /// Feeds one telemetry sample with the core's state: its filtered readings, and a
    /// zero when one's window closes with it. A sample without a finite force for
    /// every leg is skipped (the filter and the window unchanged). A window open when
    /// the robot leaves `Idle` is given up, and the zero is due at the next rest.
    pub fn observe(&mut self, telemetry: &Telemetry, state: TeleopState) -> CellUpdate {
        let Some(forces) = telemetry
            .leg_forces_n
            .filter(|f| f.iter().all(|v| v.is_finite()))
        else {
            return CellUpdate::default();
        };
        let mut filtered = [0.0; LEGS];
        for ((out, filter), force) in filtered.iter_mut().zip(&mut self.filters).zip(forces) {
            *out = filter.run(force);
        }
        CellUpdate {
            estimate: Some(SensingSample {
                measured_at: telemetry.received_at,
                legs_m: telemetry.legs_m,
                readings_n: filtered,
            }),
            zero: self.collect(telemetry, &forces, state),
        }
    }

    /// After the tick: opens a zero's window when one is due (the first rest after
    /// start-up, the operator's zero command while idle), unless the robot is `loaded`
    /// (the daemon's judgement: a sensed force beyond its bound, or a force-limit fault
    /// being relieved), which refuses an operator's zero: taking a load as the zero
    /// would hide it from the force limit. What it did, for the log.
    pub fn after_tick(
        &mut self,
        command: &OperatorCommand,
        state: TeleopState,
        loaded: bool,
    ) -> ZeroDue {
        let due = self.requests.due(command, state);
        match due {
            ZeroDue::Automatic | ZeroDue::Pressed if self.collecting.is_some() => ZeroDue::No,
            ZeroDue::Pressed if loaded => ZeroDue::RefusedLoaded,
            ZeroDue::Automatic | ZeroDue::Pressed => {
                self.collecting = Some(ZeroWindow {
                    readings_n: [0.0; LEGS],
                    legs_m: [0.0; LEGS],
                    samples: 0,
                    automatic: due == ZeroDue::Automatic,
                });
                due
            }
            other => other,
        }
    }

    /// Whether a zero's window is open.
    pub fn zeroing(&self) -> bool {
        self.collecting.is_some()
    }

    fn collect(
        &mut self,
        telemetry: &Telemetry,
        forces: &[f64; LEGS],
        state: TeleopState,
    ) -> Option<SensingSample> {
        let window = self.collecting.as_mut()?;
        if state != TeleopState::Idle {
            if window.automatic {
                self.requests.missed();
            }
            self.collecting = None;
            return None;
        }
        for (sum, force) in window.readings_n.iter_mut().zip(forces) {
            *sum += force;
        }
        for (sum, q) in window.legs_m.iter_mut().zip(&telemetry.legs_m) {
            *sum += q;
        }
        window.samples += 1;
        if window.samples < self.window {
            return None;
        }
        let n = f64::from(window.samples);
        let zero = SensingSample {
            measured_at: telemetry.received_at,
            legs_m: window.legs_m.map(|q| q / n),
            readings_n: window.readings_n.map(|f| f / n),
        };
        self.collecting = None;
        Some(zero)
    }
}

/// One set of leg readings with the leg positions they were read at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensingSample {
    /// When the telemetry arrived (daemon time; a zero's: its window's last).
    pub measured_at: Duration,
    /// Measured leg positions, m from home.
    pub legs_m: [f64; LEGS],
    /// Load-cell readings, N (offsets not yet taken off): filtered for an estimate, the
    /// window's mean for a zero.
    pub readings_n: [f64; LEGS],
}

/// The load cells' offsets from readings in an unloaded reference configuration where
/// the model says the rods carry `model_tau_n`: `reading - tau_model`.
pub fn zero_offsets(readings_n: &[f64; LEGS], model_tau_n: &[f64; LEGS]) -> [f64; LEGS] {
    std::array::from_fn(|i| readings_n[i] - model_tau_n[i])
}

/// When to take a zero: at the first rest after start-up, and on each press of the
/// operator's zero command (`zero_forces`) while the robot rests or holds (`Idle`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ZeroRequests {
    zeroed_once: bool,
    was_held: bool,
}

/// Whether a zero is due this tick, and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ZeroDue {
    /// No zero this tick.
    No,
    /// The first rest after start-up (the robot must stand unloaded then).
    Automatic,
    /// The operator pressed the zero command while the robot was idle.
    Pressed,
    /// The operator pressed it with the robot loaded: refused.
    RefusedLoaded,
}

impl ZeroRequests {
    /// Whether to zero this tick, given the operator's command and the core's state
    /// after the tick. A press while not idle is ignored (a zero under motion would
    /// offset every later estimate).
    pub fn due(&mut self, command: &OperatorCommand, state: TeleopState) -> ZeroDue {
        let pressed = command.zero_forces && !self.was_held;
        self.was_held = command.zero_forces;
        if state != TeleopState::Idle {
            return ZeroDue::No;
        }
        let due = match (self.zeroed_once, pressed) {
            (false, _) => ZeroDue::Automatic,
            (true, true) => ZeroDue::Pressed,
            (true, false) => ZeroDue::No,
        };
        self.zeroed_once = true;
        due
    }

    /// The first rest's zero could not be taken (the robot moved during its window):
    /// the next rest takes it.
    pub fn missed(&mut self) {
        self.zeroed_once = false;
    }
}

/// Largest leg force a DAQ line may carry, N: an L12 pushes about 80 N at most; more is
/// a broken bridge, not a load.
pub const DAQ_MAX_FORCE_N: f64 = 1000.0;

/// One line of a DAQ bridge (`source = "daq"`, docs/force-sensing.md):
/// `{"t_s": 12.5, "forces_n": [f0, f1, f2, f3, f4, f5]}`, the bridge's own time (each
/// line later than the last) and each leg's force in newtons, a rod in compression
/// positive.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaqSample {
    /// The bridge's time of the reading, s.
    pub t_s: f64,
    /// The leg forces, N.
    pub forces_n: [f64; LEGS],
}

/// Why a DAQ line was refused (counted and dropped; the stream goes on).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DaqError {
    /// Not JSON of the expected shape.
    #[error("not a DAQ sample: {0}")]
    Json(String),
    /// A time or force that is not a finite number, or a force beyond
    /// [`DAQ_MAX_FORCE_N`].
    #[error("a value is not a finite number within {DAQ_MAX_FORCE_N} N")]
    OutOfRange,
    /// Not later than the previous line.
    #[error("t_s {t_s} is not after the previous line's {last_s}")]
    OutOfOrder {
        /// This line's time, s.
        t_s: f64,
        /// The previous line's, s.
        last_s: f64,
    },
}

impl DaqSample {
    /// Parses one line, checking every value; `last_s` is the previous accepted line's
    /// time.
    pub fn parse(line: &str, last_s: Option<f64>) -> Result<Self, DaqError> {
        let sample: DaqSample =
            serde_json::from_str(line).map_err(|e| DaqError::Json(e.to_string()))?;
        let finite = sample.t_s.is_finite()
            && sample
                .forces_n
                .iter()
                .all(|f| f.is_finite() && f.abs() <= DAQ_MAX_FORCE_N);
        if !finite {
            return Err(DaqError::OutOfRange);
        }
        match last_s {
            Some(last_s) if sample.t_s <= last_s => Err(DaqError::OutOfOrder {
                t_s: sample.t_s,
                last_s,
            }),
            _ => Ok(sample),
        }
    }
}

/// The tip wrench the daemon sensed, as the core takes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensedWrench {
    /// When the telemetry it was estimated from arrived (daemon time).
    pub measured_at: Duration,
    /// The force on the end effector, N (base frame; what the environment applies).
    pub force_n: Vector3<f64>,
    /// The moment on the end effector about its centroid, N m (base frame).
    pub moment_nm: Vector3<f64>,
    /// The 95 % bound of each force component (seed eq. 5.2 at this pose), N.
    pub force_bound_n: Vector3<f64>,
    /// The 95 % bound of each moment component, N m.
    pub moment_bound_nm: Vector3<f64>,
    /// The filtered leg forces it was estimated from, the zero's offsets taken off, N
    /// (the `tau` of `F_qtau`): what the stiffness mode's loop reads.
    pub tau_n: [f64; LEGS],
}

impl SensedWrench {
    /// Every value a finite number (an estimate that is not is none).
    pub fn is_finite(&self) -> bool {
        [
            self.force_n,
            self.moment_nm,
            self.force_bound_n,
            self.moment_bound_nm,
        ]
        .iter()
        .all(|v| v.iter().all(|c| c.is_finite()))
            && self.tau_n.iter().all(|t| t.is_finite())
    }

    /// The force's magnitude, N (what the force limit is checked against).
    pub fn magnitude_n(&self) -> f64 {
        self.force_n.norm()
    }

    /// The wrench `[F; M]` the solver assumes: the force and the moment each grown
    /// along its own direction by the length of its bound (a load within the bound that
    /// loads the rods more than the estimate), so the strain the gate checks is the
    /// larger of what the tubes may carry. A force or moment shorter than its bound has
    /// no direction to trust (its sign is noise): it is doubled instead, which meets the
    /// grown one at the bound's length and goes to zero with it. The assumed wrench is
    /// then continuous in the estimate; grown by the bound, a moment of noise around zero
    /// would flip the assumed one by twice its bound from tick to tick (on the gripper's
    /// soft twist, 9 rad/(N m), some 0.4 rad), and the IK's warm solves with it. A
    /// non-finite estimate gives no load at all.
    pub fn worst_case(&self) -> [f64; 6] {
        let grown = |v: Vector3<f64>, bound: Vector3<f64>| {
            let (length, reach) = (v.norm(), bound.norm());
            match length >= reach && length > 0.0 {
                true => v * (1.0 + reach / length),
                false => v * 2.0,
            }
        };
        let force = grown(self.force_n, self.force_bound_n);
        let moment = grown(self.moment_nm, self.moment_bound_nm);
        let wrench = [force.x, force.y, force.z, moment.x, moment.y, moment.z];
        match wrench.iter().all(|v| v.is_finite()) {
            true => wrench,
            false => [0.0; 6],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The filter's gain at `f_hz`, measured on a steady sine.
    fn gain(filter: &mut LowPass, f_hz: f64, fs_hz: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * f_hz / fs_hz;
        let mut peak: f64 = 0.0;
        for k in 0..20_000 {
            let y = filter.run((w * f64::from(k)).sin());
            if k > 15_000 {
                peak = peak.max(y.abs());
            }
        }
        peak
    }

    #[test]
    fn butterworth_filters_have_their_cutoff_and_roll_off() {
        let fs = 25.0;
        for order in 1..=FILTER_ORDER_MAX {
            let mut f = LowPass::butterworth(order, 2.0, fs).unwrap();
            // The first sample is the start state; feed 0 so the sine starts clean.
            f.run(0.0);
            let at_cutoff = gain(&mut f, 2.0, fs);
            assert!(
                (at_cutoff - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.01,
                "order {order}: {at_cutoff}"
            );
            let mut f = LowPass::butterworth(order, 2.0, fs).unwrap();
            f.run(0.0);
            let passband = gain(&mut f, 0.2, fs);
            assert!((passband - 1.0).abs() < 0.01, "order {order}: {passband}");
            let mut f = LowPass::butterworth(order, 2.0, fs).unwrap();
            f.run(0.0);
            // An octave above the cut-off an analogue Butterworth is down by
            // 1/sqrt(1 + 4^n); the bilinear transform only steepens it.
            let octave = gain(&mut f, 4.0, fs);
            let analogue = 1.0 / (1.0 + 4f64.powi(order as i32)).sqrt();
            assert!(
                octave <= analogue + 0.01,
                "order {order}: {octave} > {analogue}"
            );
        }
    }

    #[test]
    fn the_first_reading_is_the_steady_state_and_a_step_settles_without_bias() {
        for order in 1..=FILTER_ORDER_MAX {
            let mut f = LowPass::butterworth(order, 2.0, 25.0).unwrap();
            for _ in 0..10 {
                assert!((f.run(3.0) - 3.0).abs() < 1e-12, "order {order}");
            }
            let settled = (0..400).map(|_| f.run(5.0)).last().unwrap();
            assert!((settled - 5.0).abs() < 1e-9, "order {order}: {settled}");
        }
    }

    #[test]
    fn the_sections_are_the_filter_the_samples_go_through() {
        for order in 1..=FILTER_ORDER_MAX {
            let mut filter = LowPass::butterworth(order, 2.0, 25.0).unwrap();
            let sections = filter.sections();
            assert_eq!(sections.len(), order.div_ceil(2) as usize);
            // Each section's difference equation, from rest, against the filter's own
            // run from rest (its first sample 0 sets that steady state).
            let mut history = vec![[0.0_f64; 4]; sections.len()];
            filter.run(0.0);
            for k in 0..200 {
                let x = if k < 30 {
                    1.0
                } else {
                    (f64::from(k) * 0.3).sin()
                };
                let by_hand = sections.iter().zip(&mut history).fold(x, |x, (c, h)| {
                    let [b0, b1, b2, a1, a2] = *c;
                    let y = b0 * x + b1 * h[0] + b2 * h[1] - a1 * h[2] - a2 * h[3];
                    *h = [x, h[0], y, h[2]];
                    y
                });
                let run = filter.run(x);
                assert!((run - by_hand).abs() < 1e-12, "order {order}, sample {k}");
            }
        }
    }

    #[test]
    fn filters_that_cannot_exist_are_refused() {
        assert!(LowPass::butterworth(0, 2.0, 25.0).is_none());
        assert!(LowPass::butterworth(2, 12.5, 25.0).is_none());
        assert!(LowPass::butterworth(2, f64::NAN, 25.0).is_none());
        assert!(LowPass::butterworth(2, -1.0, 25.0).is_none());
    }

    fn telemetry(forces: Option<[f64; LEGS]>) -> Telemetry {
        Telemetry {
            received_at: Duration::from_millis(40),
            legs_m: [1e-3; LEGS],
            cables_m: [0.0; 4],
            fault_flags: 0,
            driving: false,
            leg_forces_n: forces,
        }
    }

    #[test]
    fn readings_are_filtered_per_leg_and_skipped_without_every_force() {
        let settings = SensingSettings {
            source: LoadCellSource::Board,
            ..SensingSettings::default()
        };
        let mut cells = LoadCellReadings::new(&settings, 25.0).unwrap();
        let idle = TeleopState::Idle;
        assert_eq!(cells.observe(&telemetry(None), idle), CellUpdate::default());
        let mut bad = [1.0; LEGS];
        bad[2] = f64::NAN;
        assert_eq!(
            cells.observe(&telemetry(Some(bad)), idle),
            CellUpdate::default()
        );
        let forces = [0.5, -0.5, 1.0, -1.0, 2.0, 0.0];
        let sample = cells
            .observe(&telemetry(Some(forces)), idle)
            .estimate
            .unwrap();
        for (reading, force) in sample.readings_n.iter().zip(forces) {
            assert!(
                (reading - force).abs() < 1e-12,
                "steady state from the first"
            );
        }
        assert_eq!(sample.legs_m, [1e-3; LEGS]);
        assert_eq!(sample.measured_at, Duration::from_millis(40));
        let next = cells
            .observe(&telemetry(Some([10.0; LEGS])), idle)
            .estimate
            .unwrap();
        assert!(next
            .readings_n
            .iter()
            .zip(forces)
            .all(|(r, f)| *r > f && *r < 10.0));
        let offsets = zero_offsets(&[1.0; LEGS], &[0.25; LEGS]);
        assert_eq!(offsets, [0.75; LEGS]);
    }

    #[test]
    fn a_zero_is_the_mean_of_its_window_at_rest_and_moving_gives_it_up() {
        let settings = SensingSettings {
            source: LoadCellSource::Board,
            zero_average_s: 0.2,
            ..SensingSettings::default()
        };
        let mut cells = LoadCellReadings::new(&settings, 25.0).unwrap();
        let idle = TeleopState::Idle;
        let stop = OperatorCommand::stop();
        let reading = |k: usize| Some([1.0 + if k.is_multiple_of(2) { 0.1 } else { -0.1 }; LEGS]);
        // Before the first rest no window opens.
        assert_eq!(
            cells.after_tick(&stop, TeleopState::Starting, false),
            ZeroDue::No
        );
        assert!(!cells.zeroing());
        assert_eq!(cells.after_tick(&stop, idle, false), ZeroDue::Automatic);
        assert!(cells.zeroing(), "the first rest opens a window");
        // Five samples (0.2 s at 25 Hz): the fifth closes it with their mean.
        let zeros: Vec<_> = (0..5)
            .map(|k| cells.observe(&telemetry(reading(k)), idle).zero)
            .collect();
        assert!(zeros[..4].iter().all(Option::is_none));
        let zero = zeros[4].unwrap();
        assert!(
            zero.readings_n.iter().all(|r| (r - 1.02).abs() < 1e-12),
            "{zero:?}"
        );
        assert_eq!(zero.legs_m, [1e-3; LEGS]);
        assert!(!cells.zeroing());
        // A press while idle opens another; engaging gives it up, and it takes a new
        // press (an operator's zero is never taken later on its own).
        let press = OperatorCommand {
            zero_forces: true,
            ..stop
        };
        assert_eq!(cells.after_tick(&press, idle, false), ZeroDue::Pressed);
        assert!(cells.zeroing());
        let moving = cells.observe(&telemetry(reading(0)), TeleopState::Engaged);
        assert_eq!(moving.zero, None);
        assert!(!cells.zeroing());
        assert_eq!(cells.after_tick(&stop, idle, false), ZeroDue::No);
        assert!(!cells.zeroing(), "no second zero without a press");
        // A press with the robot loaded is refused.
        assert_eq!(cells.after_tick(&press, idle, true), ZeroDue::RefusedLoaded);
        assert!(!cells.zeroing());
        // The first rest's zero given up by moving is due again at the next rest.
        let mut first = LoadCellReadings::new(&settings, 25.0).unwrap();
        first.after_tick(&stop, idle, false);
        first.observe(&telemetry(reading(0)), TeleopState::Engaged);
        assert_eq!(first.after_tick(&stop, idle, false), ZeroDue::Automatic);
    }

    #[test]
    fn the_zero_is_taken_at_the_first_rest_and_on_each_press_while_idle() {
        let mut zero = ZeroRequests::default();
        let mut press = OperatorCommand::stop();
        let release = OperatorCommand::stop();
        let idle = TeleopState::Idle;
        let starting = TeleopState::Starting;
        assert_eq!(
            zero.due(&release, starting),
            ZeroDue::No,
            "not before the seed"
        );
        assert_eq!(
            zero.due(&release, idle),
            ZeroDue::Automatic,
            "the first rest"
        );
        assert_eq!(zero.due(&release, idle), ZeroDue::No, "once");
        press.zero_forces = true;
        let engaged = TeleopState::Engaged;
        assert_eq!(zero.due(&press, engaged), ZeroDue::No, "not while moving");
        assert_eq!(zero.due(&release, idle), ZeroDue::No);
        assert_eq!(
            zero.due(&press, idle),
            ZeroDue::Pressed,
            "a press while idle"
        );
        assert_eq!(zero.due(&press, idle), ZeroDue::No, "held: once per press");
        zero.missed();
        assert_eq!(
            zero.due(&release, idle),
            ZeroDue::Automatic,
            "a missed first zero"
        );
    }

    #[test]
    fn the_worst_case_grows_the_force_and_the_moment_along_themselves_by_their_bounds() {
        let sensed = SensedWrench {
            measured_at: Duration::ZERO,
            force_n: Vector3::new(0.0, 0.0, -2.0),
            moment_nm: Vector3::zeros(),
            force_bound_n: Vector3::new(0.3, 0.0, 0.4),
            moment_bound_nm: Vector3::repeat(0.01),
            tau_n: [0.0; LEGS],
        };
        let w = sensed.worst_case();
        assert!(
            (w[2] + 2.5).abs() < 1e-12 && w[0] == 0.0 && w[1] == 0.0,
            "{w:?}"
        );
        assert_eq!(&w[3..], &[0.0; 3], "no moment: no direction to grow in");
        let bad = SensedWrench {
            force_n: Vector3::new(f64::NAN, 0.0, 0.0),
            ..sensed
        };
        assert_eq!(bad.worst_case(), [0.0; 6]);
    }

    #[test]
    fn a_moment_within_its_bound_is_doubled_so_noise_around_zero_moves_the_worst_case_little() {
        let with_moment = |mz: f64| SensedWrench {
            measured_at: Duration::ZERO,
            force_n: Vector3::new(0.0, 0.0, 2.94),
            moment_nm: Vector3::new(0.0, 0.0, mz),
            force_bound_n: Vector3::new(0.3, 0.3, 0.4),
            moment_bound_nm: Vector3::new(0.01, 0.01, 0.02),
            tau_n: [0.0; LEGS],
        };
        // 0.1 mN m of noise either side of zero, against a 24 mN m bound.
        let (plus, minus) = (
            with_moment(1e-4).worst_case(),
            with_moment(-1e-4).worst_case(),
        );
        assert!((plus[5] - 2e-4).abs() < 1e-15 && (minus[5] + 2e-4).abs() < 1e-15);
        // At the bound's length the two rules meet: continuous across it.
        let reach: f64 = Vector3::new(0.01, 0.01, 0.02).norm();
        let below = with_moment(reach * (1.0 - 1e-9)).worst_case()[5];
        let above = with_moment(reach * (1.0 + 1e-9)).worst_case()[5];
        assert!((below - 2.0 * reach).abs() < 1e-9 && (above - 2.0 * reach).abs() < 1e-9);
        // A moment beyond its bound is grown by the bound, as a force is.
        let w = with_moment(0.1).worst_case();
        assert!((w[5] - (0.1 + reach)).abs() < 1e-12, "{w:?}");
    }

    #[test]
    fn daq_lines_are_checked_and_hostile_ones_refused() {
        let good = r#"{"t_s": 1.5, "forces_n": [0.1, 0.2, 0.3, -0.1, -0.2, 0.0]}"#;
        let sample = DaqSample::parse(good, Some(1.0)).unwrap();
        assert_eq!(sample.forces_n[2], 0.3);
        assert!(matches!(
            DaqSample::parse(good, Some(1.5)),
            Err(DaqError::OutOfOrder { .. })
        ));
        for bad in [
            "",
            "garbage",
            r#"{"t_s": 1.5, "forces_n": [0.1, 0.2]}"#,
            r#"{"t_s": 1.5, "forces_n": [0, 0, 0, 0, 0, 0], "extra": 1}"#,
            "[1, 2, 3]",
        ] {
            assert!(
                matches!(DaqSample::parse(bad, None), Err(DaqError::Json(_))),
                "{bad}"
            );
        }
        for bad in [
            r#"{"t_s": 1e999, "forces_n": [0, 0, 0, 0, 0, 0]}"#,
            r#"{"t_s": 1.0, "forces_n": [0, 0, 1e6, 0, 0, 0]}"#,
        ] {
            assert!(DaqSample::parse(bad, None).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_daq_source_needs_a_loopback_address_and_only_it_takes_one() {
        let daq = SensingSettings {
            source: LoadCellSource::Daq,
            ..SensingSettings::default()
        };
        assert_eq!(
            daq.validate(25.0).unwrap_err().key,
            "source",
            "the written key"
        );
        let remote = SensingSettings {
            daq_listen: Some("10.0.0.2:7010".parse().unwrap()),
            ..daq
        };
        assert_eq!(remote.validate(25.0).unwrap_err().key, "daq_listen");
        let local = SensingSettings {
            daq_listen: Some("127.0.0.1:7010".parse().unwrap()),
            ..daq
        };
        assert_eq!(local.validate(25.0), Ok(()));
        let stray = SensingSettings {
            source: LoadCellSource::Board,
            ..local
        };
        assert_eq!(stray.validate(25.0).unwrap_err().key, "daq_listen");
    }

    #[test]
    fn settings_that_would_switch_the_limit_off_are_refused() {
        let ok = SensingSettings::default();
        assert_eq!(ok.validate(25.0), Ok(()));
        let key = |s: SensingSettings| s.validate(25.0).unwrap_err().key;
        assert_eq!(
            key(SensingSettings {
                force_limit_n: f64::INFINITY,
                ..ok
            }),
            "force_limit_n"
        );
        assert_eq!(
            key(SensingSettings {
                force_limit_n: 8.0,
                ..ok
            }),
            "force_limit_n"
        );
        assert_eq!(
            key(SensingSettings {
                filter_order: 0,
                ..ok
            }),
            "filter_order"
        );
        assert_eq!(
            key(SensingSettings {
                filter_cutoff_hz: 12.0,
                ..ok
            }),
            "filter_cutoff_hz"
        );
        assert_eq!(
            key(SensingSettings {
                tau_range_n: 0.0,
                ..ok
            }),
            "tau_range_n"
        );
        assert_eq!(
            key(SensingSettings {
                q_range_mm: f64::NAN,
                ..ok
            }),
            "q_range_mm"
        );
        assert_eq!(
            key(SensingSettings {
                estimate_max_age_ms: 10_000,
                ..ok
            }),
            "estimate_max_age_ms"
        );
        assert_eq!(
            key(SensingSettings {
                estimate_max_age_ms: 1,
                ..ok
            }),
            "estimate_max_age_ms"
        );
        // A filter so slow that the force shows later than the latch bound allows.
        let slow = SensingSettings {
            filter_cutoff_hz: 0.2,
            ..ok
        };
        assert_eq!(key(slow), "filter_cutoff_hz");
        let steep = SensingSettings {
            filter_order: 8,
            ..ok
        };
        assert_eq!(key(steep), "filter_cutoff_hz");
        let delay = LowPass::dc_delay_s(2, 2.0);
        assert!((delay - std::f64::consts::SQRT_2 / (4.0 * std::f64::consts::PI)).abs() < 1e-12);
    }
}
