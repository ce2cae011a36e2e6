//! The bounds of the session's safety keys that belong to the daemon's edges (board,
//! link, record, live view, tracker), each a named constant with the reason it has its value,
//! and the checks that report a value outside its bound at its key.
//!
//! The teleoperation core's bounds live with its settings
//! ([`pcr_teleop::settings`]); `docs/safety-settings.md` tables both.

use crate::error::KeyError;

/// Largest board watchdog, ms: the board must brake within 200 ms of the host falling
/// silent (the firmware accepts up to 10000, docs/protocol.md CONFIG_BOARD).
pub const WATCHDOG_MAX_MS: i64 = 200;

/// Smallest board watchdog the firmware accepts, ms (CONFIG_BOARD `watchdog_ms`).
pub const WATCHDOG_FIRMWARE_MIN_MS: i64 = 20;

/// PI loop rates the firmware accepts, Hz (CONFIG_BOARD `loop_rate_hz`).
pub const LOOP_RATE_HZ: (i64, i64) = (50, 1000);

/// TELEMETRY periods the firmware accepts, ms (CONFIG_BOARD `idle_telemetry_ms`, the
/// longest gap between two TELEMETRY frames in any state); the daemon further bounds it
/// by its telemetry timeout and its link-loss time.
pub const IDLE_TELEMETRY_MS: (i64, i64) = (10, 10_000);

/// Largest |position| of a calibration point or stroke limit, um: the firmware keeps
/// its calibration arithmetic in 32 bits (CONFIG_ACTUATOR).
pub const POSITION_LIMIT_UM: i64 = 250_000;

/// Largest ADC reading, counts: the Mega's ADC has 10 bits.
pub const ADC_MAX: i64 = 1023;

/// Analog inputs of the Mega 2560 (channels 0..=15).
pub const ADC_CHANNELS: i64 = 16;

/// Motor slots of three Motor Shields of four motors (0..=11).
pub const MOTOR_SLOTS: i64 = 12;

/// Largest PWM duty, counts: the PCA9685 has 12 bits.
pub const DUTY_MAX: i64 = 4095;

/// Largest deadband, um: the legs' positional accuracy is 0.1 mm (seed Sec. 3.8.1), and
/// 0.1 mm of leg error can twist the end effector by about 10 deg.
pub const DEADBAND_MAX_UM: i64 = 100;

/// Largest hysteresis the firmware accepts, um (CONFIG_POSITIONING).
pub const HYSTERESIS_MAX_UM: i64 = 10_000;

/// Pot readings per tick and ticks of averaging the firmware accepts
/// (CONFIG_POSITIONING `oversample`, `filter_ticks`).
pub const AVERAGING_MAX: i64 = 16;

/// Largest open-wire margin the firmware accepts, counts (CONFIG_ACTUATOR).
pub const POT_MARGIN_MAX: i64 = 127;

/// Fraction of an actuator's stroke that bounds its board tracking limit and its
/// per-frame step limit: a quarter stroke of error is a jam, not lag, and one corrupted
/// frame must not command more.
pub const STROKE_FRACTION: f64 = 0.25;

/// Longest board tracking-monitor window, ms: the board's monitor is the backstop
/// behind the daemon's own tracking check (which latches within 0.5 s); it must
/// tolerate the PI's start against static friction and still brake a runaway or jammed
/// actuator within 2 s. The shipped 1500 ms is the bench-tuned value.
pub const TRACKING_TIME_MAX_MS: i64 = 2000;

/// Longest board stall window, ms: a stalled motor draws stall current through its
/// TB6612 channel (1.2 A continuous, 3 A peak, hardware.md), so it must brake within 1 s.
pub const STALL_TIME_MAX_MS: i64 = 1000;

/// Largest stall distance, um: an actuator that moves 1 mm within the window is moving
/// slowly, not stalled.
pub const STALL_UM_MAX: i64 = 1000;

/// Largest proportional gain, per mm: full duty at 10 um of error, about one pot count
/// of a leg; beyond it the loop acts on pot noise.
pub const KP_MAX_PER_MM: f64 = 100.0;

/// Largest integral gain, per mm*s (same argument as [`KP_MAX_PER_MM`], per second).
pub const KI_MAX_PER_MM_S: f64 = 100.0;

/// Time of one `analogRead` on the Mega 2560, s (hardware.md: about 100 us).
pub const ADC_READ_S: f64 = 100e-6;

/// Fraction of a PI period the pot readings may take: the PI law and the I2C writes to
/// the Motor Shields need the rest (the config notes 3.4 ms of a 4 ms tick in simavr
/// with 22 readings).
pub const ADC_BUDGET_FRACTION: f64 = 0.5;

/// Largest span of a pot calibration over the whole ADC range, in strokes: the pot spans
/// the stroke (0.1-4.9 V of 5 V, about 1.04 strokes over 0..1023), so a calibration
/// spanning twice the stroke belongs to another actuator.
pub const CALIBRATION_SPAN_MAX_STROKES: f64 = 2.0;

/// Wire bytes of one TELEMETRY with six load cells (docs/protocol.md Sec. 5).
pub const TELEMETRY_WIRE_BYTES: f64 = 105.0;

/// UART bits per byte (8N1).
pub const BITS_PER_BYTE: f64 = 10.0;

/// UART rates, baud: the Mega's UART at 16 MHz runs from 9600 to 1 Mbaud.
pub const BAUD: (i64, i64) = (9600, 1_000_000);

/// Largest wait for the READY of a resetting board, ms: the bootloader takes 1-2 s.
pub const RESET_GRACE_MAX_MS: i64 = 10_000;

/// HELLO retry periods, ms: at least a frame time, at most a second.
pub const HELLO_INTERVAL_MS: (i64, i64) = (10, 1000);

/// Longest wait for READY, ms.
pub const READY_TIMEOUT_MAX_MS: i64 = 30_000;

/// CONFIG ACK waits, ms: a board answers within a frame time; waiting longer only
/// delays the reconnect.
pub const COMMAND_TIMEOUT_MS: (i64, i64) = (10, 5000);

/// Silent-link loss times, ms: a silent link is declared lost within the 0.5 s fault
/// latch bound, and never before 20 ms (0 would declare every link lost at once).
pub const SILENT_LOSS_MS: (i64, i64) = (20, 500);

/// TELEMETRY frames the board sends at least per `[teleop] telemetry_timeout_ms`
/// (`[board] idle_telemetry_ms` is the longest gap between two): so that up to three lost
/// frames in a row (0.1 % byte corruption loses one TELEMETRY in ten) never latch a
/// stale-telemetry fault.
pub const TELEMETRY_PER_TIMEOUT: u64 = 4;

/// Shortest and longest reconnect delays, ms.
pub const RECONNECT_MS: (i64, i64) = (10, 60_000);

/// Largest recording queue, messages (memory: several minutes of ticks).
pub const QUEUE_CAPACITY_MAX: i64 = 1_000_000;

/// Recording flush intervals, ms.
pub const FLUSH_INTERVAL_MS: (i64, i64) = (10, 60_000);

/// Smallest live-view (and pose-publisher) port: ports below 1024 need root.
pub const LIVE_VIEW_PORT_MIN: i64 = 1024;

/// Tracker stale limits, ms: at least a few frame periods of the fastest trackers PLUS
/// relays (NDI Vega, OptiTrack: 2.5-4 ms a frame), so a pose is not stale between two
/// frames; at most 0.5 s, the bound every fault latches within, so a tracker that stopped
/// is reported as soon as anything else would be.
pub const TRACKER_STALE_MS: (i64, i64) = (10, 500);

/// `lo <= value <= hi` for the integer key `key`, else an error saying why.
pub fn int_in(key: &str, value: i64, (lo, hi): (i64, i64), why: &str) -> Result<(), KeyError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(KeyError::new(
            key,
            format!("{value} is not in {lo}..={hi}: {why}"),
        ))
    }
}

/// `lo <= value <= hi` and finite for the real key `key`, else an error saying why.
pub fn real_in(key: &str, value: f64, (lo, hi): (f64, f64), why: &str) -> Result<(), KeyError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(KeyError::new(
            key,
            format!(
                "{} is not in [{lo}, {hi}]: {why}",
                pcr_teleop::settings_error::Shown(value)
            ),
        ))
    }
}

/// A zero that switches one of the board's monitors off is an error naming it.
pub fn monitor_on(key: &str, value: i64, monitor: &str) -> Result<(), KeyError> {
    if value == 0 {
        let name = key.rsplit('.').next().unwrap_or(key);
        return Err(KeyError::new(
            key,
            format!("{name} = 0 would switch the board's {monitor} off"),
        ));
    }
    Ok(())
}

/// `value` um, rounded to whole um (SI metres in, board micrometres out).
pub fn to_um(metres: f64) -> i64 {
    (metres * 1e6).round() as i64
}

/// Fastest bench-mode experiment, mm/s and deg/s (`[experiment] bench_speed_mm_s`,
/// `bench_speed_deg_s`): with nobody holding an input, a playlist moves no faster than
/// the way back's legs (1 mm/s) and the default jog rotation (5 deg/s).
pub const BENCH_SPEED_MAX: (f64, f64) = (1.0, 5.0);
