//! The safety gate: the checks a solution must pass before its setpoints may be sent.
//!
//! A candidate passes when the solve converged, every number is finite, the maximum
//! strain in every tube is at most `strain_limit` (seed Sec. 3.8.3: 2.5 %, a margin
//! below NiTi's 6-8 % recoverable strain), the equilibrium with the actuators held is
//! stable with a margin (its softest compliance at most `max_compliance_mm_per_n`: no
//! elastic snap-through, seed Sec. 3.7.4), every leg and cable actuator stays inside
//! its stroke, no actuator moves further from its last setpoint than an L12 travels in
//! one tick, and none is commanded further from its measured position than its
//! tracking limit plus that tick of travel (so a lagging actuator faults on tracking
//! instead of being dragged, and no command runs away from where the robot really is).
//! Operator engagement and fresh telemetry are the state machine's part of the gate:
//! without them no candidate is ever formed.

use serde::Serialize;

use crate::board::{Range, CABLES};
use crate::gripper::JawLimit;
use crate::ik::{IkOutcome, IkStatus, LEGS};
use crate::settings::{ActuatorSettings, GateSettings};

/// Everything a candidate is checked against, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest allowed tube strain.
    pub strain_limit: f64,
    /// Largest allowed end-effector compliance with the actuators held, m/N.
    pub max_compliance_m_per_n: f64,
    /// Allowed leg displacement from home, m.
    pub leg_range: Range,
    /// Allowed cable actuator displacement from home, m.
    pub cable_range: Range,
    /// Largest leg move per tick, m.
    pub leg_step_m: f64,
    /// Largest cable move per tick, m.
    pub cable_step_m: f64,
    /// Largest distance between a leg command and the leg's measured position, m.
    pub leg_lead_m: f64,
    /// Largest distance between a cable command and the cable's measured position, m.
    pub cable_lead_m: f64,
}

/// How far an actuator may lag its command before it counts as a tracking error, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingLimits {
    /// Legs.
    pub leg_m: f64,
    /// Cable actuators.
    pub cable_m: f64,
}

/// Actuator positions, m from home: what was commanded or what was measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Positions {
    /// Legs (the solver's `q`).
    pub legs_m: [f64; LEGS],
    /// Cable actuators.
    pub cables_m: [f64; CABLES],
}

/// What a candidate's steps are measured against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReference {
    /// The setpoints last sent.
    pub commanded: Positions,
    /// The positions the board last measured.
    pub measured: Positions,
    /// The stability margin of the pose the step starts from (its softest compliance,
    /// m/N): a candidate beyond the margin passes when it is better than this, so a
    /// robot that stands beyond it (measured a hair over where the gate parked it, or
    /// started there) can be driven back, never further out. Infinite at start-up: any
    /// stable configuration may be taken as the commanded one.
    pub compliance_m_per_n: f64,
    /// The largest tube strain of the pose the step starts from: beyond the strain limit a
    /// candidate passes when its largest strain is lower than this, so a robot that stands
    /// over the limit (a jammed leg left it there, measured after a fault) can be driven
    /// back, never further out. Infinite at start-up: the measured robot is where it is.
    pub max_strain: f64,
}

impl Limits {
    /// The limits for actuators ticked at `tick_hz` whose tracking errors latch a
    /// fault beyond `tracking`: a command may lead the measured position by the
    /// tracking limit plus one tick of travel, so a lagging actuator exceeds its
    /// tracking limit (and faults) before the gate stops commanding it further.
    pub fn new(
        gate: &GateSettings,
        actuators: &ActuatorSettings,
        tick_hz: f64,
        tracking: TrackingLimits,
    ) -> Self {
        let leg_step_m = actuators.leg_speed_mm_s * 1e-3 / tick_hz;
        let cable_step_m = actuators.cable_speed_mm_s * 1e-3 / tick_hz;
        Self {
            strain_limit: gate.strain_limit,
            max_compliance_m_per_n: gate.max_compliance_mm_per_n * 1e-3,
            leg_range: actuators.leg_range(),
            cable_range: actuators.cable_range(),
            leg_step_m,
            cable_step_m,
            leg_lead_m: tracking.leg_m + leg_step_m,
            cable_lead_m: tracking.cable_m + cable_step_m,
        }
    }
}

/// Why a candidate was not commanded (the first check it failed).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    /// The solver did not converge.
    NotConverged(IkStatus),
    /// A setpoint or strain is NaN or infinite.
    NonFinite,
    /// A tube would exceed the strain limit.
    StrainLimit {
        /// Tube index.
        tube: usize,
        /// Its maximum strain.
        strain: f64,
    },
    /// The equilibrium would be too close to losing its stability, or past it.
    Unstable {
        /// Its softest compliance with the actuators held, m/N; infinite when it is
        /// not stable at all.
        compliance_m_per_n: f64,
    },
    /// A leg would leave its stroke.
    LegStroke {
        /// Leg index.
        leg: usize,
        /// The displacement asked, m.
        q_m: f64,
    },
    /// A cable actuator would leave its stroke.
    CableStroke {
        /// Cable index.
        cable: usize,
        /// The displacement asked, m.
        position_m: f64,
    },
    /// A leg would move further than it can in one tick.
    LegStep {
        /// Leg index.
        leg: usize,
        /// The move asked, m.
        step_m: f64,
    },
    /// A cable actuator would move further than it can in one tick.
    CableStep {
        /// Cable index.
        cable: usize,
        /// The move asked, m.
        step_m: f64,
    },
    /// A leg would be commanded further from its measured position than it may lag.
    LegLead {
        /// Leg index.
        leg: usize,
        /// Command minus measured position, m.
        lead_m: f64,
    },
    /// A cable actuator would be commanded further from its measured position than it
    /// may lag.
    CableLead {
        /// Cable index.
        cable: usize,
        /// Command minus measured position, m.
        lead_m: f64,
    },
    /// The jaws measured at start-up lie outside their virtual limits.
    JawOutside {
        /// Jaw index, 0 or 1.
        jaw: usize,
        /// The limit.
        limit: JawLimit,
    },
    /// The solver's answer did not come back within the tick's deadline.
    DeadlineMissed,
}

/// Checks a solved candidate with its cable positions against the limits, relative to
/// the previous setpoints and the measured positions.
pub fn check_solution(
    limits: &Limits,
    outcome: &IkOutcome,
    cables_m: &[f64; CABLES],
    reference: &StepReference,
) -> Result<(), Rejection> {
    if outcome.status != IkStatus::Converged {
        return Err(Rejection::NotConverged(outcome.status));
    }
    let numbers = outcome
        .q_m
        .iter()
        .chain(&outcome.max_strain)
        .chain(cables_m);
    if !numbers.into_iter().all(|v| v.is_finite()) {
        return Err(Rejection::NonFinite);
    }
    // Beyond the limit only a lower worst strain passes (NaN was refused above).
    let worst = outcome.worst_strain();
    if worst > limits.strain_limit && worst >= reference.max_strain {
        let (tube, strain) =
            first(&outcome.max_strain, |s| s > limits.strain_limit).unwrap_or((0, worst));
        return Err(Rejection::StrainLimit { tube, strain });
    }
    // Written so that NaN fails too; beyond the margin only a finite improvement passes.
    let c = outcome.compliance_m_per_n;
    let within_margin =
        c <= limits.max_compliance_m_per_n || (c.is_finite() && c < reference.compliance_m_per_n);
    if !within_margin {
        return Err(Rejection::Unstable {
            compliance_m_per_n: outcome.compliance_m_per_n,
        });
    }
    if let Some((leg, q_m)) = first(&outcome.q_m, |q| !limits.leg_range.contains(q)) {
        return Err(Rejection::LegStroke { leg, q_m });
    }
    let leg_steps = difference(&outcome.q_m, &reference.commanded.legs_m);
    if let Some((leg, step_m)) = first(&leg_steps, |d| d.abs() > limits.leg_step_m) {
        return Err(Rejection::LegStep { leg, step_m });
    }
    let leads = difference(&outcome.q_m, &reference.measured.legs_m);
    if let Some((leg, lead_m)) = first(&leads, |d| d.is_nan() || d.abs() > limits.leg_lead_m) {
        return Err(Rejection::LegLead { leg, lead_m });
    }
    check_cables(limits, cables_m, reference)
}

/// Checks cable positions alone: inside stroke, within one tick's travel of the last
/// command and within the allowed lead of the measured positions.
pub fn check_cables(
    limits: &Limits,
    cables_m: &[f64; CABLES],
    reference: &StepReference,
) -> Result<(), Rejection> {
    if let Some((cable, position_m)) = first(cables_m, |c| !limits.cable_range.contains(c)) {
        return Err(Rejection::CableStroke { cable, position_m });
    }
    let steps = difference(cables_m, &reference.commanded.cables_m);
    if let Some((cable, step_m)) = first(&steps, |d| d.abs() > limits.cable_step_m) {
        return Err(Rejection::CableStep { cable, step_m });
    }
    let leads = difference(cables_m, &reference.measured.cables_m);
    match first(&leads, |d| d.is_nan() || d.abs() > limits.cable_lead_m) {
        Some((cable, lead_m)) => Err(Rejection::CableLead { cable, lead_m }),
        None => Ok(()),
    }
}

fn first(values: &[f64], bad: impl Fn(f64) -> bool) -> Option<(usize, f64)> {
    values.iter().copied().enumerate().find(|(_, v)| bad(*v))
}

fn difference<const N: usize>(a: &[f64; N], b: &[f64; N]) -> [f64; N] {
    std::array::from_fn(|i| a[i] - b[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        let tracking = TrackingLimits {
            leg_m: 0.001,
            cable_m: 0.002,
        };
        Limits::new(
            &GateSettings::default(),
            &ActuatorSettings::default(),
            25.0,
            tracking,
        )
    }

    fn at(legs_m: [f64; LEGS], cables_m: [f64; CABLES]) -> Positions {
        Positions { legs_m, cables_m }
    }

    fn from(legs_m: [f64; LEGS], cables_m: [f64; CABLES]) -> StepReference {
        StepReference {
            commanded: at(legs_m, cables_m),
            measured: at(legs_m, cables_m),
            compliance_m_per_n: 0.0005,
            max_strain: 0.01,
        }
    }

    fn outcome(q: [f64; LEGS], strain: f64) -> IkOutcome {
        IkOutcome {
            status: IkStatus::Converged,
            q_m: q,
            tau_n: [0.0; LEGS],
            max_strain: [strain; LEGS],
            compliance_m_per_n: 0.0005,
            iterations: 3,
            model_error: None,
        }
    }

    fn check(o: &IkOutcome) -> Result<(), Rejection> {
        check_solution(
            &limits(),
            o,
            &[0.0; CABLES],
            &from([0.0; LEGS], [0.0; CABLES]),
        )
    }

    #[test]
    fn beyond_the_stability_margin_a_step_back_passes_and_a_step_further_out_does_not() {
        let mut o = outcome([0.0; LEGS], 0.01);
        let mut reference = from([0.0; LEGS], [0.0; CABLES]);
        reference.compliance_m_per_n = 0.006;
        let check =
            |o: &IkOutcome, r: &StepReference| check_solution(&limits(), o, &[0.0; CABLES], r);
        o.compliance_m_per_n = 0.0055;
        assert_eq!(check(&o, &reference), Ok(()), "back towards the margin");
        for worse in [0.0061, f64::INFINITY, f64::NAN] {
            o.compliance_m_per_n = worse;
            assert!(matches!(
                check(&o, &reference),
                Err(Rejection::Unstable { .. })
            ));
        }
        // At start-up (an infinite reference) any stable configuration passes.
        reference.compliance_m_per_n = f64::INFINITY;
        o.compliance_m_per_n = 0.02;
        assert_eq!(check(&o, &reference), Ok(()));
        o.compliance_m_per_n = f64::INFINITY;
        assert!(check(&o, &reference).is_err(), "an unstable one does not");
    }

    #[test]
    fn beyond_the_strain_limit_a_step_back_passes_and_a_step_further_out_does_not() {
        let limit = limits().strain_limit;
        let mut reference = from([0.0; LEGS], [0.0; CABLES]);
        let check =
            |o: &IkOutcome, r: &StepReference| check_solution(&limits(), o, &[0.0; CABLES], r);
        // From within the limit, nothing over it passes.
        let over = outcome([0.0; LEGS], limit * 1.01);
        assert!(matches!(
            check(&over, &reference),
            Err(Rejection::StrainLimit { .. })
        ));
        // From a pose at 1.02 x the limit: lower passes, equal or higher does not.
        reference.max_strain = limit * 1.02;
        assert_eq!(check(&over, &reference), Ok(()), "back towards the limit");
        for worse in [1.02, 1.03] {
            let o = outcome([0.0; LEGS], limit * worse);
            assert!(matches!(
                check(&o, &reference),
                Err(Rejection::StrainLimit { .. })
            ));
        }
        let mut mixed = outcome([0.0; LEGS], limit * 0.5);
        mixed.max_strain[3] = limit * 1.03;
        assert!(
            matches!(
                check(&mixed, &reference),
                Err(Rejection::StrainLimit { tube: 3, .. })
            ),
            "the worst tube decides"
        );
    }

    #[test]
    fn a_pose_near_or_past_a_snap_through_is_refused() {
        let mut o = outcome([0.0; LEGS], 0.01);
        assert_eq!(limits().max_compliance_m_per_n, 0.005);
        o.compliance_m_per_n = 0.005;
        assert_eq!(check(&o), Ok(()), "the limit itself passes");
        for compliance_m_per_n in [0.0051, f64::INFINITY, f64::NAN] {
            o.compliance_m_per_n = compliance_m_per_n;
            assert!(
                matches!(check(&o), Err(Rejection::Unstable { .. })),
                "{compliance_m_per_n}"
            );
        }
    }

    #[test]
    fn the_defaults_are_the_seed_and_hardware_numbers() {
        let l = limits();
        assert_eq!(l.strain_limit, 0.025);
        assert_eq!(
            l.leg_range,
            Range {
                min: -0.005,
                max: 0.005
            }
        );
        assert_eq!(
            l.cable_range,
            Range {
                min: -0.025,
                max: 0.025
            }
        );
        assert!((l.leg_step_m - 0.0002).abs() < 1e-15);
    }

    #[test]
    fn each_check_rejects_with_its_reason() {
        assert_eq!(check(&outcome([0.0001; LEGS], 0.02)), Ok(()));
        assert_eq!(
            check(&outcome([0.0; LEGS], 0.02501)),
            Err(Rejection::StrainLimit {
                tube: 0,
                strain: 0.02501
            })
        );
        let mut o = outcome([0.0; LEGS], 0.01);
        o.status = IkStatus::NotConverged;
        assert_eq!(
            check(&o),
            Err(Rejection::NotConverged(IkStatus::NotConverged))
        );
        o = outcome([0.0; LEGS], 0.01);
        o.q_m[2] = f64::NAN;
        assert_eq!(check(&o), Err(Rejection::NonFinite));
        o = outcome([0.0; LEGS], 0.01);
        o.q_m[4] = 0.00021;
        assert_eq!(
            check(&o),
            Err(Rejection::LegStep {
                leg: 4,
                step_m: 0.00021
            })
        );
        let far = check_solution(
            &limits(),
            &outcome([0.0051; LEGS], 0.01),
            &[0.0; CABLES],
            &from([0.005; LEGS], [0.0; CABLES]),
        );
        assert_eq!(
            far,
            Err(Rejection::LegStroke {
                leg: 0,
                q_m: 0.0051
            })
        );
        assert_eq!(
            check_cables(
                &limits(),
                &[0.0, 0.0, 0.0251, 0.0],
                &from([0.0; LEGS], [0.0, 0.0, 0.025, 0.0])
            ),
            Err(Rejection::CableStroke {
                cable: 2,
                position_m: 0.0251
            })
        );
        assert_eq!(
            check_cables(
                &limits(),
                &[0.0, -0.0003, 0.0, 0.0],
                &from([0.0; LEGS], [0.0; CABLES])
            ),
            Err(Rejection::CableStep {
                cable: 1,
                step_m: -0.0003
            })
        );
    }

    #[test]
    fn a_command_may_lead_the_measured_position_by_the_tracking_limit_and_a_step() {
        let l = limits();
        assert!((l.leg_lead_m - 0.0012).abs() < 1e-15);
        assert!((l.cable_lead_m - 0.0022).abs() < 1e-15);
        // Every leg commanded at 1.05 mm and asked 0.1 mm further (within one tick of
        // travel); leg 2 lags at -0.1 mm, 1.25 mm behind the new command.
        let q = [0.00115; LEGS];
        let mut lagging = from([0.00105; LEGS], [0.0; CABLES]);
        lagging.measured.legs_m = q;
        lagging.measured.legs_m[2] = -0.0001;
        assert_eq!(
            check_solution(&l, &outcome(q, 0.01), &[0.0; CABLES], &lagging),
            Err(Rejection::LegLead {
                leg: 2,
                lead_m: 0.00125
            })
        );
        lagging.measured.legs_m[2] = 0.0;
        assert_eq!(
            check_solution(&l, &outcome(q, 0.01), &[0.0; CABLES], &lagging),
            Ok(())
        );
        let mut cables = from([0.0; LEGS], [0.0; CABLES]);
        cables.measured.cables_m[3] = f64::NAN;
        assert!(matches!(
            check_cables(&l, &[0.0; CABLES], &cables),
            Err(Rejection::CableLead { cable: 3, .. })
        ));
    }
}
