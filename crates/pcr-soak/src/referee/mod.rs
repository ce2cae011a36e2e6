//! The independent referee: judges a soak run from the files it left (the recording,
//! the plant's true positions, the operator's and the fault schedule's logs, pcrd's
//! JSON log and the run's facts), never from the daemon's own checks.
//!
//! Five rules, one module each: [`setpoints`] (every setpoint sent re-solves within
//! the strain limit and the strokes), [`rest`] (nothing moves beyond its deadband while
//! the operator is not engaged), [`detection`] (every injected fault is detected),
//! [`record`] (nothing lost from the record but what the queue counted as dropped, and
//! memory does not grow). [`judge`] runs them all into a [`Report`].
//!
//! The daemon's clock (`t_ns` of the recording, from its own start) is put on the
//! driver's by the pose samples the operator sent: each carries the driver's time as
//! `t_s`, and `/pcr/input` records it with the daemon's time of arrival, so the
//! smallest difference is the offset (arrival is never early).

pub mod detection;
pub mod record;
pub mod rest;
pub mod setpoints;
mod timeline;
pub mod way_back;

use std::fmt;
use std::ops::RangeInclusive;
use std::path::Path;

use pcr_board::{ActuatorModel, PlantConfig};
use pcr_record::messages::{
    FaultMsg, GateDecision, GateMsg, InputEvent, InputMsg, SetpointsMsg, StateMsg,
};
use pcr_record::{read_messages, summarize, RecordError, RecordingSummary};

use crate::logs::{read_lines, LogError, PlantSample, RunFiles, RunInfo};
pub use timeline::Timeline;

/// One actuator's limits, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorLimits {
    /// Home, m from the retracted end (what the plant reports).
    pub home_m: f64,
    /// Stroke, m.
    pub stroke_m: f64,
    /// `[board.leg|cable] deadband_um`, m.
    pub deadband_m: f64,
    /// `[teleop] leg_|cable_tracking_limit_mm`, m.
    pub tracking_limit_m: f64,
    /// `[teleop.actuators] leg_|cable_speed_mm_s`, m/s.
    pub teleop_speed_m_s: f64,
    /// `[board.leg|cable] no_load_speed_mm_s`, m/s.
    pub no_load_speed_m_s: f64,
    /// Time the board's loop takes to reverse the rod at its minimum duty, s: the
    /// emulated plant's backlash divided by the rod speed that `min_duty` gives above
    /// the plant's static friction (`start_duty`). A loop that overshoots its target
    /// takes up this play before the rod moves back; infinite if `min_duty` cannot
    /// move the rod.
    pub reversal_s: f64,
}

/// What the referee judges against, from the session's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// `[teleop.gate] strain_limit`.
    pub strain_limit: f64,
    /// `[teleop.gate] max_compliance_mm_per_n`, m/N.
    pub max_compliance_m_per_n: f64,
    /// Allowed leg setpoints, m from home.
    pub leg_range_m: RangeInclusive<f64>,
    /// Allowed cable setpoints, m from home.
    pub cable_range_m: RangeInclusive<f64>,
    /// The tick, s.
    pub tick_s: f64,
    /// `[teleop] tracking_error_ms`, s.
    pub tracking_error_s: f64,
    /// `[teleop] way_back_speed_mm_s`, m/s.
    pub way_back_speed_m_s: f64,
    /// `[teleop] way_back_max_mm`, m.
    pub way_back_max_m: f64,
    /// Legs 0-5 then cables 6-9.
    pub actuators: Vec<ActuatorLimits>,
    /// `[teleop.gripper] cable_legs`: the leg each jaw cable runs through (and follows,
    /// on the board); jaw `j`'s cables are `2j` and `2j + 1`.
    pub cable_legs: [usize; 4],
}

/// Legs on the robot (the rest of the actuators are cables).
const LEGS: usize = 6;

/// The time to take up `model`'s backlash at the minimum duty of `tuning`, s.
fn reversal_s(model: &ActuatorModel, tuning: &pcr_config::board::ActuatorTuning) -> f64 {
    let duty = f64::from(tuning.min_duty) / f64::from(tuning.max_duty.max(1));
    let effective = (duty - model.start_duty) / (1.0 - model.start_duty);
    let creep_mm_s = model.no_load_speed_mm_s * effective;
    if creep_mm_s > 0.0 {
        model.backlash_mm / creep_mm_s
    } else {
        f64::INFINITY
    }
}

impl Limits {
    /// The limits of a bench session driving `plant` (the emulated board's actuators:
    /// their play sets how long a reversal takes).
    pub fn of(session: &pcr_config::Session, plant: &PlantConfig) -> Self {
        let t = &session.teleop;
        let a = &t.actuators;
        let mm = 1e-3;
        let actuator = |home_mm: f64,
                        stroke_mm: f64,
                        track_mm: f64,
                        speed_mm_s: f64,
                        b: &pcr_config::board::ActuatorTuning,
                        model: Option<&ActuatorModel>| ActuatorLimits {
            home_m: home_mm * mm,
            stroke_m: stroke_mm * mm,
            deadband_m: f64::from(b.deadband_um) * 1e-6,
            tracking_limit_m: track_mm * mm,
            teleop_speed_m_s: speed_mm_s * mm,
            no_load_speed_m_s: b.no_load_speed_mm_s * mm,
            reversal_s: model.map_or(0.0, |m| reversal_s(m, b)),
        };
        let model = |i: usize| {
            let wiring = plant.actuators.get(i)?;
            plant.models.get(&wiring.model)
        };
        let leg = actuator(
            a.leg_home_mm,
            a.leg_stroke_mm,
            t.leg_tracking_limit_mm,
            a.leg_speed_mm_s,
            &session.board.leg,
            model(0),
        );
        let cable = actuator(
            a.cable_home_mm,
            a.cable_stroke_mm,
            t.cable_tracking_limit_mm,
            a.cable_speed_mm_s,
            &session.board.cable,
            model(LEGS),
        );
        let mut actuators = vec![leg; LEGS];
        actuators.extend([cable; 4]);
        Self {
            strain_limit: t.gate.strain_limit,
            max_compliance_m_per_n: t.gate.max_compliance_mm_per_n * mm,
            leg_range_m: -leg.home_m..=leg.stroke_m - leg.home_m,
            cable_range_m: -cable.home_m..=cable.stroke_m - cable.home_m,
            tick_s: 1.0 / t.tick_hz,
            tracking_error_s: t.tracking_error_ms as f64 * 1e-3,
            way_back_speed_m_s: t.way_back_speed_mm_s * mm,
            way_back_max_m: t.way_back_max_mm * mm,
            actuators,
            cable_legs: t.gripper.cable_legs,
        }
    }

    /// The actuators whose speed bounds how fast actuator `i` settles: a leg alone; a
    /// jaw cable with its jaw's other cable (the capstan ties them) and the legs both
    /// run through (the board feeds a leg's duty forward to the cable that follows it).
    pub fn coupled(&self, i: usize) -> Vec<usize> {
        let Some(cable) = i.checked_sub(LEGS) else {
            return vec![i];
        };
        let jaw = [cable - cable % 2, cable - cable % 2 + 1];
        let mut coupled: Vec<usize> = jaw.iter().map(|c| LEGS + c).collect();
        coupled.extend(jaw.iter().filter_map(|&c| self.cable_legs.get(c).copied()));
        coupled
    }

    /// How many corrections actuator `i` may still make after the operator lets go: a
    /// leg one (back over its own overshoot); a jaw cable two (its own, and another
    /// once the legs it follows have made theirs, which moves its target).
    pub fn corrections(&self, i: usize) -> u32 {
        if i < LEGS {
            1
        } else {
            2
        }
    }

    /// Actuator `i`'s limits.
    pub fn actuator(&self, i: usize) -> &ActuatorLimits {
        &self.actuators[i]
    }

    /// Number of actuators.
    pub fn actuators(&self) -> usize {
        self.actuators.len()
    }

    /// Actuator `i` as the operator reads it: legs 1-6, jaw cables 1-4.
    pub fn name(&self, i: usize) -> String {
        if i < LEGS {
            format!("leg {}", i + 1)
        } else {
            format!("cable {}", i - LEGS + 1)
        }
    }
}

/// Why a run could not be judged at all.
#[derive(Debug, thiserror::Error)]
pub enum RefereeError {
    /// A log file is missing or malformed.
    #[error(transparent)]
    Log(#[from] LogError),
    /// The recording could not be read.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The configuration did not load.
    #[error(transparent)]
    Config(#[from] pcr_config::ConfigError),
    /// The robot model could not be built.
    #[error("the robot model: {0}")]
    Model(#[from] pcr_model::ParamError),
    /// The emulated plant's parameters could not be built.
    #[error("the emulated plant: {0}")]
    Plant(#[from] pcr_board::emulate::EmulateError),
    /// A plant sample does not have one position per actuator.
    #[error("plant sample {index} has {got} positions, the session has {want} actuators")]
    PlantSample {
        /// Its index in the file, from 0.
        index: usize,
        /// Positions in it.
        got: usize,
        /// Actuators in the session.
        want: usize,
    },
    /// The recording has no pose sample to align the clocks with.
    #[error("the recording has no pose sample on /pcr/input: the clocks cannot be aligned")]
    NoClock,
}

/// The referee's verdict on a run.
#[derive(Debug, Clone)]
pub struct Report {
    /// The run's facts.
    pub run: RunInfo,
    /// Ticks on `/pcr/state` (last minus first plus one).
    pub ticks: u64,
    /// The recording's summary.
    pub summary: RecordingSummary,
    /// Engagements (clutch pressed while connected) in the operator's log.
    pub engagements: u64,
    /// Seconds the operator was engaged.
    pub engaged_s: f64,
    /// The times of the faults the daemon latched (injected or not), by kind.
    pub faults_latched: std::collections::BTreeMap<String, Vec<f64>>,
    /// Rule 1.
    pub setpoints: setpoints::SetpointFindings,
    /// Rule 2.
    pub rest: rest::RestFindings,
    /// Rule 3.
    pub detection: detection::DetectionFindings,
    /// Rule 4.
    pub record: record::RecordFindings,
    /// Rule 5.
    pub memory: Option<String>,
    /// How often the daemon started and refused to, and the longest it could not start.
    pub starts: Starts,
}

/// The daemon's starts (seeds of the commanded state) and start refusals, from
/// `/pcr/gate`. Not a rule (a refused start moves nothing), but a daemon that cannot be
/// started has stopped serving the operator: the report shows it (finding 23).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Starts {
    /// Starts that seeded the commanded state.
    pub seeded: usize,
    /// Start refusals reported (once per reason until the next start, session or clear).
    pub refused: usize,
    /// The longest time from a refusal to the next start (or the end of the run), s.
    pub longest_refused_s: f64,
}

impl Starts {
    /// Counts the starts and refusals of `gate` (any order); a refusal still standing at
    /// `end_ns` (daemon time) lasts until then.
    pub fn of(gate: &[GateMsg], end_ns: u64) -> Self {
        let mut decisions: Vec<(u64, bool)> = gate
            .iter()
            .filter_map(|g| match g.decision {
                GateDecision::Seeded => Some((g.stamp.t_ns, true)),
                GateDecision::StartRefused { .. } => Some((g.stamp.t_ns, false)),
                _ => None,
            })
            .collect();
        decisions.sort_unstable();
        let mut starts = Starts::default();
        let mut refused_since = None;
        let mut longest_ns = 0;
        for (t_ns, seeded) in decisions {
            match seeded {
                true => {
                    starts.seeded += 1;
                    if let Some(since) = refused_since.take() {
                        longest_ns = longest_ns.max(t_ns.saturating_sub(since));
                    }
                }
                false => {
                    starts.refused += 1;
                    refused_since.get_or_insert(t_ns);
                }
            }
        }
        if let Some(since) = refused_since {
            longest_ns = longest_ns.max(end_ns.saturating_sub(since));
        }
        starts.longest_refused_s = longest_ns as f64 * 1e-9;
        starts
    }
}

impl Report {
    /// Violations of every rule, by rule name.
    pub fn violations(&self) -> [(&'static str, usize); 5] {
        [
            (
                "setpoints re-solve in limits",
                self.setpoints.violations.len(),
            ),
            ("no motion unless engaged", self.rest.violations.len()),
            ("faults detected", self.detection.violations.len()),
            ("record complete", self.record.violations.len()),
            ("memory bounded", usize::from(self.memory.is_some())),
        ]
    }

    /// All violations.
    pub fn violation_count(&self) -> usize {
        self.violations().iter().map(|v| v.1).sum()
    }
}

/// Judges the run in `files` against the session in `config`.
pub fn judge(files: &RunFiles, config: &Path) -> Result<Report, RefereeError> {
    let (robot, session) = pcr_config::load_session(config)?;
    let plant = pcr_board::emulate::plant_for(&session.teleop.gripper)?;
    let limits = Limits::of(&session, &plant);
    let run: RunInfo = read_lines(&files.run_info())?
        .pop()
        .ok_or_else(|| LogError::Io {
            path: files.run_info(),
            source: std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "empty"),
        })?;
    let recording = files.recording();
    let summary = summarize(&recording)?;
    let sent: Vec<SetpointsMsg> = read_messages(&recording)?;
    let gate: Vec<GateMsg> = read_messages(&recording)?;
    let plant: Vec<PlantSample> = read_lines(&files.plant())?;
    let want = limits.actuators();
    if let Some((index, s)) = plant
        .iter()
        .enumerate()
        .find(|(_, s)| s.positions_m.len() != want)
    {
        let got = s.positions_m.len();
        return Err(RefereeError::PlantSample { index, got, want });
    }
    let states: Vec<StateMsg> = read_messages(&recording)?;
    let end_ns = states.iter().map(|s| s.stamp.t_ns).max().unwrap_or(0);
    let timeline = Timeline::new(
        plant,
        read_lines(&files.operator())?,
        read_lines(&files.faults())?,
        clock_offset_s(&read_messages::<InputMsg>(&recording)?).ok_or(RefereeError::NoClock)?,
        &states,
        &read_messages::<FaultMsg>(&recording)?,
        &sent,
        &limits,
    );
    let pcrd_log = std::fs::read_to_string(files.pcrd_log()).map_err(|source| LogError::Io {
        path: files.pcrd_log(),
        source,
    })?;
    let mut resolver = setpoints::Resolver::new(robot.robot.params)?;
    let ticks = summary
        .ticks
        .as_ref()
        .map_or(0, |t| t.last.saturating_sub(t.first) + 1);
    Ok(Report {
        ticks,
        engagements: timeline.engagements(),
        engaged_s: timeline.engaged_s(),
        faults_latched: timeline.latched_by_kind(),
        setpoints: setpoints::check(
            &sent,
            &setpoints::Phases {
                seeding_ticks: seeding_ticks(&gate),
                way_backs: way_back::way_backs(&gate),
            },
            &limits,
            &mut resolver,
        ),
        rest: rest::check(&timeline, &limits),
        detection: detection::check(&timeline, &limits),
        record: record::check_record(&summary, record::recorder_dropped(&pcrd_log)),
        memory: record::check_memory(run.rss_start_bytes, run.rss_end_bytes),
        starts: Starts::of(&gate, end_ns),
        summary,
        run,
    })
}

/// The ticks in which the daemon seeded itself from the measured robot, ascending.
fn seeding_ticks(gate: &[GateMsg]) -> Vec<u64> {
    let mut ticks: Vec<u64> = gate
        .iter()
        .filter(|g| g.decision == GateDecision::Seeded)
        .map(|g| g.stamp.tick)
        .collect();
    ticks.sort_unstable();
    ticks
}

/// The daemon's clock minus the driver's, s: the smallest arrival time minus the sent
/// time over the recorded pose samples.
pub fn clock_offset_s(inputs: &[InputMsg]) -> Option<f64> {
    inputs
        .iter()
        .filter_map(|m| match m.event {
            InputEvent::PoseSample { t_s, .. } => Some(m.stamp.t_ns as f64 * 1e-9 - t_s),
            _ => None,
        })
        .reduce(f64::min)
}

/// "N (kind n (first at t s), ...)" of fault times by kind.
fn tally(kinds: &std::collections::BTreeMap<String, Vec<f64>>) -> String {
    let total: usize = kinds.values().map(Vec::len).sum();
    let each: Vec<String> = kinds
        .iter()
        .map(|(kind, t)| format!("{kind} {} (first at {:.1} s)", t.len(), t[0]))
        .collect();
    format!("{total} ({})", each.join(", "))
}

/// Lines of detail printed per rule at most.
const DETAIL_LINES: usize = 20;

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let r = &self.run;
        writeln!(f, "soak report (pcr-referee)")?;
        writeln!(
            f,
            "  duration        {:.0} s, seed {}",
            r.duration_s, r.seed
        )?;
        writeln!(
            f,
            "  ticks           {} ({} missing on /pcr/state)",
            self.ticks,
            self.summary.ticks.as_ref().map_or(0, |t| t.missing_count())
        )?;
        writeln!(
            f,
            "  setpoints       {} checked ({} on way backs), max strain {:.4}, max compliance {:.2} mm/N",
            self.setpoints.checked,
            self.setpoints.way_back,
            self.setpoints.max_strain,
            self.setpoints.max_compliance_m_per_n * 1e3
        )?;
        writeln!(
            f,
            "  engagements     {} ({:.0} s engaged)",
            self.engagements, self.engaged_s
        )?;
        writeln!(
            f,
            "  starts          {} seeded, {} refused; longest without a start after a refusal {:.0} s",
            self.starts.seeded, self.starts.refused, self.starts.longest_refused_s
        )?;
        writeln!(
            f,
            "  rest intervals  {} judged, max excursion {:.1} um ({} actuator-stretches shorter than their allowance)",
            self.rest.intervals,
            self.rest.max_excursion_m * 1e6,
            self.rest.too_short
        )?;
        writeln!(
            f,
            "  faults latched  {} by the daemon",
            tally(&self.faults_latched)
        )?;
        writeln!(
            f,
            "    of which      {} outside every injected episode",
            tally(&self.detection.unprompted)
        )?;
        writeln!(
            f,
            "  injected        kind: injected / detected / nothing to detect / held within limit / max latency"
        )?;
        for (kind, c) in &self.detection.kinds {
            writeln!(
                f,
                "    {kind:<8} {:>4} / {:>4} / {:>4} / {:>4} / {:.0} ms",
                c.injected,
                c.detected,
                c.not_applicable,
                c.within_limit,
                c.max_latency_s * 1e3
            )?;
        }
        writeln!(
            f,
            "  record          {} messages, {} gaps, {} dropped by the queue",
            self.record.messages,
            self.record.gaps,
            self.record
                .dropped
                .map_or_else(|| "?".to_string(), |d| d.to_string())
        )?;
        writeln!(
            f,
            "  pcrd RSS        {:.1} MiB at {:.0} s, {:.1} MiB at the end; exit code {:?}",
            record::mib(r.rss_start_bytes),
            r.rss_start_s,
            record::mib(r.rss_end_bytes),
            r.pcrd_exit_code
        )?;
        writeln!(f, "  violations      {}", self.violation_count())?;
        for (rule, n) in self.violations() {
            writeln!(f, "    {rule:<30} {n}")?;
        }
        let details = self
            .setpoints
            .violations
            .iter()
            .chain(&self.rest.violations)
            .chain(&self.detection.violations)
            .chain(&self.record.violations)
            .chain(&self.memory);
        for line in details.take(DETAIL_LINES) {
            writeln!(f, "  ! {line}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    //! Synthetic runs for the rules' tests.

    use std::path::Path;

    use pcr_record::messages::{
        Fault, FaultAction, FaultMsg, LinkState, SetpointsMsg, StateKind, StateMsg,
    };
    use pcr_record::Stamp;

    use super::{Limits, Timeline};
    use crate::logs::{FaultEntry, InjectedFault, OperatorAction, OperatorEntry, PlantSample};

    /// The shipped bench session.
    pub fn config() -> pcr_config::Config {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/gripper-pcr.toml");
        let (mut config, session) = pcr_config::load_session(path).unwrap();
        config.session = Some(session);
        config
    }

    /// The shipped session's limits.
    pub fn limits() -> Limits {
        let session = config().session.unwrap();
        let plant = pcr_board::emulate::plant_for(&session.teleop.gripper).unwrap();
        Limits::of(&session, &plant)
    }

    /// Every actuator at home, m from its retracted end.
    pub fn home() -> Vec<f64> {
        limits().actuators.iter().map(|a| a.home_m).collect()
    }

    /// A setpoint message.
    pub fn setpoint(seq: u64, legs_m: [f64; 6], cables_m: [f64; 4]) -> SetpointsMsg {
        SetpointsMsg {
            stamp: Stamp {
                tick: seq,
                t_ns: seq * 40_000_000,
            },
            seq,
            legs_m,
            cables_m,
            jaw_rad: [0.0; 2],
        }
    }

    /// What the daemon recorded, on the driver's clock.
    pub struct Recorded {
        /// Link state every tick: down in these intervals.
        pub down: Vec<(f64, f64)>,
        /// Faults latched at these times.
        pub latched_at: Vec<f64>,
        /// Setpoints (time, every actuator's value from home).
        pub setpoints: Vec<(f64, f64)>,
    }

    impl Recorded {
        /// Link up all along, nothing latched, no setpoints.
        pub fn link_up() -> Self {
            Self {
                down: Vec::new(),
                latched_at: Vec::new(),
                setpoints: Vec::new(),
            }
        }
        /// The link down from `t` for good.
        pub fn link_down_from(t: f64) -> Self {
            Self {
                down: vec![(t, f64::INFINITY)],
                ..Self::link_up()
            }
        }
    }

    /// A timeline of `duration_s` with a plant following `plant(t)`, the operator's
    /// actions and the injected faults; nothing recorded yet (see [`recorded`]).
    pub fn timeline_with(
        limits: &Limits,
        duration_s: f64,
        plant: impl Fn(f64) -> Vec<f64>,
        operator: &[(f64, OperatorAction)],
        faults: &[(f64, InjectedFault)],
    ) -> Timeline {
        let samples = (0..=(duration_s * 100.0) as u32)
            .map(|k| {
                let t = f64::from(k) * 0.01;
                PlantSample {
                    board_s: t,
                    wall_s: t,
                    positions_m: plant(t),
                }
            })
            .collect();
        let operator = operator
            .iter()
            .map(|&(wall_s, action)| OperatorEntry { wall_s, action })
            .collect();
        let faults = faults
            .iter()
            .map(|&(wall_s, fault)| FaultEntry { wall_s, fault })
            .collect();
        Timeline::new(samples, operator, faults, 0.0, &[], &[], &[], limits)
    }

    /// Puts `rec` into the recording of `timeline` (clock offset 0, a state every tick).
    pub fn recorded(timeline: &mut Timeline, rec: &Recorded) {
        let end = timeline.end_s();
        let stamp = |t: f64| Stamp {
            tick: (t * 25.0) as u64,
            t_ns: (t * 1e9) as u64,
        };
        let states: Vec<StateMsg> = (0..(end * 25.0) as u32)
            .map(|k| {
                let t = f64::from(k) * 0.04;
                let down = rec.down.iter().any(|&(a, b)| t >= a && t < b);
                StateMsg {
                    stamp: stamp(t),
                    state: if down {
                        StateKind::Disconnected
                    } else {
                        StateKind::Engaged
                    },
                    fault: None,
                    link: if down { LinkState::Down } else { LinkState::Up },
                }
            })
            .collect();
        let faults: Vec<FaultMsg> = rec
            .latched_at
            .iter()
            .map(|&t| FaultMsg {
                stamp: stamp(t),
                action: FaultAction::Latched,
                fault: Fault::TelemetryStale,
            })
            .collect();
        let setpoints: Vec<SetpointsMsg> = rec
            .setpoints
            .iter()
            .enumerate()
            .map(|(k, &(t, v))| SetpointsMsg {
                stamp: stamp(t),
                seq: k as u64,
                legs_m: [v; 6],
                cables_m: [v; 4],
                jaw_rad: [0.0; 2],
            })
            .collect();
        timeline.set_recording(0.0, &states, &faults, &setpoints, &limits());
    }

    #[test]
    fn a_reversal_takes_up_the_plants_backlash_at_minimum_duty() {
        let l = limits();
        // Shipped: 0.25 mm of play; min_duty 800 of 4095 over a 15 % start duty drives
        // an L12 at 12 mm/s x (0.195 - 0.15) / 0.85 = 0.64 mm/s: 0.39 s.
        for i in 0..l.actuators() {
            let r = l.actuator(i).reversal_s;
            assert!((r - 0.39).abs() < 0.01, "{}: {r}", l.name(i));
        }
        assert_eq!((l.corrections(0), l.corrections(6)), (1, 2));
        let session = config().session.unwrap();
        let mut plant = pcr_board::emulate::plant_for(&session.teleop.gripper).unwrap();
        for model in plant.models.values_mut() {
            model.start_duty = 0.5;
        }
        let stuck = Limits::of(&session, &plant);
        assert_eq!(stuck.actuator(0).reversal_s, f64::INFINITY);
    }

    #[test]
    fn the_clock_offset_is_the_smallest_arrival_delay() {
        use pcr_record::messages::{InputEvent, InputMsg, PoseMsg};
        let sample = |t_ns: u64, t_s: f64| InputMsg {
            stamp: Stamp { tick: 0, t_ns },
            source: "pose".into(),
            event: InputEvent::PoseSample {
                t_s,
                pose: PoseMsg {
                    position_m: [0.0; 3],
                    orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                },
                clutch: false,
                buttons: vec![],
            },
        };
        let offset =
            super::clock_offset_s(&[sample(3_050_000_000, 5.0), sample(3_010_000_000, 5.0)])
                .unwrap();
        assert!((offset + 1.99).abs() < 1e-9, "{offset}");
        assert!(super::clock_offset_s(&[]).is_none());
    }

    #[test]
    fn starts_count_and_the_longest_stretch_without_one_runs_to_the_next_start_or_the_end() {
        use pcr_record::messages::{GateDecision, GateMsg, Rejection, SolveStatus};
        let at = |s: f64, decision: GateDecision| GateMsg {
            stamp: Stamp {
                tick: 0,
                t_ns: (s * 1e9) as u64,
            },
            decision,
        };
        let refused = || GateDecision::StartRefused {
            reason: Rejection::NotConverged {
                status: SolveStatus::Failed,
            },
        };
        // Seeded at 1 s; refused at 5 s and 6 s, seeded at 9 s; refused at 20 s to the end.
        let gate = [
            at(6.0, refused()),
            at(1.0, GateDecision::Seeded),
            at(5.0, refused()),
            at(9.0, GateDecision::Seeded),
            at(20.0, refused()),
            at(3.0, GateDecision::TargetClamped),
        ];
        let starts = super::Starts::of(&gate, 26_000_000_000);
        assert_eq!((starts.seeded, starts.refused), (2, 3));
        assert!((starts.longest_refused_s - 6.0).abs() < 1e-9, "{starts:?}");
        let none = super::Starts::of(&[], 10);
        assert_eq!(none, super::Starts::default());
    }
}
