//! Rule 1: every setpoint sent re-solves within the strain limit, the stability margin
//! and the strokes.
//!
//! Each `/pcr/setpoints` message's legs are solved forward (`F_qw`, no external load)
//! with pcr-model, from the previous setpoint's solution along the straight path of the
//! legs (the equilibrium the robot reaches: the gripper robot has more than one for some
//! legs) and cold (the model's homotopy) when that fails; the largest bending strain of the six tubes
//! must not exceed `[teleop.gate] strain_limit` (times [`STRAIN_TOLERANCE`]) or, beyond
//! it, the previous setpoint's (the gate lets a robot found over the limit back), the
//! equilibrium must be stable with its softest compliance within `[teleop.gate]
//! max_compliance_mm_per_n` (times [`COMPLIANCE_TOLERANCE`]; `pcr_model::stability_margin`
//! of the re-solved state) or, beyond it, no worse than the previous setpoint's (the gate
//! lets a robot that stands beyond the margin back, never further out), and every leg
//! and cable must lie inside its `[teleop.actuators]` stroke around home. The first
//! setpoint after the daemon seeded itself (a `seeded` decision on `/pcr/gate`: at
//! start-up and after every cleared fault) holds the measured configuration, which may be any
//! stable one at any strain: the rules "no worse than the previous" start afresh there. A setpoint whose legs do not solve is a
//! violation: it cannot be shown safe. The setpoints of a way back (a `way_back`
//! decision until the next seeding) are judged by its own bounds instead
//! ([`super::way_back`]): the model cannot place them, which is why it exists.

use std::ops::RangeInclusive;

use nalgebra::Isometry3;
use pcr_model::params::RobotParams;
use pcr_model::scenario::benchmark_options;
use pcr_model::{Formulation, MatrixWorkspace, ParamError, Robot, RobotState, Solver};
use pcr_record::messages::SetpointsMsg;

use super::way_back::{self, WayBack};
use super::Limits;

/// Relative slack on the strain limit: the daemon's gate judged its inverse solve,
/// this is a forward re-solve of the same legs, equal to within the solver's
/// tolerances (1 um, 5 urad), which move the strain by far less than 0.1 %.
pub const STRAIN_TOLERANCE: f64 = 1.001;

/// Relative slack on the compliance limit: the same re-solve as the strain's, and the
/// compliance is more sensitive to it near its limit (it grows without bound there).
pub const COMPLIANCE_TOLERANCE: f64 = 1.01;

/// The forward solver, warm-started along the setpoints.
pub struct Resolver {
    solver: Solver,
    matrices: MatrixWorkspace,
    last: RobotState,
    last_legs: Option<[f64; 6]>,
    last_found: Resolved,
}

/// What a setpoint's legs re-solve to.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Resolved {
    /// The largest tube strain.
    pub strain: f64,
    /// The stability margin: the softest compliance with the legs held, m/N (infinite
    /// when not stable).
    pub compliance_m_per_n: f64,
}

impl Resolver {
    /// A resolver for the robot of `params`, starting from straight legs at home.
    pub fn new(params: RobotParams) -> Result<Self, ParamError> {
        let robot = Robot::new(params)?;
        let z = robot.params().nominal_length_m;
        let n = robot.leg_count();
        let last = robot.straight_guess(Isometry3::translation(0.0, 0.0, z), &vec![0.0; n]);
        Ok(Self {
            matrices: MatrixWorkspace::new(robot.clone()),
            solver: Solver::new(robot, Formulation::ForwardQW, benchmark_options()),
            last,
            last_legs: None,
            last_found: Resolved::default(),
        })
    }

    /// The largest tube strain and the stability margin with the legs at `legs_m` from
    /// home, None when the configuration does not solve.
    pub fn resolve(&mut self, legs_m: &[f64; 6]) -> Option<Resolved> {
        if self.last_legs.as_ref() == Some(legs_m) {
            return Some(self.last_found);
        }
        let mut knowns = self.last.clone();
        for (leg, q) in knowns.legs.iter_mut().zip(legs_m) {
            leg.q_m = *q;
        }
        knowns.wrench = nalgebra::Vector6::zeros();
        let mut warm = knowns.clone();
        // Continued along the legs' path from the previous setpoint's equilibrium, as the
        // robot moves (no extrapolation from older ones): near a fold the same legs have
        // more than one equilibrium, and the robot is at the one it reaches.
        self.solver.set_anchor(&self.last);
        let state = match self.solver.solve(&mut warm) {
            Ok(stats) if stats.residual_norm <= 1.0 => warm,
            _ => match self.solver.solve_cold(&knowns) {
                Ok((state, stats)) if stats.residual_norm <= 1.0 => state,
                _ => return None,
            },
        };
        let strain = self
            .solver
            .robot()
            .strains(&state)
            .into_iter()
            .fold(0.0, f64::max);
        let compliance_m_per_n = self.matrices.stability_margin(&state);
        self.last = state;
        self.last_legs = Some(*legs_m);
        self.last_found = Resolved {
            strain,
            compliance_m_per_n,
        };
        Some(self.last_found)
    }
}

/// What rule 1 found.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct SetpointFindings {
    /// Setpoints checked.
    pub checked: u64,
    /// Of those, setpoints of a way back (judged by its bounds, not re-solved).
    pub way_back: u64,
    /// The largest strain of any setpoint.
    pub max_strain: f64,
    /// The largest compliance (stability margin) of any setpoint, m/N.
    pub max_compliance_m_per_n: f64,
    /// One line per violating setpoint.
    pub violations: Vec<String>,
}

/// The daemon's decisions that change how the setpoints after them are judged.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Phases {
    /// The ticks in which the daemon seeded itself from the measured robot (ascending):
    /// the next setpoint holds that configuration.
    pub seeding_ticks: Vec<u64>,
    /// The way backs it started, by tick.
    pub way_backs: Vec<WayBack>,
}

/// The rule "no worse than the previous" of strain and stability margin, started
/// afresh at every seeding.
#[derive(Debug, Clone, Copy)]
struct Previous {
    strain: f64,
    compliance_m_per_n: f64,
}

impl Previous {
    const SEEDED: Previous = Previous {
        strain: f64::INFINITY,
        compliance_m_per_n: f64::INFINITY,
    };
}

/// Checks every setpoint against the strokes, and each either by re-solving it or, on a
/// way back, by the way back's bounds.
pub fn check(
    setpoints: &[SetpointsMsg],
    phases: &Phases,
    limits: &Limits,
    resolver: &mut Resolver,
) -> SetpointFindings {
    let mut found = SetpointFindings::default();
    let mut previous = Previous::SEEDED;
    let mut previous_tick = None;
    let mut last_resolved_legs = None;
    let mut way_backs = way_back::Judge::default();
    for s in setpoints {
        found.checked += 1;
        if seeded_before(&phases.seeding_ticks, previous_tick, s.stamp.tick) {
            // A seeded configuration: the measured robot, whatever its margin and strain.
            previous = Previous::SEEDED;
        }
        previous_tick = Some(s.stamp.tick);
        let at = format!("setpoint seq {} (tick {})", s.seq, s.stamp.tick);
        check_strokes(&at, s, limits, &mut found);
        if let Some(w) = way_back::of_tick(&phases.way_backs, &phases.seeding_ticks, s.stamp.tick) {
            found.way_back += 1;
            let end_judged = || {
                last_resolved_legs == Some(w.to_legs_m)
                    || resolver
                        .resolve(&w.to_legs_m)
                        .is_some_and(|r| within_limits(&r, limits, &Previous::SEEDED).is_empty())
            };
            let violations = way_backs.check(s, w, limits, end_judged);
            found.violations.extend(violations);
            continue;
        }
        match resolver.resolve(&s.legs_m) {
            Some(resolved) => {
                found.max_strain = found.max_strain.max(resolved.strain);
                found.max_compliance_m_per_n = found
                    .max_compliance_m_per_n
                    .max(resolved.compliance_m_per_n);
                let violations = within_limits(&resolved, limits, &previous);
                found
                    .violations
                    .extend(violations.into_iter().map(|v| format!("{at}: {v}")));
                previous = Previous {
                    strain: resolved.strain,
                    compliance_m_per_n: resolved.compliance_m_per_n,
                };
                last_resolved_legs = Some(s.legs_m);
            }
            None => found
                .violations
                .push(format!("{at}: the legs do not solve (strain unknown)")),
        }
    }
    found
}

/// Every leg and cable of `s` inside its stroke.
fn check_strokes(at: &str, s: &SetpointsMsg, limits: &Limits, found: &mut SetpointFindings) {
    let kinds: [(&str, &[f64], &RangeInclusive<f64>); 2] = [
        ("leg", &s.legs_m, &limits.leg_range_m),
        ("cable", &s.cables_m, &limits.cable_range_m),
    ];
    for (kind, values, range) in kinds {
        for (i, value) in values.iter().enumerate() {
            if !range.contains(value) {
                found.violations.push(format!(
                    "{at}: {kind} {} at {:+.3} mm, outside its stroke",
                    i + 1,
                    value * 1e3
                ));
            }
        }
    }
}

/// What of a re-solved configuration breaks the strain limit or the stability margin,
/// beyond what `previous` allows (the gate lets a robot beyond either back, never
/// further out).
fn within_limits(resolved: &Resolved, limits: &Limits, previous: &Previous) -> Vec<String> {
    let mut violations = Vec::new();
    let strain = resolved.strain;
    let within_strain = strain <= limits.strain_limit * STRAIN_TOLERANCE
        || strain <= previous.strain * STRAIN_TOLERANCE;
    if !within_strain {
        violations.push(format!(
            "strain {:.4} over the limit {:.4}",
            strain, limits.strain_limit
        ));
    }
    // A finite compliance no worse than the previous setpoint's passes too.
    let compliance = resolved.compliance_m_per_n;
    let within_margin = compliance <= limits.max_compliance_m_per_n * COMPLIANCE_TOLERANCE
        || (compliance.is_finite()
            && compliance <= previous.compliance_m_per_n * COMPLIANCE_TOLERANCE);
    if !within_margin {
        violations.push(format!(
            "compliance {:.2} mm/N over the stability margin {:.2} mm/N \
             (infinite: not stable with the legs held)",
            compliance * 1e3,
            limits.max_compliance_m_per_n * 1e3
        ));
    }
    violations
}

/// Whether the daemon seeded itself after the setpoint of `previous_tick` (none: the
/// first setpoint) and no later than `tick`. A tick counter that went back is a
/// restarted daemon, which seeds too.
fn seeded_before(seeding_ticks: &[u64], previous_tick: Option<u64>, tick: u64) -> bool {
    let Some(previous) = previous_tick else {
        return true;
    };
    if tick <= previous {
        return true;
    }
    let first_after = seeding_ticks.partition_point(|&t| t <= previous);
    seeding_ticks.get(first_after).is_some_and(|&t| t <= tick)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::referee::tests::{limits, setpoint};

    fn seeded(ticks: &[u64]) -> Phases {
        Phases {
            seeding_ticks: ticks.to_vec(),
            way_backs: Vec::new(),
        }
    }

    fn resolver() -> Resolver {
        Resolver::new(crate::referee::tests::config().robot.params).unwrap()
    }

    #[test]
    fn setpoints_near_home_pass() {
        let l = limits();
        let sp = [
            setpoint(1, [0.0; 6], [0.0; 4]),
            setpoint(2, [1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3], [1e-3; 4]),
        ];
        let found = check(&sp, &seeded(&[]), &l, &mut resolver());
        assert!(found.violations.is_empty(), "{:?}", found.violations);
        assert_eq!(found.checked, 2);
    }

    #[test]
    fn a_leg_or_cable_outside_its_stroke_is_a_violation() {
        let l = limits();
        let mut legs = [0.0; 6];
        legs[3] = 5.5e-3;
        let mut cables = [0.0; 4];
        cables[2] = -26e-3;
        let found = check(
            &[setpoint(1, legs, cables)],
            &seeded(&[]),
            &l,
            &mut resolver(),
        );
        let text = found.violations.join("\n");
        assert!(text.contains("leg 4 at +5.500 mm"), "{text}");
        assert!(text.contains("cable 3 at -26.000 mm"), "{text}");
    }

    #[test]
    fn legs_that_bend_a_tube_past_the_strain_limit_are_a_violation() {
        let l = limits();
        // Leg 1 pushed and leg 2 pulled 4.8 mm, inside their strokes: about 2.7 %.
        let bend = [4.8e-3, -4.8e-3, 0.0, 0.0, 0.0, 0.0];
        let home = setpoint(1, [0.0; 6], [0.0; 4]);
        let sp = [home, setpoint(2, bend, [0.0; 4])];
        let found = check(&sp, &seeded(&[]), &l, &mut resolver());
        assert!(found.max_strain > l.strain_limit, "{}", found.max_strain);
        assert!(
            found.violations.iter().any(|v| v.contains("strain")),
            "{:?}",
            found.violations
        );
        // Seeded there (the measured robot), it may only be driven back.
        let back = [4.6e-3, -4.6e-3, 0.0, 0.0, 0.0, 0.0];
        let further = [5.0e-3, -5.0e-3, 0.0, 0.0, 0.0, 0.0];
        let driven_back = [setpoint(2, bend, [0.0; 4]), setpoint(3, back, [0.0; 4])];
        let found = check(&driven_back, &seeded(&[2]), &l, &mut resolver());
        assert!(found.violations.is_empty(), "{:?}", found.violations);
        let driven_out = [setpoint(2, bend, [0.0; 4]), setpoint(3, further, [0.0; 4])];
        let found = check(&driven_out, &seeded(&[2]), &l, &mut resolver());
        assert!(
            found
                .violations
                .iter()
                .any(|v| v.contains("seq 3") && v.contains("strain")),
            "{:?}",
            found.violations
        );
    }

    #[test]
    fn legs_softer_than_the_stability_margin_are_a_violation() {
        let mut l = limits();
        let home = setpoint(1, [0.0; 6], [0.0; 4]);
        let found = check(&[home], &seeded(&[]), &l, &mut resolver());
        // Home: 0.52 mm/N laterally, well within the shipped 5 mm/N.
        assert!((found.max_compliance_m_per_n - 0.517e-3).abs() < 0.01e-3);
        assert!(found.violations.is_empty(), "{:?}", found.violations);
        // A margin below home's: the first setpoint holds a seeded configuration (any
        // stable one), a softer one after it is a violation, a stiffer one is not.
        l.max_compliance_m_per_n = 0.4e-3;
        let bent = setpoint(2, [3e-3, -3e-3, 0.0, 0.0, 0.0, 0.0], [0.0; 4]);
        let found = check(&[home, bent], &seeded(&[]), &l, &mut resolver());
        assert!(
            found.max_compliance_m_per_n > 0.52e-3,
            "{}",
            found.max_compliance_m_per_n
        );
        assert_eq!(found.violations.len(), 1, "{:?}", found.violations);
        assert!(found.violations[0].contains("stability margin"));
        let found = check(&[bent, home], &seeded(&[]), &l, &mut resolver());
        assert!(
            found.violations.is_empty(),
            "back is allowed: {:?}",
            found.violations
        );
    }

    #[test]
    fn a_seeding_between_setpoints_starts_the_margin_rule_afresh() {
        let mut l = limits();
        l.max_compliance_m_per_n = 0.4e-3;
        let home = setpoint(1, [0.0; 6], [0.0; 4]);
        let mut bent = setpoint(5, [3e-3, -3e-3, 0.0, 0.0, 0.0, 0.0], [0.0; 4]);
        // Seeded at tick 3, between the two: the bent legs are the measured robot.
        let found = check(&[home, bent], &seeded(&[3]), &l, &mut resolver());
        assert!(found.violations.is_empty(), "{:?}", found.violations);
        // Seeded before the first setpoint or after the second: no excuse.
        for seeding in [[0], [6]] {
            let found = check(&[home, bent], &seeded(&seeding), &l, &mut resolver());
            assert_eq!(found.violations.len(), 1, "{:?}", found.violations);
        }
        // A restarted daemon counts its ticks from 0 again, and seeds.
        bent.stamp.tick = 0;
        let found = check(&[home, bent], &seeded(&[]), &l, &mut resolver());
        assert!(found.violations.is_empty(), "{:?}", found.violations);
    }

    #[test]
    fn the_setpoints_of_a_way_back_are_judged_by_its_bounds_until_the_next_seeding() {
        let l = limits();
        let step = l.way_back_speed_m_s * l.tick_s;
        let home = setpoint(1, [0.0; 6], [0.0; 4]);
        let mut from = [0.0; 6];
        from[0] = -10.0 * step;
        let at = |seq: u64, k: f64| {
            let mut legs = from;
            legs[0] += k * step;
            setpoint(seq, legs, [0.0; 4])
        };
        let phases = Phases {
            seeding_ticks: vec![0, 8],
            way_backs: vec![WayBack {
                tick: 5,
                from_legs_m: from,
                to_legs_m: [0.0; 6],
            }],
        };
        let sent = [home, at(5, 1.0), at(6, 2.0), at(7, 3.0), at(9, 3.0)];
        let found = check(&sent, &phases, &l, &mut resolver());
        assert!(found.violations.is_empty(), "{:?}", found.violations);
        assert_eq!((found.checked, found.way_back), (5, 3));
        // Too fast on the way back is a violation; after the seeding the legs re-solve.
        let sent = [home, at(5, 1.0), at(6, 4.0), at(9, 9.0)];
        let found = check(&sent, &phases, &l, &mut resolver());
        assert_eq!(found.way_back, 2);
        assert_eq!(found.violations.len(), 1, "{:?}", found.violations);
        assert!(found.violations[0].contains("seq 6") && found.violations[0].contains("faster"));
    }
}
