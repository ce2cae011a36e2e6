// Per-actuator control: potentiometer calibration, the PI position loop, and the
// tracking-error / stall monitors (docs/protocol.md Sec. 3 CONFIG_ACTUATOR and Sec. 4).
#ifndef PCR_CONTROL_H
#define PCR_CONTROL_H

#include <stdint.h>

#include "config.h"
#include "messages.h"

namespace pcr {

/// Full-scale PWM count of the PCA9685.
const int16_t kFullDuty = 4095;

/// The two-point pot calibration for a sum of `samples` ADC readings, prepared once per
/// configuration so a tick does no division.
struct Calibration {
    int32_t um_a;
    int32_t sum_a;  ///< adc_a * samples
    float um_per_unit;  ///< um per count of the sum: (um_b - um_a) / (adc_b - adc_a) / samples
};

/// Prepares the calibration of `c` for sums of `samples` readings (1 = a single reading).
Calibration prepare_calibration(const ActuatorConfig &c, uint16_t samples);

/// Position in micrometres for a sum of `samples` ADC readings (their mean, with the sub-count
/// resolution the sum keeps), linear through the two calibration points, rounded half away
/// from zero.
int32_t adc_to_um(const Calibration &cal, uint32_t adc_sum);

/// Moving average of one pot: the sums of the last `ticks` control ticks' readings
/// (CONFIG_POSITIONING `oversample` reads each). The wiper noise dithers the 10-bit ADC, so
/// the mean of many readings resolves the position finer than one count; the price is a lag
/// of (ticks - 1) / 2 ticks, the same on every actuator given the same `ticks`.
struct PositionFilter {
    uint16_t tick_sums[kMaxFilterTicks];  ///< ring of the last `ticks` per-tick sums
    uint32_t total;                       ///< sum of the ring
    uint8_t next;                         ///< slot the next tick's sum replaces
    uint8_t ticks;                        ///< window length, 1..kMaxFilterTicks
    bool primed;                          ///< false until the first sum filled the ring
};

/// Empties the filter and sets its window (clamped to 1..kMaxFilterTicks); the next push
/// fills the whole window with its sum, so the average starts at the first reading.
void filter_reset(PositionFilter *f, uint8_t ticks);

/// Adds one tick's sum of readings; returns the sum over the window (ticks * oversample
/// readings).
uint32_t filter_push(PositionFilter *f, uint16_t tick_sum);

/// `target_um` clamped to the stroke limits; `*clamped` says whether it had to be.
int32_t clamp_to_stroke(const ActuatorConfig &c, int32_t target_um, bool *clamped);

/// The PI law of one actuator in PWM counts per micrometre and per tick, prepared once per
/// configuration and loop rate (an AVR float division costs ~30 us; a tick must not do ten).
struct PiGains {
    float kp_duty_per_um;
    float ki_duty_per_um_tick;
    float integral_limit_duty;
    float max_duty;
    int16_t min_duty;
    int32_t deadband_um;  ///< a moving loop brakes (settles) at or below this |error|
    int32_t restart_um;   ///< a settled loop drives again only above this |error| (deadband + hysteresis)
    uint8_t hold_restart_ticks;  ///< loop ticks of kHoldRestartMs (at least 1)
    uint8_t hold_lock_ticks;     ///< loop ticks of kHoldLockMs (at least 1)
    int32_t locked_restart_um;   ///< restart threshold of a locked hold (restart_um + hysteresis)
};

/// How long a loop that holds the target it settled on must see its error beyond the
/// restart threshold before it drives again, ms. The averaged pot still jitters by a few
/// um and a calibration offset can park the measured error just inside the threshold
/// (the soak: 19-25 um measured, 39 um true, for 4 s): without this the jitter crossed it
/// seconds after the operator let go and the rod moved 34 um with nobody engaged. A real
/// disturbance persists and is corrected 0.1 s later; a new target (moved by more than
/// the deadband since the loop settled) restarts at once, so tracking is unchanged.
const uint16_t kHoldRestartMs = 100;

/// How long a loop holds the target it settled on, at rest (no feedforward: a follower
/// carried by its leader is moving), before the hold locks, ms: from then on
/// it drives again only beyond `restart_um + hysteresis_um` (40 um as shipped), still for
/// kHoldRestartMs. A fast approach can coast to rest just past the restart threshold (the
/// hour's soak: a leg measured 26 +- 4 um off, with a 12 um pot offset, for 3 s, until the
/// jitter lasted 100 ms and the rod moved 39 um with nobody engaged; a cable, whose
/// averaged pot jitters by +- 20 um, the same by 23 um). An overshoot is corrected at once
/// or not at all: the L12's 100:1 gear does not move a braked rod by itself, so what
/// comes later is a push, and one beyond the locked threshold is corrected.
const uint16_t kHoldLockMs = 500;

/// Prepares the gains of `c` and the deadband hysteresis of `p` for a loop period of `dt_s`.
PiGains prepare_pi(const ActuatorConfig &c, const PositioningConfig &p, float dt_s);

/// State of one PI loop: the integral term, in PWM counts, and whether it has settled.
struct PiState {
    float integral_duty;
    bool settled;  ///< braked inside the deadband; stays so until |error| > restart_um
    int32_t settled_target_um;  ///< the target it settled on (a hold while within the deadband of it)
    uint8_t beyond_ticks;       ///< consecutive ticks of a hold beyond the restart threshold
    uint8_t held_ticks;         ///< ticks it has held that target (saturates at hold_lock_ticks)
};

/// A PI loop at rest: no integral (after a brake, a new configuration, or at start).
void pi_reset(PiState *state);

/// A loop started from braked, settled on `target_um`: it drives only once its error
/// exceeds the restart threshold (for kHoldRestartMs while the target stays there; the
/// locked threshold after kHoldLockMs).
void pi_start_settled(PiState *state, int32_t target_um);

/// Output of one PI step.
struct PiOutput {
    int16_t duty;  ///< signed PWM counts, -max_duty..max_duty; 0 = brake
    bool settled;  ///< |error| within the deadband
};

/// One PI step with anti-windup (integral clamp and conditional integration), saturation,
/// a deadband with hysteresis and minimum duty (docs/protocol.md, CONFIG_ACTUATOR and
/// CONFIG_POSITIONING): a moving loop settles once |error| <= deadband_um, a settled one
/// drives again only when |error| > restart_um, so noise around one threshold cannot make
/// the motor chatter. Settling clears the integral: a restart drives towards the target.
///
/// `feedforward_duty` is added to the PI output, settled or not: a follower gets its
/// leader's duty of this tick, so it moves as its leader does and the PI only corrects
/// the difference. While it is non-zero the minimum duty does not apply (the feedforward
/// already drives the motor past its static friction).
PiOutput pi_step(const PiGains &g, PiState *state, int32_t target_um, int32_t position_um,
                 int16_t feedforward_duty);

/// Tracking and stall watch of one actuator.
struct MotionMonitor {
    bool tracking_active;
    uint32_t tracking_since_ms;
    bool stall_active;
    uint32_t stall_since_ms;
    int32_t stall_from_um;
};

/// monitor_step bit: |error| stayed above tracking_limit_um for tracking_time_ms.
const uint8_t kMonitorTracking = 0x01;
/// monitor_step bit: drove at >= stall_duty without moving stall_um for stall_time_ms.
const uint8_t kMonitorStall = 0x02;

/// Forget any running window (after a brake, a new configuration, or fresh setpoints).
void monitor_reset(MotionMonitor *m);

/// Advances the monitor by one control tick; returns kMonitorTracking / kMonitorStall bits
/// for conditions that have lasted their configured time.
uint8_t monitor_step(const ActuatorConfig &c, MotionMonitor *m, uint32_t now_ms, int32_t error_um,
                     int32_t position_um, int16_t duty);

/// True if the raw reading sits within the configured margin of a rail (open wire).
bool pot_reading_implausible(const ActuatorConfig &c, uint16_t adc);

}  // namespace pcr

#endif
