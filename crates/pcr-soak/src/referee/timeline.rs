//! Everything a run left, on the driver's clock: the plant, the operator, the injected
//! faults and what the daemon recorded, with the look-ups the rules need.

use std::collections::BTreeMap;

use pcr_record::messages::{FaultAction, FaultMsg, LinkState, SetpointsMsg, StateMsg};

use super::Limits;
use crate::logs::{FaultEntry, InjectedFault, OperatorAction, OperatorEntry, PlantSample};

/// A run on one clock (the driver's, s since its start).
#[derive(Debug, Clone, Default)]
pub struct Timeline {
    plant: Vec<PlantSample>,
    engaged: Vec<(f64, f64)>,
    injected: Vec<FaultEntry>,
    states: Vec<(f64, StateMsg)>,
    faults: Vec<(f64, FaultMsg)>,
    /// Setpoint time and every actuator's setpoint, m from its retracted end.
    setpoints: Vec<(f64, Vec<f64>)>,
}

impl Timeline {
    /// The run from its files; `offset_s` is the daemon's clock minus the driver's.
    /// Every plant sample has one position per actuator of `limits`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        mut plant: Vec<PlantSample>,
        mut operator: Vec<OperatorEntry>,
        mut injected: Vec<FaultEntry>,
        offset_s: f64,
        states: &[StateMsg],
        faults: &[FaultMsg],
        setpoints: &[SetpointsMsg],
        limits: &Limits,
    ) -> Self {
        plant.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
        operator.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
        injected.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
        let end = plant.last().map_or(0.0, |s| s.wall_s);
        let mut timeline = Self {
            engaged: engaged_intervals(&operator, end),
            plant,
            injected,
            ..Self::default()
        };
        timeline.set_recording(offset_s, states, faults, setpoints, limits);
        timeline
    }

    /// Replaces what the daemon recorded.
    pub fn set_recording(
        &mut self,
        offset_s: f64,
        states: &[StateMsg],
        faults: &[FaultMsg],
        setpoints: &[SetpointsMsg],
        limits: &Limits,
    ) {
        let at = |t_ns: u64| t_ns as f64 * 1e-9 - offset_s;
        self.states = states
            .iter()
            .map(|s| (at(s.stamp.t_ns), s.clone()))
            .collect();
        self.faults = faults
            .iter()
            .map(|f| (at(f.stamp.t_ns), f.clone()))
            .collect();
        self.setpoints = setpoints
            .iter()
            .map(|s| {
                let values = s.legs_m.iter().chain(&s.cables_m).zip(&limits.actuators);
                (
                    at(s.stamp.t_ns),
                    values.map(|(x, a)| x + a.home_m).collect(),
                )
            })
            .collect();
    }

    /// Start of the run, s.
    pub fn start_s(&self) -> f64 {
        self.plant.first().map_or(0.0, |s| s.wall_s)
    }

    /// End of the run (the last plant sample), s.
    pub fn end_s(&self) -> f64 {
        self.plant.last().map_or(0.0, |s| s.wall_s)
    }

    /// The operator's engagements: clutch held while connected.
    pub fn engagements(&self) -> u64 {
        self.engaged.len() as u64
    }

    /// Total time engaged, s.
    pub fn engaged_s(&self) -> f64 {
        self.engaged.iter().map(|(a, b)| b - a).sum()
    }

    /// Every stretch of the run with the operator not engaged, in order.
    pub fn rest_intervals(&self) -> Vec<(f64, f64)> {
        let mut rest = Vec::new();
        let mut from = self.start_s();
        for &(a, b) in &self.engaged {
            if a > from {
                rest.push((from, a));
            }
            from = from.max(b);
        }
        if self.end_s() > from {
            rest.push((from, self.end_s()));
        }
        rest
    }

    /// Plant samples with `from <= wall_s <= to`.
    pub fn plant_between(&self, from: f64, to: f64) -> &[PlantSample] {
        let lo = self.plant.partition_point(|s| s.wall_s < from);
        let hi = self.plant.partition_point(|s| s.wall_s <= to);
        &self.plant[lo..hi.max(lo)]
    }

    /// The last plant sample at or before `t` (the first if none is).
    fn plant_at(&self, t: f64) -> Option<&PlantSample> {
        let k = self.plant.partition_point(|s| s.wall_s <= t);
        self.plant.get(k.saturating_sub(1))
    }

    /// The injected faults, in order.
    pub fn injected(&self) -> &[FaultEntry] {
        &self.injected
    }

    /// When the fault injected `k`-th ends: the first later injection matching `ends`,
    /// else the end of the run.
    pub fn end_of(&self, k: usize, ends: impl Fn(&InjectedFault) -> bool) -> f64 {
        self.injected
            .iter()
            .skip(k + 1)
            .find(|e| ends(&e.fault))
            .map_or(self.end_s(), |e| e.wall_s)
    }

    /// Times actuator `i` was freed from a jam.
    pub fn unjams(&self, i: usize) -> Vec<f64> {
        self.injected
            .iter()
            .filter(|e| {
                e.fault
                    == InjectedFault::Stick {
                        actuator: i,
                        stuck: false,
                    }
            })
            .map(|e| e.wall_s)
            .collect()
    }

    /// Actuator `i`'s lowest speed scale over `[from, to]` (1 unless slowed then).
    pub fn slowest_scale(&self, i: usize, from: f64, to: f64) -> f64 {
        let scales = self.injected.iter().filter_map(|e| match e.fault {
            InjectedFault::Slow { actuator, scale } if actuator == i => Some((e.wall_s, scale)),
            _ => None,
        });
        let at_start = scales
            .clone()
            .take_while(|(t, _)| *t <= from)
            .last()
            .map_or(1.0, |s| s.1);
        scales
            .filter(|(t, _)| *t > from && *t <= to)
            .map(|s| s.1)
            .fold(at_start, f64::min)
            .clamp(f64::MIN_POSITIVE, 1.0)
    }

    /// `/pcr/state`, with driver times.
    pub fn state_msgs(&self) -> &[(f64, StateMsg)] {
        &self.states
    }

    /// `/pcr/faults`, with driver times.
    pub fn fault_msgs(&self) -> &[(f64, FaultMsg)] {
        &self.faults
    }

    /// The times of the faults the daemon latched, by kind (`link_lost`,
    /// `ik_failures`, ...).
    pub fn latched_by_kind(&self) -> BTreeMap<String, Vec<f64>> {
        let mut kinds: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        let latched = self
            .faults
            .iter()
            .filter(|f| f.1.action == FaultAction::Latched);
        for (t, f) in latched {
            let kind = serde_json::to_value(&f.fault)
                .ok()
                .and_then(|v| v["kind"].as_str().map(str::to_string))
                .unwrap_or_default();
            kinds.entry(kind).or_default().push(*t);
        }
        kinds
    }

    /// The stretches an injected fault may account for: from each injection that
    /// starts an episode to `after_s` past its end (the replug, the unjam, the restored
    /// speed, the resumed telemetry; a reset's own time).
    pub fn episodes(&self, after_s: f64) -> Vec<(f64, f64)> {
        let ends = |k: usize, end: InjectedFault| self.end_of(k, |f| *f == end);
        self.injected
            .iter()
            .enumerate()
            .filter_map(|(k, e)| {
                let end = match e.fault {
                    InjectedFault::Reset => e.wall_s,
                    InjectedFault::Unplug { replug_after_s } => e.wall_s + replug_after_s,
                    InjectedFault::Stick {
                        actuator,
                        stuck: true,
                    } => ends(
                        k,
                        InjectedFault::Stick {
                            actuator,
                            stuck: false,
                        },
                    ),
                    InjectedFault::Slow { actuator, scale } if scale < 1.0 => ends(
                        k,
                        InjectedFault::Slow {
                            actuator,
                            scale: 1.0,
                        },
                    ),
                    InjectedFault::MuteTelemetry { muted: true } => {
                        ends(k, InjectedFault::MuteTelemetry { muted: false })
                    }
                    _ => return None,
                };
                Some((e.wall_s, end + after_s))
            })
            .collect()
    }

    /// True if the last state recorded at or before `t` had the link up.
    pub fn link_up_at(&self, t: f64) -> bool {
        let k = self.states.partition_point(|s| s.0 <= t);
        k > 0 && self.states[k - 1].1.link == LinkState::Up
    }

    /// How far actuator `i`'s true position was from each setpoint sent in
    /// `[from, to]`: (time, |setpoint - true|), m.
    pub fn lags(&self, i: usize, from: f64, to: f64) -> Vec<(f64, f64)> {
        self.setpoints
            .iter()
            .filter(|(t, _)| *t >= from && *t <= to)
            .filter_map(|(t, values)| {
                let plant = self.plant_at(*t)?;
                Some((*t, (values[i] - plant.positions_m[i]).abs()))
            })
            .collect()
    }
}

/// The intervals in which the operator held the clutch while connected.
fn engaged_intervals(operator: &[OperatorEntry], end_s: f64) -> Vec<(f64, f64)> {
    let (mut connected, mut clutch) = (false, false);
    let mut since: Option<f64> = None;
    let mut intervals = Vec::new();
    for entry in operator {
        match entry.action {
            OperatorAction::Connected => connected = true,
            OperatorAction::Disconnected => connected = false,
            OperatorAction::ClutchPressed => clutch = true,
            OperatorAction::ClutchReleased => clutch = false,
            OperatorAction::Button { .. } => continue,
        }
        match (connected && clutch, since) {
            (true, None) => since = Some(entry.wall_s),
            (false, Some(from)) => {
                intervals.push((from, entry.wall_s));
                since = None;
            }
            _ => {}
        }
    }
    if let Some(from) = since {
        intervals.push((from, end_s.max(from)));
    }
    intervals
}
