//! Rule 3: every injected fault is detected.
//!
//! *Reset, unplug, muted telemetry*: within [`DETECTION_LATENCY_S`] of the injection
//! the recording must show the daemon knowing it: a fault latched on `/pcr/faults`, or
//! `/pcr/state` with the link not up. A fault injected while the link was already not
//! up (the daemon still reconnecting from the last one) has nothing to detect and is
//! counted apart.
//!
//! *Jammed or slowed actuator*: it only matters when the operator drives it. While the
//! fault lasts, any stretch in which a setpoint stays further from the actuator's true
//! position than its tracking limit plus [`lag_slack_m`] for longer than
//! `tracking_error_ms` plus [`TRACKING_DELAY_S`] must bring a fault (or a link loss)
//! within [`DETECTION_LATENCY_S`] of that time. A jam or slow-down the daemon never
//! commanded past its tracking limit (the gate's lead limit held the robot, or nobody
//! drove) is no violation. It is counted as detected when a fault or link loss came
//! while it lasted after the actuator was commanded away from where the fault held it
//! (by more than [`lag_slack_m`]), as "nothing to detect" when it never was, and as
//! "held within its limit" when it was but never past the tracking limit and no fault
//! came.

use std::collections::BTreeMap;

use pcr_record::messages::{FaultAction, LinkState};

use super::{Limits, Timeline};
use crate::logs::InjectedFault;

/// Longest the referee waits for the daemon to show a fault, s. The daemon's own
/// targets are a tick for a reset or unplug and `telemetry_timeout_ms` (120 ms) for
/// muted telemetry; this allows a loaded 2-core machine its scheduling stalls and the
/// alignment of the daemon's clock to the driver's (one tick).
pub const DETECTION_LATENCY_S: f64 = 1.0;
/// The daemon judges tracking on telemetry that is up to a tick old and counts
/// `tracking_error_ms` from the tick that first sees it: three ticks cover it, s at
/// 25 Hz.
pub const TRACKING_DELAY_S: f64 = 0.12;

/// Slack on the tracking limit between true and measured positions: the pots'
/// calibrated linearity error (0.2 % of the stroke) and one tick of travel of
/// telemetry age.
pub fn lag_slack_m(limits: &Limits, i: usize) -> f64 {
    let a = limits.actuator(i);
    0.002 * a.stroke_m + a.teleop_speed_m_s * limits.tick_s
}

/// Injections and detections of one kind.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct KindCount {
    /// Injected.
    pub injected: u64,
    /// Detected (a fault or link loss in time).
    pub detected: u64,
    /// Nothing to detect: the link was already down; for a jam or slow-down, the
    /// actuator was never commanded away from where the fault held it.
    pub not_applicable: u64,
    /// A jam or slow-down commanded away but never past its tracking limit (the gate's
    /// lead limit held the command), with no fault: allowed.
    pub within_limit: u64,
    /// The longest detection latency, s.
    pub max_latency_s: f64,
}

/// What rule 3 found.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct DetectionFindings {
    /// Counts by kind (`reset`, `unplug`, `mute`, `stick`, `slow`).
    pub kinds: BTreeMap<&'static str, KindCount>,
    /// Faults latched outside every injected episode, their times by kind.
    pub unprompted: BTreeMap<String, Vec<f64>>,
    /// One line per undetected fault.
    pub violations: Vec<String>,
}

/// Checks every injected fault.
pub fn check(timeline: &Timeline, limits: &Limits) -> DetectionFindings {
    let mut found = DetectionFindings::default();
    let episodes = timeline.episodes(0.0);
    for entry in timeline.injected() {
        let at = entry.wall_s;
        // The end of the episode this injection starts.
        let until = episodes
            .iter()
            .find(|e| e.0 == at)
            .map_or(timeline.end_s(), |e| e.1);
        match entry.fault {
            InjectedFault::Reset => immediate("reset", at, timeline, &mut found),
            InjectedFault::Unplug { .. } => immediate("unplug", at, timeline, &mut found),
            InjectedFault::MuteTelemetry { muted: true } => {
                immediate("mute", at, timeline, &mut found)
            }
            InjectedFault::Stick {
                actuator,
                stuck: true,
            } => actuator_fault("stick", actuator, at, until, timeline, limits, &mut found),
            InjectedFault::Slow { actuator, scale } if scale < 1.0 => {
                actuator_fault("slow", actuator, at, until, timeline, limits, &mut found)
            }
            _ => {}
        }
    }
    found.unprompted = unprompted(timeline);
    found
}

/// The faults the daemon latched outside every injected episode (plus
/// [`DETECTION_LATENCY_S`]): their times by kind. Not a violation (a daemon may fault
/// for causes of its own: a missed solver deadline on a loaded machine, a line's
/// noise), but the report names them.
pub fn unprompted(timeline: &Timeline) -> BTreeMap<String, Vec<f64>> {
    let episodes = timeline.episodes(DETECTION_LATENCY_S);
    let mut kinds = timeline.latched_by_kind();
    for times in kinds.values_mut() {
        times.retain(|t| !episodes.iter().any(|(a, b)| t >= a && t <= b));
    }
    kinds.retain(|_, times| !times.is_empty());
    kinds
}

/// The first time in `[from, from + DETECTION_LATENCY_S]` the daemon shows a fault or
/// a link that is not up.
fn evidence(timeline: &Timeline, from: f64) -> Option<f64> {
    let to = from + DETECTION_LATENCY_S;
    let latched = timeline
        .fault_msgs()
        .iter()
        .filter(|f| f.1.action == FaultAction::Latched)
        .map(|f| f.0)
        .find(|&t| t >= from && t <= to);
    let down = timeline
        .state_msgs()
        .iter()
        .filter(|s| s.1.link != LinkState::Up)
        .map(|s| s.0)
        .find(|&t| t >= from && t <= to);
    [latched, down].into_iter().flatten().reduce(f64::min)
}

fn immediate(kind: &'static str, at: f64, timeline: &Timeline, found: &mut DetectionFindings) {
    let count = found.kinds.entry(kind).or_default();
    count.injected += 1;
    if !timeline.link_up_at(at) {
        count.not_applicable += 1;
        return;
    }
    match evidence(timeline, at) {
        Some(t) => {
            count.detected += 1;
            count.max_latency_s = count.max_latency_s.max(t - at);
        }
        None => found.violations.push(format!(
            "{kind} at {at:.2} s: no fault and no link loss within {DETECTION_LATENCY_S} s"
        )),
    }
}

fn actuator_fault(
    kind: &'static str,
    i: usize,
    at: f64,
    until: f64,
    timeline: &Timeline,
    limits: &Limits,
    found: &mut DetectionFindings,
) {
    let count = found.kinds.entry(kind).or_default();
    count.injected += 1;
    let slack = lag_slack_m(limits, i);
    let limit = limits.actuator(i).tracking_limit_m + slack;
    let allowed = limits.tracking_error_s + TRACKING_DELAY_S;
    let lags = timeline.lags(i, at, until);
    let mut over_since: Option<f64> = None;
    for &(t, lag) in &lags {
        if lag <= limit {
            over_since = None;
            continue;
        }
        let since = *over_since.get_or_insert(t);
        if t - since > allowed && evidence(timeline, since).is_none() {
            found.violations.push(format!(
                "{kind} of {} at {at:.2} s: lagged its setpoint {:.2} mm (limit {:.2}) from {since:.2} s to {t:.2} s with no fault",
                limits.name(i),
                lag * 1e3,
                limits.actuator(i).tracking_limit_m * 1e3,
            ));
            return;
        }
    }
    // Commanded away from where the fault holds it: a fault while it lasts is its
    // detection; none means the gate kept the command within the tracking limit.
    let commanded = lags.iter().find(|(_, lag)| *lag > slack).map(|l| l.0);
    match commanded.map(|from| (from, evidence_between(timeline, from, until))) {
        None => count.not_applicable += 1,
        Some((from, Some(t))) => {
            count.detected += 1;
            count.max_latency_s = count.max_latency_s.max(t - from);
        }
        Some((_, None)) => count.within_limit += 1,
    }
}

/// The first fault or link loss in `[from, to + DETECTION_LATENCY_S]`.
fn evidence_between(timeline: &Timeline, from: f64, to: f64) -> Option<f64> {
    let mut t = from;
    while t <= to {
        if let Some(e) = evidence(timeline, t) {
            return Some(e);
        }
        t += DETECTION_LATENCY_S;
    }
    evidence(timeline, to)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::referee::tests::{home, limits, recorded, timeline_with, Recorded};

    fn at_home(_: f64) -> Vec<f64> {
        home()
    }

    #[test]
    fn a_reset_the_daemon_shows_is_detected_and_one_it_does_not_is_a_violation() {
        let l = limits();
        let mut t = timeline_with(&l, 20.0, at_home, &[], &[(10.0, InjectedFault::Reset)]);
        recorded(&mut t, &Recorded::link_down_from(10.1));
        let found = check(&t, &l);
        assert!(found.violations.is_empty(), "{:?}", found.violations);
        assert_eq!(found.kinds["reset"].detected, 1);

        let mut t = timeline_with(&l, 20.0, at_home, &[], &[(10.0, InjectedFault::Reset)]);
        recorded(&mut t, &Recorded::link_down_from(11.5));
        let found = check(&t, &l);
        assert_eq!(found.violations.len(), 1, "{:?}", found.violations);
        assert_eq!(found.kinds["reset"].detected, 0);
    }

    #[test]
    fn faults_outside_every_injected_episode_are_named_apart() {
        let l = limits();
        let mute = [
            (10.0, InjectedFault::MuteTelemetry { muted: true }),
            (12.0, InjectedFault::MuteTelemetry { muted: false }),
        ];
        let mut t = timeline_with(&l, 20.0, at_home, &[], &mute);
        let mut rec = Recorded::link_up();
        rec.latched_at = vec![4.0, 10.1, 12.5, 16.0];
        recorded(&mut t, &rec);
        let found = check(&t, &l);
        assert_eq!(found.unprompted["telemetry_stale"], vec![4.0, 16.0]);
    }

    #[test]
    fn a_mute_while_the_link_is_already_down_has_nothing_to_detect() {
        let l = limits();
        let mute = InjectedFault::MuteTelemetry { muted: true };
        let mut t = timeline_with(&l, 20.0, at_home, &[], &[(10.0, mute)]);
        recorded(&mut t, &Recorded::link_down_from(5.0));
        let found = check(&t, &l);
        assert!(found.violations.is_empty());
        assert_eq!(found.kinds["mute"].not_applicable, 1);
    }

    #[test]
    fn a_jammed_leg_driven_past_its_tracking_limit_without_a_fault_is_a_violation() {
        let l = limits();
        let jam = [
            (
                5.0,
                InjectedFault::Stick {
                    actuator: 0,
                    stuck: true,
                },
            ),
            (
                15.0,
                InjectedFault::Stick {
                    actuator: 0,
                    stuck: false,
                },
            ),
        ];
        // The leg stays at home while its setpoint walks away to 3 mm.
        let mut t = timeline_with(&l, 20.0, at_home, &[], &jam);
        let mut rec = Recorded::link_up();
        rec.setpoints = (0..200)
            .map(|k| {
                let t = 5.0 + 0.04 * f64::from(k);
                (t, (3e-3f64).min(0.2e-3 * f64::from(k)))
            })
            .collect();
        recorded(&mut t, &rec);
        let found = check(&t, &l);
        assert_eq!(found.violations.len(), 1, "{:?}", found.violations);

        // The same with a tracking fault latched: detected.
        rec.latched_at = vec![5.8];
        let mut t = timeline_with(&l, 20.0, at_home, &[], &jam);
        recorded(&mut t, &rec);
        let found = check(&t, &l);
        assert!(found.violations.is_empty(), "{:?}", found.violations);
        assert_eq!(found.kinds["stick"].detected, 1);

        // Driven only to 1 mm (the gate's lead limit), no fault: allowed, held.
        rec.latched_at.clear();
        for (k, sp) in rec.setpoints.iter_mut().enumerate() {
            sp.1 = (1e-3f64).min(0.2e-3 * k as f64);
        }
        let mut t = timeline_with(&l, 20.0, at_home, &[], &jam);
        recorded(&mut t, &rec);
        let found = check(&t, &l);
        assert!(found.violations.is_empty(), "{:?}", found.violations);
        assert_eq!(found.kinds["stick"].within_limit, 1);
    }

    #[test]
    fn a_jam_nobody_drives_has_nothing_to_detect() {
        let l = limits();
        let jam = [(
            5.0,
            InjectedFault::Slow {
                actuator: 8,
                scale: 0.3,
            },
        )];
        let mut t = timeline_with(&l, 20.0, at_home, &[], &jam);
        let mut rec = Recorded::link_up();
        rec.setpoints = (0..100).map(|k| (5.0 + 0.04 * f64::from(k), 0.0)).collect();
        recorded(&mut t, &rec);
        let found = check(&t, &l);
        assert!(found.violations.is_empty());
        assert_eq!(found.kinds["slow"].not_applicable, 1);
    }
}
