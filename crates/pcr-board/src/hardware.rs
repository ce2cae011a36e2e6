//! The emulated Mega's peripherals behind the firmware's `pcr_hal`: clock,
//! ADC (the plant's potentiometers on A0..), I2C (the three Motor Shield
//! models), UART, EEPROM and GPIO (the plant's HX711 load cells).

use std::ffi::c_void;
use std::ptr::NonNull;

use crate::ffi;
use crate::plant::Plant;
use crate::uart::Uart;

/// ATmega2560 EEPROM size.
pub const EEPROM_BYTES: u16 = 4096;
/// Erased EEPROM reads 0xFF.
const EEPROM_ERASED: u8 = 0xFF;

/// The Motor Shields on the I2C bus (owns the C model).
pub struct ShieldBus {
    raw: NonNull<ffi::pcr_shield_bus>,
}

// SAFETY: the bus is plain data owned exclusively by this value.
unsafe impl Send for ShieldBus {}

impl ShieldBus {
    /// `count` shields at consecutive addresses from `base_address`, in their power-on state.
    pub fn new(base_address: u8, count: u8) -> Option<Self> {
        // SAFETY: plain constructor; ownership of the result is taken here.
        let raw = unsafe { ffi::pcr_shield_bus_create(base_address, count) };
        NonNull::new(raw).map(|raw| Self { raw })
    }

    /// One whole I2C write transaction; true if every byte was acknowledged.
    pub fn write(&mut self, address7: u8, data: &[u8]) -> bool {
        let Ok(len) = u16::try_from(data.len()) else {
            return false;
        };
        // SAFETY: raw is live and data is valid for len bytes.
        unsafe { ffi::pcr_shield_bus_transaction(self.raw.as_ptr(), address7, data.as_ptr(), len) }
    }

    /// Signed duty of motor M`motor` (1..4) on shield `shield`.
    #[cfg(test)]
    pub fn motor_duty(&self, shield: usize, motor: usize) -> f64 {
        let (Ok(s), Ok(m)) = (i32::try_from(shield), i32::try_from(motor)) else {
            return 0.0;
        };
        // SAFETY: raw is live; the C side range-checks.
        unsafe { ffi::pcr_shield_motor_duty(self.raw.as_ptr(), s, m) }
    }

    /// Drive every plant actuator from the motor it is wired to.
    pub fn drive(&self, plant: &mut Plant) {
        // SAFETY: both are live C objects.
        unsafe { ffi::pcr_plant_drive_from_shields(plant.raw(), self.raw.as_ptr()) }
    }
}

impl Drop for ShieldBus {
    fn drop(&mut self) {
        // SAFETY: raw came from pcr_shield_bus_create and is freed once.
        unsafe { ffi::pcr_shield_bus_destroy(self.raw.as_ptr()) }
    }
}

/// Everything the firmware touches through its HAL.
pub struct Hardware {
    /// The actuators.
    pub plant: Plant,
    /// The three Motor Shields.
    pub shields: ShieldBus,
    /// UART0 (the USB serial).
    pub uart: Uart,
    /// EEPROM contents; survives board resets.
    pub eeprom: Vec<u8>,
    /// Microseconds since boot as the firmware's clock shows them.
    pub micros: u32,
    /// Board time in seconds, the clock of the GPIO models (it does not wrap like `micros`).
    pub time_s: f64,
    /// I2C transactions nobody acknowledged.
    pub i2c_nacks: u64,
}

impl Hardware {
    /// Fresh hardware: erased EEPROM, clock at zero.
    pub fn new(plant: Plant, shields: ShieldBus, uart: Uart) -> Self {
        Self {
            plant,
            shields,
            uart,
            eeprom: vec![EEPROM_ERASED; usize::from(EEPROM_BYTES)],
            micros: 0,
            time_s: 0.0,
            i2c_nacks: 0,
        }
    }
}

/// # Safety
/// `ctx` must be the `*mut Hardware` the HAL was built with, with no other
/// live reference to it (the firmware calls back only from inside poll).
unsafe fn hardware<'a>(ctx: *mut c_void) -> &'a mut Hardware {
    // SAFETY: guaranteed by the caller.
    unsafe { &mut *ctx.cast::<Hardware>() }
}

unsafe extern "C" fn hal_micros(ctx: *mut c_void) -> u32 {
    // SAFETY: ctx is the Hardware (see `hardware`).
    unsafe { hardware(ctx) }.micros
}

unsafe extern "C" fn hal_adc_read(ctx: *mut c_void, channel: u8) -> u16 {
    // SAFETY: as above.
    let hw = unsafe { hardware(ctx) };
    let channel = usize::from(channel);
    if channel < hw.plant.actuator_count() {
        hw.plant.adc_counts(channel)
    } else {
        0
    }
}

unsafe extern "C" fn hal_i2c_write(ctx: *mut c_void, addr: u8, data: *const u8, len: u8) -> bool {
    // SAFETY: as above.
    let hw = unsafe { hardware(ctx) };
    let bytes: &[u8] = if data.is_null() || len == 0 {
        &[]
    } else {
        // SAFETY: the HAL contract: data points at len readable bytes.
        unsafe { std::slice::from_raw_parts(data, usize::from(len)) }
    };
    let ack = hw.shields.write(addr, bytes);
    if !ack {
        hw.i2c_nacks += 1;
    }
    ack
}

unsafe extern "C" fn hal_serial_read(ctx: *mut c_void) -> i16 {
    // SAFETY: as above.
    unsafe { hardware(ctx) }.uart.read().map_or(-1, i16::from)
}

unsafe extern "C" fn hal_serial_tx_space(ctx: *mut c_void) -> u16 {
    // SAFETY: as above.
    let space = unsafe { hardware(ctx) }.uart.tx_space();
    u16::try_from(space).unwrap_or(u16::MAX)
}

unsafe extern "C" fn hal_serial_write(ctx: *mut c_void, data: *const u8, len: u16) {
    if data.is_null() || len == 0 {
        return;
    }
    // SAFETY: as above; data points at len readable bytes.
    let (hw, bytes) = unsafe {
        (
            hardware(ctx),
            std::slice::from_raw_parts(data, usize::from(len)),
        )
    };
    hw.uart.write(bytes);
}

unsafe extern "C" fn hal_eeprom_read(ctx: *mut c_void, addr: u16) -> u8 {
    // SAFETY: as above.
    let hw = unsafe { hardware(ctx) };
    hw.eeprom
        .get(usize::from(addr))
        .copied()
        .unwrap_or(EEPROM_ERASED)
}

unsafe extern "C" fn hal_eeprom_write(ctx: *mut c_void, addr: u16, value: u8) {
    // SAFETY: as above.
    let hw = unsafe { hardware(ctx) };
    if let Some(cell) = hw.eeprom.get_mut(usize::from(addr)) {
        *cell = value;
    }
}

/// Pin modes change nothing in the plant: its DOUT models drive whatever the mode, and an
/// input's level is what `hal_gpio_read` reports.
unsafe extern "C" fn hal_gpio_mode(_ctx: *mut c_void, _pin: u8, _output: bool) {}

unsafe extern "C" fn hal_gpio_write(ctx: *mut c_void, pin: u8, high: bool) {
    // SAFETY: as above.
    let hw = unsafe { hardware(ctx) };
    hw.plant.gpio_write(pin, high, hw.time_s);
}

unsafe extern "C" fn hal_gpio_read(ctx: *mut c_void, pin: u8) -> bool {
    // SAFETY: as above.
    let hw = unsafe { hardware(ctx) };
    hw.plant.gpio_read(pin, hw.time_s)
}

/// A HAL table whose every function reaches `hardware`.
///
/// # Safety
/// `hardware` must stay valid (and not be moved) for as long as the table is used.
pub unsafe fn hal_for(hardware: *mut Hardware, reset_cause: u8) -> ffi::pcr_hal {
    ffi::pcr_hal {
        ctx: hardware.cast::<c_void>(),
        micros: Some(hal_micros),
        adc_read: Some(hal_adc_read),
        i2c_write: Some(hal_i2c_write),
        serial_read: Some(hal_serial_read),
        serial_tx_space: Some(hal_serial_tx_space),
        serial_write: Some(hal_serial_write),
        eeprom_read: Some(hal_eeprom_read),
        eeprom_write: Some(hal_eeprom_write),
        gpio_mode: Some(hal_gpio_mode),
        gpio_write: Some(hal_gpio_write),
        gpio_read: Some(hal_gpio_read),
        eeprom_size: EEPROM_BYTES,
        reset_cause,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIELD_1: u8 = FIRST_SHIELD + 1;
    const FIRST_SHIELD: u8 = 0x60;

    fn bus() -> ShieldBus {
        let mut bus = ShieldBus::new(FIRST_SHIELD, 3).unwrap();
        // Wake shield 1 with auto-increment, as the firmware's driver does.
        assert!(bus.write(SHIELD_1, &[0x00, 0x20]));
        bus
    }

    /// ON_L, ON_H, OFF_L, OFF_H of one channel.
    fn channel(on: u16, off: u16) -> [u8; 4] {
        [on as u8, (on >> 8) as u8, off as u8, (off >> 8) as u8]
    }

    #[test]
    fn motors_follow_the_adafruit_channel_map_and_tb6612_truth_table() {
        let mut bus = bus();
        let full_on = channel(0x1000, 0);
        let full_off = channel(0, 0x1000);
        // M3 = PWM 2, IN2 3, IN1 4: one burst from LED2 (0x06 + 8).
        let mut burst = vec![0x0E];
        burst.extend(channel(0, 1024)); // PWM 25 %
        burst.extend(full_off); // IN2 low
        burst.extend(full_on); // IN1 high
        assert!(bus.write(SHIELD_1, &burst));
        assert!((bus.motor_duty(1, 3) - 0.25).abs() < 1e-12);
        assert_eq!(bus.motor_duty(1, 1), 0.0, "other motors untouched");
        assert_eq!(bus.motor_duty(0, 3), 0.0, "other shields untouched");
        // Reverse: IN2 high, IN1 low.
        let mut reverse = vec![0x12];
        reverse.extend(full_on);
        reverse.extend(full_off);
        assert!(bus.write(SHIELD_1, &reverse));
        assert!((bus.motor_duty(1, 3) + 0.25).abs() < 1e-12);
        // Short brake: both high.
        assert!(bus.write(SHIELD_1, &[0x16, 0x00, 0x10, 0x00, 0x00]));
        assert_eq!(bus.motor_duty(1, 3), 0.0);
    }

    #[test]
    fn a_motor_with_crossed_leads_runs_its_rod_against_the_duty() {
        let mut bus = bus();
        // Shield 1's M3 at 25 % forward (as above).
        let mut burst = vec![0x0E];
        burst.extend(channel(0, 1024));
        burst.extend(channel(0, 0x1000));
        burst.extend(channel(0x1000, 0));
        assert!(bus.write(SHIELD_1, &burst));
        let travel = |reversed: bool| {
            let mut config = crate::PlantConfig::shipped().unwrap();
            let wiring = &mut config.actuators[0];
            (wiring.shield, wiring.motor, wiring.motor_reversed) = (1, 3, reversed);
            let mut plant = Plant::new(&config.to_params().unwrap()).unwrap();
            let start = plant.position_m(0);
            for _ in 0..(0.5 / plant.step_s()) as usize {
                bus.drive(&mut plant);
                plant.step();
            }
            plant.position_m(0) - start
        };
        let (straight, crossed) = (travel(false), travel(true));
        assert!(straight > 1e-4, "{straight}");
        assert!(
            (crossed + straight).abs() < 1e-6,
            "{crossed} against {straight}"
        );
    }

    #[test]
    fn without_auto_increment_every_byte_lands_in_one_register() {
        let mut bus = ShieldBus::new(FIRST_SHIELD, 3).unwrap();
        assert!(bus.write(FIRST_SHIELD, &[0x00, 0x00])); // awake, AI off
                                                         // M1 = PWM 8 (0x26..0x29), IN2 9, IN1 10 (0x2E..0x31): IN1 full on.
        assert!(bus.write(FIRST_SHIELD, &[0x2F, 0x10]));
        assert!(bus.write(FIRST_SHIELD, &[0x31, 0x00]));
        // Without AI a multi-byte write keeps overwriting the register it names:
        // OFF_H (0x29) keeps its power-on full-off bit, so the PWM stays off.
        assert!(bus.write(FIRST_SHIELD, &[0x28, 0x55, 0x00]));
        assert_eq!(bus.motor_duty(0, 1), 0.0);
        assert!(bus.write(FIRST_SHIELD, &[0x29, 0x08])); // OFF = 2048: 50 %
        assert!((bus.motor_duty(0, 1) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn sleep_silences_outputs_and_missing_addresses_nack() {
        let mut bus = bus();
        let mut burst = vec![0x0E];
        burst.extend(channel(0, 2048));
        burst.extend(channel(0, 0x1000));
        burst.extend(channel(0x1000, 0));
        assert!(bus.write(SHIELD_1, &burst));
        assert!(bus.motor_duty(1, 3) > 0.0);
        assert!(bus.write(SHIELD_1, &[0x00, 0x30])); // SLEEP
        assert_eq!(bus.motor_duty(1, 3), 0.0);
        assert!(!bus.write(0x63, &[0x00, 0x20]), "no fourth shield");
        assert!(!bus.write(0x40, &[0x00]), "nothing at 0x40");
    }
}
