//! Conversions between the teleop core's SI values and the board's wire messages
//! (docs/protocol.md): setpoints and telemetry in micrometres from each actuator's
//! calibration zero (the CONFIG messages come from `pcr_config::frames`).

use std::time::Duration;

use pcr_config::frames::micrometres;
use pcr_link::message::{self, BoardState};
use pcr_teleop::board::CABLES;
use pcr_teleop::ik::LEGS;
use pcr_teleop::settings::ActuatorSettings;
use pcr_teleop::{Setpoints, Telemetry};

/// Where home (the core's zero) lies on each actuator's stroke, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Homes {
    /// Leg home along its stroke, m.
    pub leg_m: f64,
    /// Cable home along its stroke, m.
    pub cable_m: f64,
}

impl Homes {
    /// The homes of `[teleop.actuators]`.
    pub fn of(actuators: &ActuatorSettings) -> Self {
        Self {
            leg_m: actuators.leg_home_mm * 1e-3,
            cable_m: actuators.cable_home_mm * 1e-3,
        }
    }

    fn home_of(&self, index: usize) -> f64 {
        if index < LEGS {
            self.leg_m
        } else {
            self.cable_m
        }
    }
}

/// Why setpoints in metres have no SETPOINTS body.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SetpointError {
    /// A target is NaN or infinite, or lies outside the i32 micrometre range: it must
    /// not become some number on the wire (a NaN used to become 0 um, a full stroke).
    #[error("actuator {index}: target {position_m} m has no micrometre value")]
    NotRepresentable {
        /// Actuator 0..9 (legs, then cables).
        index: usize,
        /// The target from the calibration zero, m.
        position_m: f64,
    },
}

/// The SETPOINTS body for `setpoints`: legs 0-5 then cables 6-9, um from zero; an error
/// instead of a number for any target that is not finite or not an i32 of micrometres.
pub fn setpoints_message(
    homes: &Homes,
    setpoints: &Setpoints,
) -> Result<message::Setpoints, SetpointError> {
    let displacements = setpoints.legs_m.iter().chain(&setpoints.cables_m);
    let target_um = displacements
        .enumerate()
        .map(|(index, q)| {
            let position_m = homes.home_of(index) + q;
            micrometres(position_m).ok_or(SetpointError::NotRepresentable { index, position_m })
        })
        .collect::<Result<_, _>>()?;
    Ok(message::Setpoints { target_um })
}

/// The core's view of a TELEMETRY received at `received_at`, or `None` when it does not
/// carry all ten actuators.
pub fn telemetry_sample(
    homes: &Homes,
    telemetry: &message::Telemetry,
    received_at: Duration,
) -> Option<Telemetry> {
    if telemetry.actuators.len() != LEGS + CABLES {
        return None;
    }
    let position =
        |i: usize| f64::from(telemetry.actuators[i].position_um) * 1e-6 - homes.home_of(i);
    Some(Telemetry {
        received_at,
        legs_m: std::array::from_fn(position),
        cables_m: std::array::from_fn(|k| position(LEGS + k)),
        fault_flags: u32::from(telemetry.faults.0),
        driving: telemetry.state == BoardState::Running,
        leg_forces_n: leg_forces_n(telemetry),
    })
}

/// The legs' load cells in newtons, when the board reports one for every leg (the
/// first [`LEGS`] forces are the legs', docs/protocol.md TELEMETRY).
fn leg_forces_n(telemetry: &message::Telemetry) -> Option<[f64; LEGS]> {
    let forces = telemetry.force_mn.get(..LEGS)?;
    Some(std::array::from_fn(|i| f64::from(forces[i]) * 1e-3))
}

#[cfg(test)]
mod tests {
    use super::*;
    use pcr_link::message::{ActuatorTelemetry, BoardState, Faults};

    #[test]
    fn setpoints_and_telemetry_round_trip_through_micrometres() {
        let homes = Homes::of(&ActuatorSettings::default());
        let setpoints = Setpoints {
            seq: 1,
            legs_m: [0.001, -0.002, 0.0, 0.0005, 0.0, -0.005],
            cables_m: [0.01, -0.01, 0.0, 0.0],
            jaw_rad: [0.0; 2],
        };
        let wire = setpoints_message(&homes, &setpoints).unwrap();
        assert_eq!(wire.target_um[0], 6000);
        assert_eq!(wire.target_um[5], 0);
        assert_eq!(wire.target_um[6], 35_000);
        let telemetry = message::Telemetry {
            setpoint_seq: 1,
            board_time_ms: 10,
            state: BoardState::Running,
            faults: Faults::TRACKING,
            loop_overruns: 0,
            loop_us_max: 0,
            rx_dropped: 0,
            settled_mask: 0,
            limit_mask: 0,
            tracking_mask: 0,
            stall_mask: 0,
            actuators: wire
                .target_um
                .iter()
                .map(|&position_um| ActuatorTelemetry {
                    position_um,
                    output: 0,
                })
                .collect(),
            force_mn: Vec::new(),
            session_id: 7,
        };
        let sample = telemetry_sample(&homes, &telemetry, Duration::from_secs(1)).unwrap();
        for (got, sent) in sample.legs_m.iter().zip(&setpoints.legs_m) {
            assert!((got - sent).abs() < 1e-9);
        }
        for (got, sent) in sample.cables_m.iter().zip(&setpoints.cables_m) {
            assert!((got - sent).abs() < 1e-9);
        }
        assert_eq!(sample.fault_flags, 2);
        let mut short = telemetry;
        short.actuators.pop();
        assert!(telemetry_sample(&homes, &short, Duration::ZERO).is_none());
    }

    #[test]
    fn non_finite_or_huge_targets_have_no_setpoints_body() {
        let homes = Homes::of(&ActuatorSettings::default());
        let fine = Setpoints {
            seq: 1,
            legs_m: [0.0; LEGS],
            cables_m: [0.0; CABLES],
            jaw_rad: [0.0; 2],
        };
        assert!(setpoints_message(&homes, &fine).is_ok());
        let bad_values = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 3e3, -3e3];
        for (k, bad) in bad_values.into_iter().enumerate() {
            let mut s = fine;
            if k % 2 == 0 {
                s.legs_m[k] = bad;
            } else {
                s.cables_m[k % CABLES] = bad;
            }
            let index = if k % 2 == 0 { k } else { LEGS + k % CABLES };
            assert!(
                matches!(
                    setpoints_message(&homes, &s),
                    Err(SetpointError::NotRepresentable { index: i, .. }) if i == index
                ),
                "{bad} on actuator {index}"
            );
        }
        // The largest i32 of micrometres is still a target (the board clamps it).
        let mut edge = fine;
        edge.legs_m[0] = f64::from(i32::MAX) * 1e-6 - homes.leg_m;
        assert!(setpoints_message(&homes, &edge).is_ok());
    }
}
