#include "control.h"

namespace pcr {

namespace {

/// Loop ticks of `ms` at a period of `dt_s`, rounded, within 1..255.
uint8_t ticks_of(uint16_t ms, float dt_s) {
    float ticks = float(ms) * 0.001f / dt_s + 0.5f;
    return ticks < 1.0f ? 1 : (ticks > 255.0f ? 255 : uint8_t(ticks));
}

int32_t abs32(int32_t x) { return x < 0 ? -x : x; }

float clampf(float x, float lo, float hi) { return x < lo ? lo : (x > hi ? hi : x); }

}  // namespace

Calibration prepare_calibration(const ActuatorConfig &c, uint16_t samples) {
    Calibration cal;
    cal.um_a = c.um_a;
    cal.sum_a = int32_t(c.adc_a) * int32_t(samples);
    float um_per_count = float(c.um_b - c.um_a) / float(int32_t(c.adc_b) - int32_t(c.adc_a));
    cal.um_per_unit = um_per_count / float(samples);
    return cal;
}

int32_t adc_to_um(const Calibration &cal, uint32_t adc_sum) {
    float offset = cal.um_per_unit * float(int32_t(adc_sum) - cal.sum_a);
    return cal.um_a + int32_t(offset < 0.0f ? offset - 0.5f : offset + 0.5f);
}

void filter_reset(PositionFilter *f, uint8_t ticks) {
    f->ticks = ticks < 1 ? 1 : (ticks > kMaxFilterTicks ? kMaxFilterTicks : ticks);
    f->total = 0;
    f->next = 0;
    f->primed = false;
}

uint32_t filter_push(PositionFilter *f, uint16_t tick_sum) {
    if (!f->primed) {
        for (uint8_t i = 0; i < f->ticks; ++i) f->tick_sums[i] = tick_sum;
        f->total = uint32_t(tick_sum) * f->ticks;
        f->primed = true;
        return f->total;
    }
    f->total = f->total - f->tick_sums[f->next] + tick_sum;
    f->tick_sums[f->next] = tick_sum;
    f->next = uint8_t(f->next + 1 == f->ticks ? 0 : f->next + 1);
    return f->total;
}

int32_t clamp_to_stroke(const ActuatorConfig &c, int32_t target_um, bool *clamped) {
    *clamped = target_um < c.stroke_min_um || target_um > c.stroke_max_um;
    if (target_um < c.stroke_min_um) return c.stroke_min_um;
    if (target_um > c.stroke_max_um) return c.stroke_max_um;
    return target_um;
}

PiGains prepare_pi(const ActuatorConfig &c, const PositioningConfig &p, float dt_s) {
    const float duty_per_mm = float(kFullDuty);  // gains are "fraction of full duty per mm"
    PiGains g;
    g.kp_duty_per_um = c.kp_per_mm * duty_per_mm * 0.001f;
    g.ki_duty_per_um_tick = c.ki_per_mm_s * duty_per_mm * 0.001f * dt_s;
    g.integral_limit_duty = c.integral_limit * float(kFullDuty);
    g.max_duty = float(c.max_duty);
    g.min_duty = int16_t(c.min_duty);
    g.deadband_um = int32_t(c.deadband_um);
    g.restart_um = int32_t(c.deadband_um) + int32_t(p.hysteresis_um);
    g.hold_restart_ticks = ticks_of(kHoldRestartMs, dt_s);
    g.hold_lock_ticks = ticks_of(kHoldLockMs, dt_s);
    g.locked_restart_um = g.restart_um + int32_t(p.hysteresis_um);
    return g;
}

void pi_reset(PiState *state) {
    state->integral_duty = 0.0f;
    state->settled = false;
    state->settled_target_um = 0;
    state->beyond_ticks = 0;
    state->held_ticks = 0;
}

void pi_start_settled(PiState *state, int32_t target_um) {
    pi_reset(state);
    state->settled = true;
    state->settled_target_um = target_um;
}

namespace {

/// Whether a settled loop stays braked this tick: within the restart threshold (the
/// locked one once it has held its target for the lock time), or beyond it for less
/// than the hold time while it holds the target it settled on.
bool stays_settled(const PiGains &g, PiState *state, int32_t target_um, int32_t error_um) {
    bool holding = abs32(target_um - state->settled_target_um) <= g.deadband_um;
    bool locked = holding && state->held_ticks >= g.hold_lock_ticks;
    if (holding && !locked) ++state->held_ticks;
    if (abs32(error_um) <= (locked ? g.locked_restart_um : g.restart_um)) {
        state->beyond_ticks = 0;
        return true;
    }
    if (!holding) return false;
    if (state->beyond_ticks < 255) ++state->beyond_ticks;
    return state->beyond_ticks < g.hold_restart_ticks;
}

}  // namespace

PiOutput pi_step(const PiGains &g, PiState *state, int32_t target_um, int32_t position_um,
                 int16_t feedforward_duty) {
    PiOutput out = {feedforward_duty, true};
    int32_t error_um = target_um - position_um;
    if (state->settled) {
        // A follower its leader carries is moving, not at rest: its hold does not lock.
        if (feedforward_duty != 0) state->held_ticks = 0;
        state->settled = stays_settled(g, state, target_um, error_um);
    } else if (abs32(error_um) <= g.deadband_um) {
        state->settled = true;
        state->settled_target_um = target_um;
        state->beyond_ticks = 0;
        state->held_ticks = 0;
    }
    if (state->settled) {
        // Braked, the lead screw holds the load. The integral wound up along the approach
        // pushed in its direction; kept, it would drive a restart a few um past the target
        // away from it (the rod hunted around a held setpoint by ~40 um, the soak): a
        // restart begins from the error alone.
        state->integral_duty = 0.0f;
        return out;
    }
    out.settled = false;
    float e = float(error_um);
    float p = g.kp_duty_per_um * e + float(feedforward_duty);
    float u = p + state->integral_duty;
    bool pushing_into_saturation = (u >= g.max_duty && e > 0.0f) || (u <= -g.max_duty && e < 0.0f);
    if (!pushing_into_saturation) {
        state->integral_duty =
            clampf(state->integral_duty + g.ki_duty_per_um_tick * e, -g.integral_limit_duty, g.integral_limit_duty);
        u = p + state->integral_duty;
    }
    u = clampf(u, -g.max_duty, g.max_duty);
    int16_t duty = int16_t(u < 0.0f ? u - 0.5f : u + 0.5f);
    if (feedforward_duty == 0 && duty > 0 && duty < g.min_duty) duty = g.min_duty;
    if (feedforward_duty == 0 && duty < 0 && duty > -g.min_duty) duty = int16_t(-g.min_duty);
    out.duty = duty;
    return out;
}

void monitor_reset(MotionMonitor *m) {
    m->tracking_active = false;
    m->tracking_since_ms = 0;
    m->stall_active = false;
    m->stall_since_ms = 0;
    m->stall_from_um = 0;
}

uint8_t monitor_step(const ActuatorConfig &c, MotionMonitor *m, uint32_t now_ms, int32_t error_um,
                     int32_t position_um, int16_t duty) {
    uint8_t result = 0;
    if (c.tracking_time_ms != 0 && abs32(error_um) > int32_t(c.tracking_limit_um)) {
        if (!m->tracking_active) {
            m->tracking_active = true;
            m->tracking_since_ms = now_ms;
        } else if (now_ms - m->tracking_since_ms >= c.tracking_time_ms) {
            result |= kMonitorTracking;
        }
    } else {
        m->tracking_active = false;
    }
    // Unsigned compare: stall_duty is a u16 and may exceed 4095 (never reached); as int16 it would go negative.
    uint16_t magnitude = uint16_t(duty < 0 ? -int32_t(duty) : int32_t(duty));
    if (c.stall_time_ms != 0 && magnitude >= c.stall_duty && magnitude > 0) {
        if (!m->stall_active || abs32(position_um - m->stall_from_um) >= int32_t(c.stall_um)) {
            m->stall_active = true;
            m->stall_since_ms = now_ms;
            m->stall_from_um = position_um;
        } else if (now_ms - m->stall_since_ms >= c.stall_time_ms) {
            result |= kMonitorStall;
        }
    } else {
        m->stall_active = false;
    }
    return result;
}

bool pot_reading_implausible(const ActuatorConfig &c, uint16_t adc) {
    if (c.pot_margin_counts == 0) return false;
    return adc < c.pot_margin_counts || adc > uint16_t(1023 - c.pot_margin_counts);
}

}  // namespace pcr
