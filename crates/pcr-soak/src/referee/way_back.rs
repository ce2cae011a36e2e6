//! Rule 1 for the setpoints of a way back: the one motion the model does not place.
//!
//! After a refused start the operator holding the deadman drives the legs along the
//! straight line from where they were measured to the last configuration the gate
//! passed (a `way_back` decision on `/pcr/gate` names both ends). Its setpoints, from
//! that tick to the next `seeded` decision or the next way back, cannot re-solve (the
//! model found no equilibrium there: that is why the start was refused), so they are
//! judged by the bounds of the way back instead: its end is a configuration this
//! referee judged (the last setpoint sent before it) or re-solves within the limits
//! itself; its start is within `[teleop] way_back_max_mm` of its end; every setpoint lies
//! on the line, never back and never beyond its end; and none is further than
//! `[teleop] way_back_speed_mm_s` over one tick from the one before (its first, from the
//! measured start). That the deadman was held is rule 2's: the plant moving while the
//! operator is not engaged is a violation there.

use pcr_record::messages::{GateDecision, GateMsg, SetpointsMsg};

use super::Limits;

/// Legs on the robot.
const LEGS: usize = 6;

/// Slack on positions along and off the line, m: the setpoints are the line's to
/// rounding.
const ON_LINE_TOLERANCE_M: f64 = 1e-9;

/// A way back the daemon started.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WayBack {
    /// The tick it started in (its first setpoint's).
    pub tick: u64,
    /// The measured legs it started from, m.
    pub from_legs_m: [f64; LEGS],
    /// The legs it goes to, m.
    pub to_legs_m: [f64; LEGS],
}

/// The way backs of `gate`, by tick.
pub fn way_backs(gate: &[GateMsg]) -> Vec<WayBack> {
    let mut found: Vec<WayBack> = gate
        .iter()
        .filter_map(|g| match g.decision {
            GateDecision::WayBack {
                from_legs_m,
                to_legs_m,
            } => Some(WayBack {
                tick: g.stamp.tick,
                from_legs_m,
                to_legs_m,
            }),
            _ => None,
        })
        .collect();
    found.sort_by_key(|w| w.tick);
    found
}

/// The way back a setpoint of `tick` belongs to: the latest started no later than it
/// with no seeding since (`seeding_ticks` ascending).
pub fn of_tick<'a>(
    way_backs: &'a [WayBack],
    seeding_ticks: &[u64],
    tick: u64,
) -> Option<&'a WayBack> {
    let started = way_backs.partition_point(|w| w.tick <= tick);
    let way_back = way_backs.get(started.checked_sub(1)?)?;
    let seeded_since = seeding_ticks
        .iter()
        .any(|&t| t >= way_back.tick && t <= tick);
    (!seeded_since).then_some(way_back)
}

/// Where `legs` lies on the way back (0 at its start, 1 at its end) and its largest
/// distance off the line, m.
fn along(way_back: &WayBack, legs: &[f64; LEGS]) -> (f64, f64) {
    let (from, to) = (&way_back.from_legs_m, &way_back.to_legs_m);
    let d: [f64; LEGS] = std::array::from_fn(|i| to[i] - from[i]);
    let length2: f64 = d.iter().map(|x| x * x).sum();
    if length2 == 0.0 {
        return (1.0, farthest(legs, to));
    }
    let t = (0..LEGS).map(|i| (legs[i] - from[i]) * d[i]).sum::<f64>() / length2;
    let off = (0..LEGS)
        .map(|i| (legs[i] - from[i] - t * d[i]).abs())
        .fold(0.0, f64::max);
    (t, off)
}

/// The largest leg difference, m.
fn farthest(a: &[f64; LEGS], b: &[f64; LEGS]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Judges the setpoints of way backs in the order sent.
#[derive(Debug, Default)]
pub struct Judge {
    /// The way back under way (its start tick), how far along it is, and its last legs.
    current: Option<(u64, f64, [f64; LEGS])>,
}

impl Judge {
    /// The violations of setpoint `s` of `way_back`; `end_judged` tells whether its end
    /// is a configuration already judged (the last setpoint sent before it, or one that
    /// re-solves within the limits now).
    pub fn check(
        &mut self,
        s: &SetpointsMsg,
        way_back: &WayBack,
        limits: &Limits,
        end_judged: impl FnOnce() -> bool,
    ) -> Vec<String> {
        let at = format!("way-back setpoint seq {} (tick {})", s.seq, s.stamp.tick);
        let mut violations = Vec::new();
        let (reached, previous) = match self.current {
            Some((tick, reached, previous)) if tick == way_back.tick => (reached, previous),
            _ => {
                let length = farthest(&way_back.from_legs_m, &way_back.to_legs_m);
                if length > limits.way_back_max_m + ON_LINE_TOLERANCE_M {
                    violations.push(format!(
                        "{at}: starts {:.3} mm from its end, beyond way_back_max_mm",
                        length * 1e3
                    ));
                }
                if !end_judged() {
                    violations.push(format!(
                        "{at}: ends on legs that were never sent and do not re-solve in limits"
                    ));
                }
                (0.0, way_back.from_legs_m)
            }
        };
        let (t, off) = along(way_back, &s.legs_m);
        let tolerance = ON_LINE_TOLERANCE_M / farthest(&way_back.from_legs_m, &way_back.to_legs_m);
        if off > ON_LINE_TOLERANCE_M {
            violations.push(format!("{at}: {:.3} um off its line", off * 1e6));
        }
        if t < reached - tolerance || t > 1.0 + tolerance {
            violations.push(format!(
                "{at}: at {t:.4} of its line after {reached:.4} (back, or beyond its end)"
            ));
        }
        let step = farthest(&s.legs_m, &previous);
        let allowed = limits.way_back_speed_m_s * limits.tick_s;
        if step > allowed + ON_LINE_TOLERANCE_M {
            violations.push(format!(
                "{at}: a leg moved {:.1} um in a tick, faster than way_back_speed_mm_s ({:.1} um)",
                step * 1e6,
                allowed * 1e6
            ));
        }
        self.current = Some((way_back.tick, t.max(reached), s.legs_m));
        violations
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::referee::tests::{limits, setpoint};

    fn way_back() -> WayBack {
        let mut to = [0.0; LEGS];
        to[0] = 1.0e-3;
        WayBack {
            tick: 10,
            from_legs_m: [0.0; LEGS],
            to_legs_m: to,
        }
    }

    fn leg0(seq: u64, q: f64) -> SetpointsMsg {
        let mut legs = [0.0; LEGS];
        legs[0] = q;
        setpoint(seq, legs, [0.0; 4])
    }

    #[test]
    fn a_way_back_belongs_to_its_ticks_until_the_next_seeding() {
        let w = [way_back()];
        assert_eq!(of_tick(&w, &[3], 9), None);
        assert_eq!(of_tick(&w, &[3], 10), Some(&w[0]));
        assert_eq!(of_tick(&w, &[3, 40], 39), Some(&w[0]));
        assert_eq!(of_tick(&w, &[3, 40], 41), None);
    }

    #[test]
    fn a_slow_way_back_along_its_line_passes_and_anything_else_is_named() {
        let l = limits();
        let step = l.way_back_speed_m_s * l.tick_s;
        let w = way_back();
        let mut judge = Judge::default();
        for k in 1..=5 {
            let v = judge.check(&leg0(9 + k, k as f64 * step), &w, &l, || true);
            assert!(v.is_empty(), "{v:?}");
        }
        let too_fast = judge.check(&leg0(15, 5.0 * step + 2.0 * step), &w, &l, || true);
        assert!(too_fast[0].contains("faster"), "{too_fast:?}");
        let back = judge.check(&leg0(16, 6.0 * step), &w, &l, || true);
        assert!(back[0].contains("back, or beyond"), "{back:?}");
        let mut off = leg0(17, 7.0 * step);
        off.legs_m[3] = 1e-6;
        assert!(judge.check(&off, &w, &l, || true)[0].contains("off its line"));

        let mut long = w;
        long.tick = 30;
        long.to_legs_m[0] = l.way_back_max_m + 1e-4;
        let v = Judge::default().check(&leg0(30, step), &long, &l, || false);
        assert!(
            v.iter().any(|v| v.contains("beyond way_back_max_mm")),
            "{v:?}"
        );
        assert!(v.iter().any(|v| v.contains("never sent")), "{v:?}");
        let mut beyond = Judge::default();
        beyond.check(&leg0(10, step), &w, &l, || true);
        assert!(beyond.check(&leg0(11, 1.0e-3 + step), &w, &l, || true)[0].contains("beyond"));
    }
}
