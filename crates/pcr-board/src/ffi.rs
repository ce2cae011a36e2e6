//! Raw bindings to the C plant (firmware/plant) and the firmware core's C API
//! (firmware/core/board.h, hal.h). Layouts mirror the headers field by field;
//! `layout_matches_c` in the tests checks the sizes against the C side.

#![allow(missing_docs, non_camel_case_types)]

use std::ffi::{c_char, c_int, c_void};

pub const PCR_PLANT_MAX_ACTUATORS: usize = 16;
pub const PCR_PLANT_MAX_JAWS: usize = 4;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct pcr_actuator_params {
    pub stroke_m: f64,
    pub no_load_speed_m_s: f64,
    pub stall_force_n: f64,
    pub start_duty: f64,
    pub time_constant_s: f64,
    pub backlash_m: f64,
    pub pot_low_mv: f64,
    pub pot_high_mv: f64,
    pub pot_linearity: f64,
    pub pot_noise_mv: f64,
    pub initial_position_m: f64,
    pub speed_scale: f64,
    pub stuck: i32,
    pub shield: i32,
    pub motor: i32,
    pub motor_reversed: i32,
    pub pot_open: i32,
    pub cell_fitted: i32,
    pub cell_dout_pin: i32,
    pub cell_sck_pin: i32,
    pub cell_counts_per_n: f64,
    pub cell_offset_counts: f64,
    pub initial_load_n: f64,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct pcr_jaw_params {
    pub cable_a: i32,
    pub cable_b: i32,
    pub leg_a: i32,
    pub leg_b: i32,
    pub pulley_diameter_m: f64,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct pcr_plant_params {
    pub actuator_count: i32,
    pub jaw_count: i32,
    pub step_s: f64,
    pub adc_reference_mv: f64,
    pub seed: u64,
    pub cell_rate_sps: f64,
    pub actuator: [pcr_actuator_params; PCR_PLANT_MAX_ACTUATORS],
    pub jaw: [pcr_jaw_params; PCR_PLANT_MAX_JAWS],
}

/// Opaque: allocated and freed on the C side.
#[repr(C)]
pub struct pcr_plant {
    _private: [u8; 0],
}

/// Opaque: allocated and freed on the C side.
#[repr(C)]
pub struct pcr_shield_bus {
    _private: [u8; 0],
}

/// Opaque: lives in storage this crate allocates.
#[repr(C)]
pub struct pcr_board {
    _private: [u8; 0],
}

#[repr(C)]
pub struct pcr_hal {
    pub ctx: *mut c_void,
    pub micros: Option<unsafe extern "C" fn(*mut c_void) -> u32>,
    pub adc_read: Option<unsafe extern "C" fn(*mut c_void, u8) -> u16>,
    pub i2c_write: Option<unsafe extern "C" fn(*mut c_void, u8, *const u8, u8) -> bool>,
    pub serial_read: Option<unsafe extern "C" fn(*mut c_void) -> i16>,
    pub serial_tx_space: Option<unsafe extern "C" fn(*mut c_void) -> u16>,
    pub serial_write: Option<unsafe extern "C" fn(*mut c_void, *const u8, u16)>,
    pub eeprom_read: Option<unsafe extern "C" fn(*mut c_void, u16) -> u8>,
    pub eeprom_write: Option<unsafe extern "C" fn(*mut c_void, u16, u8)>,
    pub gpio_mode: Option<unsafe extern "C" fn(*mut c_void, u8, bool)>,
    pub gpio_write: Option<unsafe extern "C" fn(*mut c_void, u8, bool)>,
    pub gpio_read: Option<unsafe extern "C" fn(*mut c_void, u8) -> bool>,
    pub eeprom_size: u16,
    pub reset_cause: u8,
}

unsafe extern "C" {
    #[cfg(test)]
    pub fn pcr_plant_params_size() -> usize;
    pub fn pcr_plant_validate(params: *const pcr_plant_params) -> c_int;
    pub fn pcr_plant_create(params: *const pcr_plant_params, rc: *mut c_int) -> *mut pcr_plant;
    pub fn pcr_plant_destroy(plant: *mut pcr_plant);
    pub fn pcr_plant_set_duty(plant: *mut pcr_plant, index: c_int, duty: f64);
    pub fn pcr_plant_set_load(plant: *mut pcr_plant, index: c_int, force_n: f64);
    pub fn pcr_plant_set_stuck(plant: *mut pcr_plant, index: c_int, stuck: c_int);
    pub fn pcr_plant_set_pot_open(plant: *mut pcr_plant, index: c_int, open: c_int);
    pub fn pcr_plant_set_speed_scale(plant: *mut pcr_plant, index: c_int, scale: f64);
    pub fn pcr_plant_drive_from_shields(plant: *mut pcr_plant, bus: *const pcr_shield_bus);
    pub fn pcr_plant_gpio_write(plant: *mut pcr_plant, pin: c_int, high: c_int, now_s: f64);
    pub fn pcr_plant_gpio_read(plant: *mut pcr_plant, pin: c_int, now_s: f64) -> c_int;
    pub fn pcr_plant_set_cell_silent(plant: *mut pcr_plant, index: c_int, silent: c_int);
    pub fn pcr_plant_step(plant: *mut pcr_plant);
    pub fn pcr_plant_time_s(plant: *const pcr_plant) -> f64;
    pub fn pcr_plant_position_m(plant: *const pcr_plant, index: c_int) -> f64;
    pub fn pcr_plant_pot_mv(plant: *mut pcr_plant, index: c_int) -> f64;
    pub fn pcr_plant_adc_counts(plant: *mut pcr_plant, index: c_int) -> c_int;
    pub fn pcr_plant_jaw_angle_rad(plant: *const pcr_plant, jaw: c_int) -> f64;
    pub fn pcr_plant_save_file(params: *const pcr_plant_params, path: *const c_char) -> c_int;
    pub fn pcr_plant_load_file(params: *mut pcr_plant_params, path: *const c_char) -> c_int;

    pub fn pcr_shield_bus_create(base_address: u8, count: u8) -> *mut pcr_shield_bus;
    pub fn pcr_shield_bus_destroy(bus: *mut pcr_shield_bus);
    pub fn pcr_shield_bus_transaction(
        bus: *mut pcr_shield_bus,
        address7: u8,
        data: *const u8,
        len: u16,
    ) -> bool;
    #[cfg(test)]
    pub fn pcr_shield_motor_duty(bus: *const pcr_shield_bus, shield: c_int, motor: c_int) -> f64;

    pub fn pcr_board_storage_size() -> usize;
    pub fn pcr_board_storage_align() -> usize;
    pub fn pcr_board_init(storage: *mut c_void, hal: *const pcr_hal) -> *mut pcr_board;
    pub fn pcr_board_poll(board: *mut pcr_board);
    pub fn pcr_board_state(board: *const pcr_board) -> u8;
    pub fn pcr_board_faults(board: *const pcr_board) -> u16;
}

#[cfg(test)]
mod tests {
    #[test]
    fn layout_matches_c() {
        // SAFETY: a plain size query.
        let c_size = unsafe { super::pcr_plant_params_size() };
        assert_eq!(std::mem::size_of::<super::pcr_plant_params>(), c_size);
    }
}
