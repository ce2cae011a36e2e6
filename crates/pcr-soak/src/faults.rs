//! A seeded random fault schedule for the emulated board, sans-IO: the whole plan of a
//! run follows from the seed and the run's length, so a seed replays it.
//!
//! Episodes start after [`WARM_UP_S`] (the daemon has connected) and are spaced
//! [`GAP_S`] apart once the previous one is over, so the daemon is judged on one
//! injected fault at a time: a board reset; an unplug with a replug after 1-4 s;
//! an actuator jammed for 3-8 s then freed; an actuator slowed to 30-60 % for 3-8 s
//! then restored; telemetry muted for 1.5-3 s then resumed. None is planned within
//! [`QUIET_END_S`] of the end.

use std::ops::Range;
use std::time::Duration;

use rand::{RngExt, SeedableRng};
use rand_xorshift::XorShiftRng;

use crate::logs::InjectedFault;

/// No fault before this, s: the daemon's start-up (reset grace, handshake) is over.
pub const WARM_UP_S: f64 = 8.0;
/// Pause after one episode ends before the next starts, s.
pub const GAP_S: Range<f64> = 4.0..10.0;
/// Nothing is planned to start within this of the end of the run, s.
pub const QUIET_END_S: f64 = 10.0;
/// Actuators on the board (legs 0-5, cables 6-9).
pub const ACTUATORS: usize = 10;
/// Slowest a slowed actuator gets (fraction of nominal speed).
pub const MIN_SLOW_SCALE: f64 = 0.3;

/// One planned injection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planned {
    /// When, s since the run started.
    pub at_s: f64,
    /// What.
    pub fault: InjectedFault,
}

/// The plan of a run of `duration_s` seconds on `seed`, in time order.
pub fn schedule(seed: u64, duration_s: f64) -> Vec<Planned> {
    let mut rng = XorShiftRng::seed_from_u64(seed ^ 0x6661_756c_7473);
    let mut plan = Vec::new();
    let mut at_s = WARM_UP_S + rng.random_range(0.0..2.0);
    while at_s + QUIET_END_S <= duration_s {
        let end_s = episode(&mut rng, at_s, &mut plan);
        at_s = end_s + rng.random_range(GAP_S);
    }
    plan
}

/// Plans one episode starting at `at_s`; when it is over.
fn episode(rng: &mut XorShiftRng, at_s: f64, plan: &mut Vec<Planned>) -> f64 {
    let mut add = |at_s: f64, fault| plan.push(Planned { at_s, fault });
    match rng.random_range(0..5u8) {
        0 => {
            add(at_s, InjectedFault::Reset);
            at_s
        }
        1 => {
            let replug_after_s = rng.random_range(1.0..4.0);
            add(at_s, InjectedFault::Unplug { replug_after_s });
            at_s + replug_after_s
        }
        2 => {
            let actuator = rng.random_range(0..ACTUATORS);
            let end_s = at_s + rng.random_range(3.0..8.0);
            add(
                at_s,
                InjectedFault::Stick {
                    actuator,
                    stuck: true,
                },
            );
            add(
                end_s,
                InjectedFault::Stick {
                    actuator,
                    stuck: false,
                },
            );
            end_s
        }
        3 => {
            let actuator = rng.random_range(0..ACTUATORS);
            let scale = rng.random_range(MIN_SLOW_SCALE..0.6);
            let end_s = at_s + rng.random_range(3.0..8.0);
            add(at_s, InjectedFault::Slow { actuator, scale });
            add(
                end_s,
                InjectedFault::Slow {
                    actuator,
                    scale: 1.0,
                },
            );
            end_s
        }
        _ => {
            let end_s = at_s + rng.random_range(1.5..3.0);
            add(at_s, InjectedFault::MuteTelemetry { muted: true });
            add(end_s, InjectedFault::MuteTelemetry { muted: false });
            end_s
        }
    }
}

/// The emulator command that injects `fault`.
pub fn command(fault: InjectedFault) -> pcr_board::Command {
    match fault {
        InjectedFault::Reset => pcr_board::Command::Reset,
        InjectedFault::Unplug { replug_after_s } => pcr_board::Command::Unplug {
            replug_after: Some(Duration::from_secs_f64(replug_after_s)),
        },
        InjectedFault::Stick { actuator, stuck } => pcr_board::Command::Stick(actuator, stuck),
        InjectedFault::Slow { actuator, scale } => pcr_board::Command::Slow(actuator, scale),
        InjectedFault::MuteTelemetry { muted } => pcr_board::Command::MuteTelemetry(muted),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_replays_the_same_schedule_and_another_seed_does_not() {
        assert_eq!(schedule(5, 600.0), schedule(5, 600.0));
        assert_ne!(schedule(5, 600.0), schedule(6, 600.0));
    }

    #[test]
    fn episodes_do_not_overlap_and_keep_clear_of_start_and_end() {
        let plan = schedule(9, 3600.0);
        assert!(plan.windows(2).all(|w| w[0].at_s <= w[1].at_s));
        assert!(plan.first().unwrap().at_s >= WARM_UP_S);
        // Every fault that is switched on is switched off before the next one starts.
        let mut open: Option<InjectedFault> = None;
        for p in &plan {
            match p.fault {
                InjectedFault::Stick { stuck: false, .. }
                | InjectedFault::Slow { scale: 1.0, .. }
                | InjectedFault::MuteTelemetry { muted: false } => {
                    assert!(open.take().is_some(), "{p:?} closes nothing");
                }
                f => {
                    assert!(open.is_none(), "{p:?} overlaps {open:?}");
                    if !matches!(f, InjectedFault::Reset | InjectedFault::Unplug { .. }) {
                        open = Some(f);
                    }
                }
            }
        }
        assert!(open.is_none());
        let starts = plan
            .iter()
            .filter(|p| matches!(p.fault, InjectedFault::Reset | InjectedFault::Unplug { .. }));
        assert!(starts.clone().all(|p| p.at_s + QUIET_END_S <= 3600.0));
    }

    #[test]
    fn an_hour_has_every_kind_many_times() {
        let plan = schedule(1, 3600.0);
        let kind = |f: &dyn Fn(&InjectedFault) -> bool| plan.iter().filter(|p| f(&p.fault)).count();
        assert!(kind(&|f| *f == InjectedFault::Reset) > 20);
        assert!(kind(&|f| matches!(f, InjectedFault::Unplug { .. })) > 20);
        assert!(kind(&|f| matches!(f, InjectedFault::Stick { stuck: true, .. })) > 20);
        assert!(kind(&|f| matches!(f, InjectedFault::Slow { scale, .. } if *scale < 1.0)) > 20);
        assert!(kind(&|f| *f == InjectedFault::MuteTelemetry { muted: true }) > 20);
    }
}
