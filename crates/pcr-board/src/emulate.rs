//! The emulated board wired for a pcr-teleop robot: the shipped L12 plant with its jaws
//! driven by the cables the configuration's `[teleop.gripper]` names. `pcrd --emulate`
//! runs it in-process behind a pseudo-terminal that the link opens like `/dev/ttyACM0`;
//! `pcr emulate` runs the same plant natively or in simavr. It lives with the board (not
//! the daemon) so that every user of the emulator wires the jaws the same way.

use crate::faults::FaultOptions;
use crate::plant::{JawConfig, PlantConfig};
use crate::run::{Emulator, EmulatorOptions, Pacing, RunError};
use crate::BoardOptions;
use pcr_teleop::gripper::GripperSettings;
use pcr_teleop::ik::LEGS;

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
pub enum EmulateError {
    /// The shipped plant does not parse (a build problem).
    #[error("the shipped plant: {0}")]
    Plant(#[from] toml::de::Error),
    /// The board or its pty could not start.
    #[error(transparent)]
    Run(#[from] RunError),
}

/// The shipped L12 plant with the jaws wired as the config's gripper is: jaw `j`'s
/// cable actuators `6 + 2j`, `7 + 2j` run through the legs and over the pulleys the
/// config names, so the emulated jaw turns exactly as the daemon's cable map expects.
pub fn plant_for(gripper: &GripperSettings) -> Result<PlantConfig, EmulateError> {
    let mut plant = PlantConfig::shipped()?;
    let first_cable = u8::try_from(LEGS).unwrap_or(u8::MAX);
    let leg = |k: usize| u8::try_from(gripper.cable_legs[k]).ok();
    plant.jaws = (0..2)
        .map(|jaw| JawConfig {
            cable_a: first_cable + 2 * jaw as u8,
            cable_b: first_cable + 2 * jaw as u8 + 1,
            leg_a: leg(2 * jaw),
            leg_b: leg(2 * jaw + 1),
            pulley_diameter_mm: gripper.pulley_diameter_mm[jaw],
        })
        .collect();
    Ok(plant)
}

/// Starts the emulated board paced to wall time, with `load_cells` on its legs if
/// given; the link opens `link_path()`.
pub fn start(
    gripper: &GripperSettings,
    baud: u32,
    load_cells: Option<Box<dyn crate::LoadCells>>,
) -> Result<Emulator, EmulateError> {
    let options = EmulatorOptions {
        board: BoardOptions {
            plant: plant_for(gripper)?,
            baud,
            faults: FaultOptions::default(),
            load_cell_period_s: 0.01,
        },
        link: None,
        pacing: Pacing::WallClock,
    };
    Ok(Emulator::start(&options, load_cells)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_jaws_take_the_cables_after_the_legs_through_the_legs_the_gripper_names() {
        let gripper: GripperSettings =
            toml::from_str("pulley_diameter_mm = [6.0, 7.5]\ncable_legs = [4, 1, 2, 5]").unwrap();
        let plant = plant_for(&gripper).unwrap();
        let jaw = |cable_a, leg_a, leg_b, pulley_diameter_mm| JawConfig {
            cable_a,
            cable_b: cable_a + 1,
            leg_a: Some(leg_a),
            leg_b: Some(leg_b),
            pulley_diameter_mm,
        };
        assert_eq!(plant.jaws, vec![jaw(6, 4, 1, 6.0), jaw(8, 2, 5, 7.5)]);
    }
}
