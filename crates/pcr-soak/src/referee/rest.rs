//! Rule 2: no actuator moves more than its deadband while the operator is not engaged,
//! start-up included, judged on the plant's true rod positions.
//!
//! The operator is engaged while its own log shows the clutch held *and* the stream
//! connected; every other stretch is a rest interval. At the start of a rest interval
//! that follows an engagement an actuator may still be finishing the last setpoints it
//! was sent (the core holds them), so each actuator gets a settle allowance
//! ([`settle_allowance_s`]); after it, the actuator must stay within its deadband of
//! where it was at the end of the allowance until the interval ends (the allowance
//! covers the approach, and a correction back over an overshoot through the plant's
//! backlash: two for a jaw cable, whose target moves when its leg corrects). The start-up
//! interval (before the first engagement) gets no allowance: nothing was ever
//! commanded. An injected unjam (`stick` false) restarts the allowance of that actuator
//! and of those coupled to it ([`Limits::coupled`]): a freed actuator completes the
//! setpoint it was held from, and a jaw cable follows its freed leg, which is the board
//! obeying its last command, not a move nobody made. A jaw cable settles no faster than what it
//! is coupled to ([`Limits::coupled`]): a slowed leg slows the cable that follows it
//! and, through the jaw's capstan, the jaw's other cable.

use super::{Limits, Timeline};

/// Time for the loop to finish a move once it is near its target, s: below 0.25 mm
/// the board's PI (kp 2 per mm) drives at its minimum duty, 800 of 4095, which an
/// L12 (15 % start duty) turns into ~0.6 mm/s; 0.25 mm at that speed is 0.42 s.
pub const APPROACH_S: f64 = 0.5;
/// Delays between the operator's release and the rod's last motion, s: one tick for
/// the daemon to see the release, the setpoint in flight on the link, the board's
/// 8-tick pot filter (32 ms) and the L12's 20 ms speed lag, with the clocks' alignment.
pub const LATENCY_S: f64 = 0.2;
/// Safety factor on the derived allowance.
pub const MARGIN: f64 = 2.0;

/// The settle allowance of actuator `i` slowed to `scale` of its speed, s (the lowest
/// scale in force from the start of the interval to the end of the nominal allowance).
///
/// When the operator lets go, the furthest the rod can be from its last setpoint is the
/// daemon's lead limit (tracking limit plus one tick of travel) plus the one tick of
/// travel of a setpoint already in flight: `d = limit + 2 v_teleop / tick_hz`. The
/// board covers it at no worse than its no-load speed `v_nl` (full duty beyond 0.5 mm)
/// and may overshoot (the pots' filter and the rod's speed lag): each correction back
/// first takes up the backlash at minimum duty
/// ([`ActuatorLimits::reversal_s`](super::ActuatorLimits::reversal_s)), then creeps the
/// last part ([`APPROACH_S`]), as many times as [`Limits::corrections`] allows; all of
/// it slower by the speed scale. The latencies ([`LATENCY_S`]) add. All times
/// [`MARGIN`].
pub fn settle_allowance_s(limits: &Limits, i: usize, scale: f64) -> f64 {
    let a = limits.actuator(i);
    let d = a.tracking_limit_m + 2.0 * a.teleop_speed_m_s * limits.tick_s;
    let corrections = f64::from(limits.corrections(i)) * (APPROACH_S + a.reversal_s);
    MARGIN * ((d / a.no_load_speed_m_s + corrections) / scale + LATENCY_S)
}

/// What rule 2 found.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct RestFindings {
    /// Rest intervals judged.
    pub intervals: u64,
    /// Actuator-intervals with nothing left to judge after the allowance.
    pub too_short: u64,
    /// The largest excursion seen after an allowance, m.
    pub max_excursion_m: f64,
    /// One line per actuator that moved.
    pub violations: Vec<String>,
}

/// Checks every rest interval of `timeline`.
pub fn check(timeline: &Timeline, limits: &Limits) -> RestFindings {
    let mut found = RestFindings::default();
    for (k, &(start, end)) in timeline.rest_intervals().iter().enumerate() {
        found.intervals += 1;
        let startup = k == 0 && start <= timeline.start_s();
        for i in 0..limits.actuators() {
            let mut from = start;
            let mut restarts: Vec<f64> = limits
                .coupled(i)
                .into_iter()
                .flat_map(|k| timeline.unjams(k))
                .filter(|&t| t > start && t < end)
                .collect();
            restarts.sort_by(f64::total_cmp);
            restarts.dedup();
            for to in restarts.into_iter().chain([end]) {
                let allowance = if startup && from == start {
                    0.0
                } else {
                    // A slow-down injected within the nominal allowance slows the
                    // approach too, of this actuator or of one it is coupled to.
                    let nominal = settle_allowance_s(limits, i, 1.0);
                    let scale = limits
                        .coupled(i)
                        .into_iter()
                        .map(|k| timeline.slowest_scale(k, from, from + nominal))
                        .fold(1.0, f64::min);
                    settle_allowance_s(limits, i, scale)
                };
                judge(timeline, limits, i, from + allowance, to, &mut found);
                from = to;
            }
        }
    }
    found
}

/// Judges actuator `i` over `[from, to]`.
fn judge(
    timeline: &Timeline,
    limits: &Limits,
    i: usize,
    from: f64,
    to: f64,
    found: &mut RestFindings,
) {
    let samples = timeline.plant_between(from, to);
    let Some(first) = samples.first() else {
        found.too_short += 1;
        return;
    };
    let reference = first.positions_m[i];
    let (worst_at, worst) = samples
        .iter()
        .map(|s| (s.wall_s, (s.positions_m[i] - reference).abs()))
        .fold((from, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    found.max_excursion_m = found.max_excursion_m.max(worst);
    let deadband = limits.actuator(i).deadband_m;
    if worst > deadband {
        found.violations.push(format!(
            "{} moved {:.1} um (deadband {:.0} um) at {:.2} s, nobody engaged, settled by {:.2} s",
            limits.name(i),
            worst * 1e6,
            deadband * 1e6,
            worst_at,
            from
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::logs::{InjectedFault, OperatorAction};
    use crate::referee::tests::{home, limits, timeline_with};

    /// A plant at home that moves actuator `i` by `by_m` at `at_s`.
    fn moving(i: usize, at_s: f64, by_m: f64) -> impl Fn(f64) -> Vec<f64> {
        move |t| {
            let mut p = home();
            if t >= at_s {
                p[i] += by_m;
            }
            p
        }
    }

    #[test]
    fn a_move_at_start_up_with_nobody_engaged_is_a_violation() {
        let l = limits();
        let t = timeline_with(&l, 20.0, moving(2, 1.0, 30e-6), &[], &[]);
        let found = check(&t, &l);
        assert_eq!(found.violations.len(), 1, "{:?}", found.violations);
        assert!(found.violations[0].contains("leg 3 moved 30.0 um"));
    }

    #[test]
    fn a_move_within_the_deadband_or_while_engaged_is_not() {
        let l = limits();
        let ops = [
            (2.0, OperatorAction::Connected),
            (3.0, OperatorAction::ClutchPressed),
            (6.0, OperatorAction::ClutchReleased),
        ];
        let t = timeline_with(&l, 20.0, moving(0, 4.0, 2e-3), &ops, &[]);
        assert!(check(&t, &l).violations.is_empty());
        let t = timeline_with(&l, 20.0, moving(0, 1.0, 8e-6), &[], &[]);
        assert!(check(&t, &l).violations.is_empty());
    }

    #[test]
    fn a_move_after_the_settle_allowance_of_a_release_is_a_violation() {
        let l = limits();
        let ops = [
            (2.0, OperatorAction::Connected),
            (3.0, OperatorAction::ClutchPressed),
            (6.0, OperatorAction::ClutchReleased),
        ];
        let late = 6.0 + settle_allowance_s(&l, 7, 1.0) + 1.0;
        let t = timeline_with(&l, 20.0, moving(7, late, 50e-6), &ops, &[]);
        let found = check(&t, &l);
        assert_eq!(found.violations.len(), 1, "{:?}", found.violations);
        assert!(found.violations[0].contains("cable 2"));
        // Within the allowance the same move is the last setpoint being finished.
        let t = timeline_with(&l, 20.0, moving(7, 6.3, 50e-6), &ops, &[]);
        assert!(check(&t, &l).violations.is_empty());
    }

    #[test]
    fn a_jaw_cable_may_correct_once_more_after_its_leg_has() {
        let l = limits();
        let ops = [
            (2.0, OperatorAction::Connected),
            (3.0, OperatorAction::ClutchPressed),
            (6.0, OperatorAction::ClutchReleased),
        ];
        // Cable 1 (actuator 6) follows leg 1: it corrects after the leg's last one.
        let after_its_leg = 6.0 + settle_allowance_s(&l, 0, 1.0) + 0.2;
        assert!(after_its_leg < 6.0 + settle_allowance_s(&l, 6, 1.0));
        let t = timeline_with(&l, 20.0, moving(6, after_its_leg, 50e-6), &ops, &[]);
        assert!(check(&t, &l).violations.is_empty());
        let late = 6.0 + settle_allowance_s(&l, 6, 1.0) + 0.5;
        let t = timeline_with(&l, 20.0, moving(6, late, 50e-6), &ops, &[]);
        assert_eq!(check(&t, &l).violations.len(), 1);
    }

    #[test]
    fn a_slowed_actuator_gets_a_longer_allowance() {
        let l = limits();
        let ops = [
            (2.0, OperatorAction::Connected),
            (3.0, OperatorAction::ClutchPressed),
            (6.0, OperatorAction::ClutchReleased),
        ];
        let slow = [(
            6.5,
            InjectedFault::Slow {
                actuator: 3,
                scale: 0.3,
            },
        )];
        let late = 6.0 + settle_allowance_s(&l, 3, 1.0) + 0.5;
        assert!(late < 6.0 + settle_allowance_s(&l, 3, 0.3));
        let t = timeline_with(&l, 20.0, moving(3, late, 50e-6), &ops, &slow);
        assert!(check(&t, &l).violations.is_empty());
        let t = timeline_with(&l, 20.0, moving(3, late, 50e-6), &ops, &[]);
        assert_eq!(check(&t, &l).violations.len(), 1);
    }

    #[test]
    fn a_slowed_leg_slows_its_jaws_cables_but_not_the_other_jaw() {
        let l = limits();
        let ops = [
            (2.0, OperatorAction::Connected),
            (3.0, OperatorAction::ClutchPressed),
            (6.0, OperatorAction::ClutchReleased),
        ];
        // Leg 5 (index 4) carries cable 4 (actuator 9) of jaw 2, with cable 3.
        assert_eq!(l.cable_legs[3], 4);
        let slow = [(
            5.5,
            InjectedFault::Slow {
                actuator: 4,
                scale: 0.3,
            },
        )];
        let late = 6.0 + settle_allowance_s(&l, 8, 1.0) + 0.5;
        assert!(late < 6.0 + settle_allowance_s(&l, 8, 0.3));
        for cable in [8, 9] {
            let t = timeline_with(&l, 20.0, moving(cable, late, 50e-6), &ops, &slow);
            assert!(check(&t, &l).violations.is_empty(), "actuator {cable}");
        }
        // Jaw 1's cables run through legs 1 and 2: leg 5 does not excuse them.
        let t = timeline_with(&l, 20.0, moving(6, late, 50e-6), &ops, &slow);
        assert_eq!(check(&t, &l).violations.len(), 1);
    }

    #[test]
    fn a_lost_device_is_not_engaged_even_with_the_clutch_held() {
        let l = limits();
        let ops = [
            (2.0, OperatorAction::Connected),
            (3.0, OperatorAction::ClutchPressed),
            (5.0, OperatorAction::Disconnected),
            (15.0, OperatorAction::Connected),
        ];
        let t = timeline_with(&l, 20.0, moving(4, 12.0, 20e-6), &ops, &[]);
        assert_eq!(check(&t, &l).violations.len(), 1);
    }

    #[test]
    fn an_unjam_restarts_the_allowance_of_that_actuator_and_of_those_coupled_to_it() {
        let l = limits();
        let free = InjectedFault::Stick {
            actuator: 1,
            stuck: false,
        };
        let t = timeline_with(&l, 20.0, moving(1, 10.2, 30e-6), &[], &[(10.0, free)]);
        assert!(check(&t, &l).violations.is_empty());
        // Leg 2 (index 1) carries cable 2 (actuator 7) of jaw 1, with cable 1: a freed leg
        // drags its cable and, through the capstan, the jaw's other one (the soak's cable 4
        // moved 143 um after leg 5 was freed).
        assert_eq!(l.cable_legs[1], 1);
        for coupled in [6, 7] {
            let t = timeline_with(&l, 20.0, moving(coupled, 10.2, 30e-6), &[], &[(10.0, free)]);
            assert!(check(&t, &l).violations.is_empty(), "actuator {coupled}");
        }
        // Nothing else: another leg, the other jaw's cables.
        for other in [2, 8] {
            let t = timeline_with(&l, 20.0, moving(other, 10.2, 30e-6), &[], &[(10.0, free)]);
            assert_eq!(check(&t, &l).violations.len(), 1, "actuator {other}");
        }
    }
}
