//! What the operator reads: states, faults and rejections in words, millimetres and
//! degrees, with legs, cables, tubes and jaws numbered from 1 as in the seed's figures
//! (code and arrays count from 0).

use std::fmt;

use crate::gate::Rejection;
use crate::gripper::JawLimit;
use crate::ik::IkStatus;
use crate::teleop::{Actuator, FaultReason, TeleopState};

/// The names of the firmware's fault bits (docs/protocol.md Sec. 4), by bit.
const BOARD_FAULTS: [&str; 6] = [
    "link watchdog",
    "tracking",
    "stall",
    "sensor (open pot wire)",
    "motor driver",
    "setpoint step",
];

/// The board's fault flags in words, e.g. "tracking, stall".
pub fn board_faults(flags: u32) -> String {
    flag_names(flags, &BOARD_FAULTS, "none")
}

/// The names of the AVR's reset flags (MCUSR) that READY carries, by bit.
const RESET_CAUSES: [&str; 5] = [
    "power-on",
    "external (the reset pin: the button, or the USB serial opening the port)",
    "brown-out",
    "watchdog",
    "JTAG",
];

/// Why the board last reset, in words, from READY's MCUSR bits, e.g. "power-on".
pub fn reset_cause(mcusr: u8) -> String {
    flag_names(u32::from(mcusr), &RESET_CAUSES, "not reported")
}

/// The names of the bits set in `flags` ("bit N" past `names`), or `none`.
fn flag_names(flags: u32, names: &[&str], none: &str) -> String {
    let set: Vec<String> = (0..32)
        .filter(|bit| flags & (1 << bit) != 0)
        .map(|bit| match names.get(bit) {
            Some(name) => (*name).to_string(),
            None => format!("bit {bit}"),
        })
        .collect();
    match set.is_empty() {
        true => none.to_string(),
        false => set.join(", "),
    }
}

fn mm(m: f64) -> String {
    format!("{:+.2} mm", m * 1e3)
}

impl fmt::Display for Actuator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Actuator::Leg(i) => write!(f, "leg {}", i + 1),
            Actuator::Cable(i) => write!(f, "jaw cable {}", i + 1),
        }
    }
}

impl fmt::Display for FaultReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FaultReason::LinkLost => {
                write!(f, "link to the board lost, or the board was reset")
            }
            FaultReason::TelemetryStale => write!(f, "the board stopped answering"),
            FaultReason::TrackingError { actuator, error_m } => {
                write!(
                    f,
                    "{actuator} did not follow its setpoint ({} off)",
                    mm(*error_m)
                )
            }
            FaultReason::FirmwareFault { flags } => {
                write!(f, "board fault: {}", board_faults(*flags))
            }
            FaultReason::IkFailures { consecutive } => {
                write!(f, "the solver failed {consecutive} ticks in a row")
            }
            FaultReason::NonFiniteSetpoint => {
                write!(f, "a setpoint was not a number; nothing was sent")
            }
            FaultReason::ForceLimit { force_n, limit_n } => write!(
                f,
                "the sensed tip force {force_n:.2} N exceeded the {limit_n:.2} N force limit \
                 (after the clear, motion goes only with the force until it is below)"
            ),
            FaultReason::ForceUnsensed => write!(
                f,
                "no sensed tip force (not zeroed, a failed estimate or silent load cells): \
                 the force limit cannot be kept"
            ),
        }
    }
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rejection::NotConverged(IkStatus::Failed) => write!(f, "the solver broke down"),
            Rejection::NotConverged(_) => write!(f, "the solver did not converge"),
            Rejection::NonFinite => write!(f, "a value was not a number"),
            Rejection::StrainLimit { tube, strain } => write!(
                f,
                "tube {} would bend to {:.2} % strain, over the strain limit",
                tube + 1,
                strain * 100.0
            ),
            Rejection::LegStroke { leg, q_m } => {
                write!(
                    f,
                    "leg {} at {} from home, outside its stroke",
                    leg + 1,
                    mm(*q_m)
                )
            }
            Rejection::Unstable { compliance_m_per_n } if compliance_m_per_n.is_finite() => write!(
                f,
                "the pose is too close to an elastic snap-through: {:.1} mm/N in its softest direction",
                compliance_m_per_n * 1e3
            ),
            Rejection::Unstable { .. } => write!(
                f,
                "the pose is past an elastic snap-through: not stable with the actuators held"
            ),
            Rejection::CableStroke { cable, position_m } => write!(
                f,
                "jaw cable {} at {} from home, outside its stroke",
                cable + 1,
                mm(*position_m)
            ),
            Rejection::LegStep { leg, step_m } => write!(
                f,
                "leg {} would move {} in one tick, faster than it can",
                leg + 1,
                mm(*step_m)
            ),
            Rejection::CableStep { cable, step_m } => write!(
                f,
                "jaw cable {} would move {} in one tick, faster than it can",
                cable + 1,
                mm(*step_m)
            ),
            Rejection::LegLead { leg, lead_m } => write!(
                f,
                "leg {} would be commanded {} from where it is measured",
                leg + 1,
                mm(*lead_m)
            ),
            Rejection::CableLead { cable, lead_m } => write!(
                f,
                "jaw cable {} would be commanded {} from where it is measured",
                cable + 1,
                mm(*lead_m)
            ),
            Rejection::JawOutside {
                jaw,
                limit: JawLimit::Range,
            } => write!(f, "jaw {} is outside its range", jaw + 1),
            Rejection::JawOutside {
                limit: JawLimit::Gap,
                ..
            } => write!(f, "the jaws are closer than their minimum gap"),
            Rejection::DeadlineMissed => write!(f, "the solver did not answer within the tick"),
        }
    }
}

impl fmt::Display for TeleopState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TeleopState::Disconnected => write!(f, "disconnected"),
            TeleopState::Handshaking => write!(f, "connecting"),
            TeleopState::Starting => write!(f, "starting (braked, reading the robot)"),
            TeleopState::WayBack => write!(
                f,
                "way back (deadman held: the legs return to the last accepted configuration)"
            ),
            TeleopState::Idle => write!(f, "idle"),
            TeleopState::Engaged => write!(f, "engaged"),
            TeleopState::Fault(reason) => write!(f, "FAULT: {reason}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_read_in_millimetres_with_legs_counted_from_one() {
        let fault = FaultReason::TrackingError {
            actuator: Actuator::Leg(0),
            error_m: -0.00123,
        };
        assert_eq!(
            fault.to_string(),
            "leg 1 did not follow its setpoint (-1.23 mm off)"
        );
        assert_eq!(
            FaultReason::FirmwareFault { flags: 0b100110 }.to_string(),
            "board fault: tracking, stall, setpoint step"
        );
        assert_eq!(board_faults(1 << 9), "bit 9");
        assert_eq!(reset_cause(0), "not reported");
        assert_eq!(reset_cause(0b1001), "power-on, watchdog");
        assert_eq!(reset_cause(0x80), "bit 7");
        assert_eq!(
            TeleopState::Fault(FaultReason::TelemetryStale).to_string(),
            "FAULT: the board stopped answering"
        );
    }

    #[test]
    fn rejections_name_the_part_and_the_value() {
        let strain = Rejection::StrainLimit {
            tube: 2,
            strain: 0.0261,
        };
        assert_eq!(
            strain.to_string(),
            "tube 3 would bend to 2.61 % strain, over the strain limit"
        );
        let stroke = Rejection::LegStroke {
            leg: 5,
            q_m: 0.0053,
        };
        assert_eq!(
            stroke.to_string(),
            "leg 6 at +5.30 mm from home, outside its stroke"
        );
    }
}
