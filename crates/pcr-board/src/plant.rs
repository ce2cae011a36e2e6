//! The simulated actuator plant: configuration (mm and ms at the edge, as in
//! the TOML) and a safe owner of the C plant model in firmware/plant, which
//! the simavr host links too.

use std::collections::BTreeMap;
use std::ffi::{c_int, CString};
use std::path::Path;
use std::ptr::NonNull;

use serde::Deserialize;

use crate::ffi;

/// Most actuators the plant models.
pub const MAX_ACTUATORS: usize = ffi::PCR_PLANT_MAX_ACTUATORS;
/// Most jaws the plant models.
pub const MAX_JAWS: usize = ffi::PCR_PLANT_MAX_JAWS;

/// Why a plant configuration was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlantError {
    /// An actuator names a model that `[plant.models]` does not define.
    #[error("actuator {index} uses unknown model {model:?}")]
    UnknownModel {
        /// Actuator index.
        index: usize,
        /// The model name it asked for.
        model: String,
    },
    /// Too many actuators or jaws for the plant.
    #[error("{what}: {count} given, at most {max}")]
    TooMany {
        /// "actuators" or "jaws".
        what: &'static str,
        /// How many were configured.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// The C model rejected the parameters (its code names the group).
    #[error("plant parameters out of range ({0})")]
    Invalid(&'static str),
    /// Writing or reading a parameter file failed.
    #[error("plant parameter file {0}: cannot be written or read")]
    File(String),
}

/// One kind of actuator (e.g. "leg": L12-P 10 mm, "cable": L12-P 50 mm).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActuatorModel {
    /// Travel between the end stops.
    pub stroke_mm: f64,
    /// Rod speed at full duty with no load.
    pub no_load_speed_mm_s: f64,
    /// Opposing force that stops the rod at full duty.
    pub stall_force_n: f64,
    /// |duty| at or below this moves nothing (static friction), 0..1.
    pub start_duty: f64,
    /// First-order lag of the speed behind its target.
    pub time_constant_ms: f64,
    /// Total play between nut and rod.
    pub backlash_mm: f64,
    /// Wiper voltage at the retracted end stop.
    pub pot_low_mv: f64,
    /// Wiper voltage at full stroke.
    pub pot_high_mv: f64,
    /// Peak linearity error as a fraction of the wiper span.
    pub pot_linearity: f64,
    /// Standard deviation of the wiper noise.
    pub pot_noise_mv: f64,
}

/// One actuator: its model, its wiring and where it starts.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActuatorWiring {
    /// Name of its model in `models`.
    pub model: String,
    /// Motor Shield index (0 = the shield at 0x60).
    pub shield: u8,
    /// Motor terminal M1..M4 on that shield.
    pub motor: u8,
    /// The motor's leads are crossed: the rod runs against the duty (a wiring mistake the
    /// wiring check finds; the fix is `reverse_motor` in the host's config).
    #[serde(default)]
    pub motor_reversed: bool,
    /// Rod position at power-up.
    pub initial_position_mm: f64,
    /// This pot's wiper voltage at the retracted end stop, when it is mounted or made
    /// off its model's `pot_low_mv` (an offset pot: what `pcr calibrate pots` measures).
    #[serde(default)]
    pub pot_low_mv: Option<f64>,
    /// This pot's wiper voltage at full stroke, when off its model's `pot_high_mv`.
    #[serde(default)]
    pub pot_high_mv: Option<f64>,
    /// The load cell (an HX711 and its bridge) under this rod, if it has one.
    #[serde(default)]
    pub load_cell: Option<LoadCellModel>,
    /// External force on the rod at power-up, N, positive opposing extension (a weight
    /// the simavr host's cells read; the native emulator's load-cell hook replaces it).
    #[serde(default)]
    pub initial_load_n: Option<f64>,
}

/// One emulated load cell: an HX711 (firmware/plant/pcr_hx711.h) on two Arduino pins and
/// its bridge's calibration, what the host's `[[board.actuators]] load_cell` must match.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LoadCellModel {
    /// Arduino pin of the HX711's DOUT.
    pub dout_pin: u8,
    /// Arduino pin of its PD_SCK.
    pub sck_pin: u8,
    /// Counts per newton at gain 128 (a rod in compression positive).
    pub counts_per_n: f64,
    /// Counts at no force, gain 128.
    pub offset_counts: f64,
}

/// One gripper jaw: the two cable actuators around its capstan pulley.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JawConfig {
    /// Actuator index of the cable end whose extension opens the jaw.
    pub cable_a: u8,
    /// Actuator index of the other cable end.
    pub cable_b: u8,
    /// Leg whose tube carries cable_a, if any (cable motion relative to it turns the jaw).
    pub leg_a: Option<u8>,
    /// Leg whose tube carries cable_b, if any.
    pub leg_b: Option<u8>,
    /// Effective capstan diameter (pulley plus thread).
    pub pulley_diameter_mm: f64,
}

/// The whole plant section of the configuration (`[plant]`).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// Fixed integration step; the firmware is polled once per step too.
    pub step_us: f64,
    /// ADC reference (AVcc).
    pub adc_reference_mv: f64,
    /// Seed of the potentiometer noise.
    pub seed: u64,
    /// Actuator kinds by name.
    pub models: BTreeMap<String, ActuatorModel>,
    /// The actuators, in board order (actuator i is read on analog input Ai).
    pub actuators: Vec<ActuatorWiring>,
    /// The gripper jaws.
    #[serde(default)]
    pub jaws: Vec<JawConfig>,
    /// Conversions per second of every load cell's HX711 (10 with its RATE pin low, 80
    /// high); needed when an actuator has a `load_cell`.
    #[serde(default)]
    pub load_cell_rate_sps: Option<f64>,
}

/// The L12 plant this crate ships (crates/pcr-board/plant-l12.toml): the
/// assumptions are stated there, in configuration, never in code.
pub const SHIPPED_PLANT_TOML: &str = include_str!("../plant-l12.toml");

const MM: f64 = 1e-3;

fn too_many(what: &'static str, count: usize, max: usize) -> Result<(), PlantError> {
    if count > max {
        return Err(PlantError::TooMany { what, count, max });
    }
    Ok(())
}

fn code_name(rc: c_int) -> &'static str {
    match rc {
        -1 => "actuator or jaw count",
        -2 => "an actuator parameter",
        -3 => "a jaw",
        -4 => "step, ADC reference or load_cell_rate_sps",
        _ => "unknown",
    }
}

impl PlantConfig {
    /// Parse a `[plant]` table from TOML text (the table's own contents).
    pub fn from_toml(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// The shipped L12 plant.
    pub fn shipped() -> Result<Self, toml::de::Error> {
        Self::from_toml(SHIPPED_PLANT_TOML)
    }

    /// Convert to the C model's SI parameters and validate them there.
    pub fn to_params(&self) -> Result<PlantParams, PlantError> {
        too_many("actuators", self.actuators.len(), MAX_ACTUATORS)?;
        too_many("jaws", self.jaws.len(), MAX_JAWS)?;
        let mut params = ffi::pcr_plant_params {
            actuator_count: self.actuators.len() as i32,
            jaw_count: self.jaws.len() as i32,
            step_s: self.step_us * 1e-6,
            adc_reference_mv: self.adc_reference_mv,
            seed: self.seed,
            cell_rate_sps: self.load_cell_rate_sps.unwrap_or(0.0),
            ..Default::default()
        };
        for (index, wiring) in self.actuators.iter().enumerate() {
            let model = self
                .models
                .get(&wiring.model)
                .ok_or_else(|| PlantError::UnknownModel {
                    index,
                    model: wiring.model.clone(),
                })?;
            params.actuator[index] = actuator_params(model, wiring);
        }
        for (index, jaw) in self.jaws.iter().enumerate() {
            params.jaw[index] = jaw_params(jaw);
        }
        PlantParams::validated(params)
    }
}

/// Plant parameters in SI units as the C model takes them, validated by it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantParams(ffi::pcr_plant_params);

impl PlantParams {
    fn validated(params: ffi::pcr_plant_params) -> Result<Self, PlantError> {
        // SAFETY: params is a valid, initialised mirror of pcr_plant_params.
        let rc = unsafe { ffi::pcr_plant_validate(&params) };
        if rc != 0 {
            return Err(PlantError::Invalid(code_name(rc)));
        }
        Ok(Self(params))
    }

    /// Write them as the key = value file the simavr host reads.
    pub fn save(&self, path: &Path) -> Result<(), PlantError> {
        let c_path = c_path(path)?;
        // SAFETY: both pointers are valid for the duration of the call.
        let rc = unsafe { ffi::pcr_plant_save_file(&self.0, c_path.as_ptr()) };
        if rc != 0 {
            return Err(PlantError::File(path.display().to_string()));
        }
        Ok(())
    }

    /// Read a key = value file (as the simavr host does) and validate it.
    pub fn load(path: &Path) -> Result<Self, PlantError> {
        let c_path = c_path(path)?;
        let mut params = ffi::pcr_plant_params::default();
        // SAFETY: both pointers are valid for the duration of the call.
        let rc = unsafe { ffi::pcr_plant_load_file(&mut params, c_path.as_ptr()) };
        match rc {
            0 => Ok(Self(params)),
            -7..=-5 => Err(PlantError::File(path.display().to_string())),
            _ => Err(PlantError::Invalid(code_name(rc))),
        }
    }
}

fn c_path(path: &Path) -> Result<CString, PlantError> {
    CString::new(path.as_os_str().as_encoded_bytes())
        .map_err(|_| PlantError::File(path.display().to_string()))
}

fn actuator_params(model: &ActuatorModel, wiring: &ActuatorWiring) -> ffi::pcr_actuator_params {
    ffi::pcr_actuator_params {
        stroke_m: model.stroke_mm * MM,
        no_load_speed_m_s: model.no_load_speed_mm_s * MM,
        stall_force_n: model.stall_force_n,
        start_duty: model.start_duty,
        time_constant_s: model.time_constant_ms * 1e-3,
        backlash_m: model.backlash_mm * MM,
        pot_low_mv: wiring.pot_low_mv.unwrap_or(model.pot_low_mv),
        pot_high_mv: wiring.pot_high_mv.unwrap_or(model.pot_high_mv),
        pot_linearity: model.pot_linearity,
        pot_noise_mv: model.pot_noise_mv,
        initial_position_m: wiring.initial_position_mm * MM,
        speed_scale: 1.0,
        stuck: 0,
        shield: i32::from(wiring.shield),
        motor: i32::from(wiring.motor),
        motor_reversed: i32::from(wiring.motor_reversed),
        pot_open: 0,
        cell_fitted: i32::from(wiring.load_cell.is_some()),
        cell_dout_pin: wiring.load_cell.map_or(0, |c| i32::from(c.dout_pin)),
        cell_sck_pin: wiring.load_cell.map_or(0, |c| i32::from(c.sck_pin)),
        cell_counts_per_n: wiring.load_cell.map_or(0.0, |c| c.counts_per_n),
        cell_offset_counts: wiring.load_cell.map_or(0.0, |c| c.offset_counts),
        initial_load_n: wiring.initial_load_n.unwrap_or(0.0),
    }
}

fn jaw_params(jaw: &JawConfig) -> ffi::pcr_jaw_params {
    ffi::pcr_jaw_params {
        cable_a: i32::from(jaw.cable_a),
        cable_b: i32::from(jaw.cable_b),
        leg_a: jaw.leg_a.map_or(-1, i32::from),
        leg_b: jaw.leg_b.map_or(-1, i32::from),
        pulley_diameter_m: jaw.pulley_diameter_mm * MM,
    }
}

/// A running plant (owns the C model).
pub struct Plant {
    raw: NonNull<ffi::pcr_plant>,
    actuator_count: usize,
    step_s: f64,
}

// SAFETY: the C plant is plain data owned exclusively by this value.
unsafe impl Send for Plant {}

impl Plant {
    /// Start a plant from validated parameters (rods at their initial positions).
    pub fn new(params: &PlantParams) -> Result<Self, PlantError> {
        let params = &params.0;
        let mut rc: c_int = 0;
        // SAFETY: params and rc are valid for the call; the result is owned here.
        let raw = unsafe { ffi::pcr_plant_create(params, &mut rc) };
        let raw = NonNull::new(raw).ok_or(PlantError::Invalid(code_name(rc)))?;
        Ok(Self {
            raw,
            actuator_count: params.actuator_count as usize,
            step_s: params.step_s,
        })
    }

    /// Actuators in the plant.
    pub fn actuator_count(&self) -> usize {
        self.actuator_count
    }

    /// The fixed step in seconds.
    pub fn step_s(&self) -> f64 {
        self.step_s
    }

    pub(crate) fn raw(&mut self) -> *mut ffi::pcr_plant {
        self.raw.as_ptr()
    }

    fn index(i: usize) -> c_int {
        c_int::try_from(i).unwrap_or(c_int::MAX)
    }

    /// Command a duty in -1..1 (positive extends); out-of-range index ignored.
    pub fn set_duty(&mut self, i: usize, duty: f64) {
        // SAFETY: raw is a live plant; the C side range-checks the index.
        unsafe { ffi::pcr_plant_set_duty(self.raw(), Self::index(i), duty) }
    }

    /// External force on rod i in newtons (positive opposes extension).
    pub fn set_load_n(&mut self, i: usize, force_n: f64) {
        // SAFETY: as above.
        unsafe { ffi::pcr_plant_set_load(self.raw(), Self::index(i), force_n) }
    }

    /// Jam or free actuator i.
    pub fn set_stuck(&mut self, i: usize, stuck: bool) {
        // SAFETY: as above.
        unsafe { ffi::pcr_plant_set_stuck(self.raw(), Self::index(i), c_int::from(stuck)) }
    }

    /// Open (true) or reconnect (false) the wiper wire of actuator i's pot: open, it
    /// reads 0 V, the rail an open-wire check must catch.
    pub fn set_pot_open(&mut self, i: usize, open: bool) {
        // SAFETY: as above.
        unsafe { ffi::pcr_plant_set_pot_open(self.raw(), Self::index(i), c_int::from(open)) }
    }

    /// Scale actuator i's speed (1 nominal, clamped to 0..1).
    pub fn set_speed_scale(&mut self, i: usize, scale: f64) {
        // SAFETY: as above.
        unsafe { ffi::pcr_plant_set_speed_scale(self.raw(), Self::index(i), scale) }
    }

    /// The firmware drives Arduino pin `pin` to `high` at `now_s` (a load cell's PD_SCK
    /// clocks its HX711; other pins are not connected).
    pub fn gpio_write(&mut self, pin: u8, high: bool, now_s: f64) {
        // SAFETY: raw is a live plant; the C side ignores pins it does not know.
        unsafe { ffi::pcr_plant_gpio_write(self.raw(), c_int::from(pin), c_int::from(high), now_s) }
    }

    /// The level of Arduino pin `pin` at `now_s`: a load cell's DOUT, high elsewhere.
    pub fn gpio_read(&mut self, pin: u8, now_s: f64) -> bool {
        // SAFETY: as above.
        unsafe { ffi::pcr_plant_gpio_read(self.raw(), c_int::from(pin), now_s) != 0 }
    }

    /// Silence (true: no conversion is ever ready, as with a chip without supply) or
    /// revive actuator i's load cell.
    pub fn set_cell_silent(&mut self, i: usize, silent: bool) {
        // SAFETY: as above.
        unsafe { ffi::pcr_plant_set_cell_silent(self.raw(), Self::index(i), c_int::from(silent)) }
    }

    /// Advance one fixed step.
    pub fn step(&mut self) {
        // SAFETY: raw is a live plant.
        unsafe { ffi::pcr_plant_step(self.raw()) }
    }

    /// Simulated time since start, in seconds.
    pub fn time_s(&self) -> f64 {
        // SAFETY: raw is a live plant.
        unsafe { ffi::pcr_plant_time_s(self.raw.as_ptr()) }
    }

    /// True rod position of actuator i in metres.
    pub fn position_m(&self, i: usize) -> f64 {
        // SAFETY: as above.
        unsafe { ffi::pcr_plant_position_m(self.raw.as_ptr(), Self::index(i)) }
    }

    /// All rod positions in metres.
    pub fn positions_m(&self) -> Vec<f64> {
        (0..self.actuator_count)
            .map(|i| self.position_m(i))
            .collect()
    }

    /// Potentiometer wiper of actuator i in millivolts (fresh noise each call).
    pub fn pot_mv(&mut self, i: usize) -> f64 {
        // SAFETY: as above.
        unsafe { ffi::pcr_plant_pot_mv(self.raw(), Self::index(i)) }
    }

    /// A 10-bit conversion of actuator i's wiper (fresh noise each call).
    pub fn adc_counts(&mut self, i: usize) -> u16 {
        // SAFETY: as above.
        let counts = unsafe { ffi::pcr_plant_adc_counts(self.raw(), Self::index(i)) };
        u16::try_from(counts).unwrap_or(0)
    }

    /// Angle of jaw j in radians relative to its angle at start.
    pub fn jaw_angle_rad(&self, j: usize) -> f64 {
        // SAFETY: as above.
        unsafe { ffi::pcr_plant_jaw_angle_rad(self.raw.as_ptr(), Self::index(j)) }
    }
}

impl Drop for Plant {
    fn drop(&mut self) {
        // SAFETY: raw came from pcr_plant_create and is freed exactly once.
        unsafe { ffi::pcr_plant_destroy(self.raw.as_ptr()) }
    }
}
