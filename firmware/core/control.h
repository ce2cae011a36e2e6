// Per-actuator control: potentiometer calibration, the PI position loop, and the
// tracking-error / stall monitors (docs/protocol.md Sec. 3 CONFIG_ACTUATOR and Sec. 4).
#ifndef PCR_CONTROL_H
#define PCR_CONTROL_H

#include <stdint.h>

#include "messages.h"

namespace pcr {

/// Full-scale PWM count of the PCA9685.
const int16_t kFullDuty = 4095;

/// The two-point pot calibration, prepared once per configuration so a tick does no division.
struct Calibration {
    int32_t um_a;
    int16_t adc_a;
    float um_per_count;
};

/// Prepares the calibration of `c`.
Calibration prepare_calibration(const ActuatorConfig &c);

/// Position in micrometres for an ADC reading, linear through the two calibration points,
/// rounded half away from zero.
int32_t adc_to_um(const Calibration &cal, uint16_t adc);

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
    int32_t deadband_um;
};

/// Prepares the gains of `c` for a loop period of `dt_s`.
PiGains prepare_pi(const ActuatorConfig &c, float dt_s);

/// State of one PI loop: the integral term, in PWM counts.
struct PiState {
    float integral_duty;
};

/// A PI loop at rest: no integral (after a brake, a new configuration, or at start).
void pi_reset(PiState *state);

/// Output of one PI step.
struct PiOutput {
    int16_t duty;  ///< signed PWM counts, -max_duty..max_duty; 0 = brake
    bool settled;  ///< |error| within the deadband
};

/// One PI step with anti-windup (integral clamp and conditional integration), saturation,
/// deadband and minimum duty (docs/protocol.md, CONFIG_ACTUATOR).
PiOutput pi_step(const PiGains &g, PiState *state, int32_t target_um, int32_t position_um);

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
