// Calibration, PI law and the tracking / stall monitors.
#include "check.h"
#include "config.h"
#include "control.h"

namespace {

pcr::ActuatorConfig leg() {
    pcr::Config c;
    pcr::default_config(&c);
    return c.actuators[0];
}

pcr::PositioningConfig no_hysteresis() {
    pcr::PositioningConfig p = {0, 1, 1, 0, pcr::kNoLeader};
    return p;
}

/// The shipped leg loop's deadband (10 um) and hysteresis (15 um: restarts beyond 25 um).
pcr::ActuatorConfig shipped_leg() {
    pcr::ActuatorConfig c = leg();
    c.deadband_um = 10;
    return c;
}

pcr::PositioningConfig shipped_hysteresis() {
    pcr::PositioningConfig p = no_hysteresis();
    p.hysteresis_um = 15;
    return p;
}

}  // namespace

TEST(calibration_is_linear_through_both_points_and_rounds) {
    pcr::ActuatorConfig c = leg();
    c.adc_a = 100;
    c.um_a = 0;
    c.adc_b = 900;
    c.um_b = 10000;  // 12.5 um per count
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), 100), 0);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), 900), 10000);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), 500), 5000);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), 101), 13);   // 12.5 rounds away from zero
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), 99), -13);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), 1023), 11538);  // 923 counts * 12.5 = 11537.5
    c.adc_a = 1000;  // a pot wired the other way round
    c.um_a = -1500;
    c.adc_b = 20;
    c.um_b = 48500;
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), 1000), -1500);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), 20), 48500);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), 510), 23500);
}

TEST(averaged_readings_resolve_the_position_finer_than_one_count) {
    pcr::ActuatorConfig c = leg();
    c.adc_a = 100;
    c.um_a = 0;
    c.adc_b = 900;
    c.um_b = 10000;  // 12.5 um per count
    const uint8_t oversample = 4, ticks = 8;
    pcr::Calibration cal = pcr::prepare_calibration(c, oversample * ticks);
    pcr::PositionFilter f;
    pcr::filter_reset(&f, ticks);
    // The rod sits at 500.25 counts: noise dithers the reads between 500 and 501, one in four high.
    uint32_t sum = 0;
    for (int tick = 0; tick < 3 * ticks; ++tick) sum = pcr::filter_push(&f, 500 + 500 + 500 + 501);
    CHECK_EQ(sum, uint32_t(8 * 2001));
    CHECK_EQ(pcr::adc_to_um(cal, sum), 5003);  // 400.25 counts * 12.5 = 5003.125; one reading says 5000 or 5013
    // The window starts full at the first tick (no ramp up from zero) ...
    pcr::filter_reset(&f, ticks);
    CHECK_EQ(pcr::adc_to_um(cal, pcr::filter_push(&f, 4 * 600)), 6250);
    // ... and a step needs the whole window to pass: halfway after ticks / 2, all of it after ticks.
    for (int tick = 0; tick < ticks / 2; ++tick) sum = pcr::filter_push(&f, 4 * 608);
    CHECK_EQ(pcr::adc_to_um(cal, sum), 6300);
    for (int tick = 0; tick < ticks / 2; ++tick) sum = pcr::filter_push(&f, 4 * 608);
    CHECK_EQ(pcr::adc_to_um(cal, sum), 6350);
    // One tick of one reading is the plain calibration.
    pcr::filter_reset(&f, 1);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), pcr::filter_push(&f, 613)), 6413);  // 6412.5 rounds up
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c, 1), pcr::filter_push(&f, 500)), 5000);
    // Windows beyond the storage are clamped, not overrun.
    pcr::filter_reset(&f, 200);
    CHECK_EQ(int(f.ticks), int(pcr::kMaxFilterTicks));
}

TEST(setpoints_are_clamped_to_the_stroke) {
    pcr::ActuatorConfig c = leg();
    c.stroke_min_um = 200;
    c.stroke_max_um = 9800;
    bool clamped = true;
    CHECK_EQ(pcr::clamp_to_stroke(c, 5000, &clamped), 5000);
    CHECK(!clamped);
    CHECK_EQ(pcr::clamp_to_stroke(c, 10500, &clamped), 9800);
    CHECK(clamped);
    CHECK_EQ(pcr::clamp_to_stroke(c, -3, &clamped), 200);
    CHECK(clamped);
}

TEST(pi_output_is_zero_inside_the_deadband_and_clears_the_integral) {
    pcr::ActuatorConfig c = leg();
    c.deadband_um = 30;
    pcr::PiState s = {400.0f, false, 0, 0, 0};
    pcr::PiOutput out = pcr::pi_step(pcr::prepare_pi(c, no_hysteresis(), 0.004f), &s, 5000, 5030, 0);
    CHECK_EQ(out.duty, 0);
    CHECK(out.settled);
    CHECK(s.integral_duty == 0.0f);
    pcr::PiState fresh = {0.0f, false, 0, 0, 0};
    out = pcr::pi_step(pcr::prepare_pi(c, no_hysteresis(), 0.004f), &fresh, 5000, 5031, 0);
    CHECK(!out.settled);
    CHECK(out.duty < 0);
}

TEST(deadband_hysteresis_settles_at_the_deadband_and_restarts_only_beyond_the_hysteresis) {
    pcr::ActuatorConfig c = leg();
    c.deadband_um = 10;
    pcr::PositioningConfig p = no_hysteresis();
    p.hysteresis_um = 15;  // restarts beyond 25 um
    pcr::PiGains g = pcr::prepare_pi(c, p, 0.004f);
    pcr::PiState s = {0.0f, false, 0, 0, 0};
    CHECK(pcr::pi_step(g, &s, 5000, 4980, 0).duty > 0);  // 20 um away and moving: keeps driving
    CHECK(!s.settled);
    pcr::PiOutput out = pcr::pi_step(g, &s, 5000, 4990, 0);  // reached the deadband: brakes
    CHECK(out.settled && out.duty == 0);
    for (int32_t at = 4990; at >= 4975; --at) {  // noise or a small setpoint step up to 25 um: stays braked
        out = pcr::pi_step(g, &s, 5000, at, 0);
        CHECK(out.settled && out.duty == 0);
    }
    CHECK(pcr::pi_step(g, &s, 5000, 5025, 0).duty == 0);  // on either side
    // A new target beyond deadband + hysteresis drives again at once ...
    out = pcr::pi_step(g, &s, 5100, 5074, 0);
    CHECK(!out.settled && out.duty > 0);
    out = pcr::pi_step(g, &s, 5100, 5089, 0);  // ... all the way back into the deadband, not just inside 25 um
    CHECK(!out.settled && out.duty > 0);
    CHECK(pcr::pi_step(g, &s, 5100, 5090, 0).settled);
    // Without hysteresis the same loop restarts as soon as a new target leaves the deadband.
    pcr::PiGains plain = pcr::prepare_pi(c, no_hysteresis(), 0.004f);
    pcr::PiState t = {0.0f, false, 0, 0, 0};
    CHECK(pcr::pi_step(plain, &t, 5000, 4990, 0).settled);
    CHECK(!pcr::pi_step(plain, &t, 5020, 5009, 0).settled);
    // A reset loop (fresh setpoints, a fault) drives to the deadband, not to the hysteresis band.
    pcr::pi_reset(&s);
    CHECK(!pcr::pi_step(g, &s, 5000, 5020, 0).settled);
}

TEST(a_loop_restarting_past_its_target_drives_back_not_on_along_its_approach) {
    // A long approach from below winds the integral up to its limit; the loop settles just
    // short of the target, noise or creep then puts it 26 um past: the restart must drive
    // down, towards the target. With the approach's integral kept it drove up, away from
    // it, at ~1000 duty (the soak's leg hunting ~40 um around a held setpoint).
    pcr::ActuatorConfig c = shipped_leg();
    pcr::PositioningConfig p = shipped_hysteresis();
    pcr::PiGains g = pcr::prepare_pi(c, p, 0.004f);
    pcr::PiState s = {0.0f, false, 0, 0, 0};
    for (int tick = 0; tick < 5000; ++tick) pcr::pi_step(g, &s, 5000, 4950, 0);
    CHECK(s.integral_duty >= g.integral_limit_duty - 1.0f);
    CHECK(pcr::pi_step(g, &s, 5000, 4992, 0).settled);
    pcr::PiOutput out = {0, true};
    for (int tick = 0; tick < g.hold_restart_ticks; ++tick) out = pcr::pi_step(g, &s, 5000, 5026, 0);
    CHECK(!out.settled);
    CHECK(out.duty < 0);
    CHECK(out.duty <= -g.min_duty);
}

TEST(a_held_target_restarts_only_on_an_error_that_lasts_not_on_the_pots_jitter) {
    // Settled on its target, the averaged pot reads 19-25 um off with a calibration offset
    // and jitters across the 25 um restart threshold now and then (the soak: the rod moved
    // 34 um four seconds after the operator let go). Holding that target, only an error
    // beyond the threshold for kHoldRestartMs restarts the loop.
    pcr::ActuatorConfig c = shipped_leg();
    pcr::PositioningConfig p = shipped_hysteresis();
    pcr::PiGains g = pcr::prepare_pi(c, p, 0.004f);
    CHECK_EQ(int(g.hold_restart_ticks), 25);  // 100 ms at 250 Hz
    pcr::PiState s = {0.0f, false, 0, 0, 0};
    CHECK(pcr::pi_step(g, &s, 5000, 4995, 0).settled);
    for (int tick = 0; tick < 2500; ++tick) {  // 10 s of jitter: beyond 25 um every 7th tick
        int32_t at = tick % 7 == 3 ? 4973 : 4979;
        pcr::PiOutput out = pcr::pi_step(g, &s, 5000, at, 0);
        CHECK(out.settled && out.duty == 0);
    }
    // A real disturbance lasts: braked for the hold time, then it drives back (the hold
    // has locked: beyond 40 um).
    for (int tick = 1; tick < g.hold_restart_ticks; ++tick) CHECK(pcr::pi_step(g, &s, 5000, 4950, 0).settled);
    pcr::PiOutput out = pcr::pi_step(g, &s, 5000, 4950, 0);
    CHECK(!out.settled && out.duty > 0);
    // A loop started from braked holds the target it was started on.
    pcr::pi_start_settled(&s, 5000);
    CHECK(pcr::pi_step(g, &s, 5000, 4973, 0).settled);
    CHECK(!pcr::pi_step(g, &s, 5040, 5000, 0).settled);  // a new target: at once
    // At 1 kHz the hold is 100 ticks; at 10 Hz one.
    CHECK_EQ(int(pcr::prepare_pi(c, p, 0.001f).hold_restart_ticks), 100);
    CHECK_EQ(int(pcr::prepare_pi(c, p, 0.1f).hold_restart_ticks), 1);
}

TEST(an_overshoot_is_corrected_at_once_or_not_at_all) {
    // A fast approach coasts to rest 26 um past its target as the pot reads it, just over
    // the 25 um restart threshold, and the averaged pot jitters by a few um (the hour's
    // soak: the rod moved 39 um three seconds after the operator let go). Within the lock
    // time a lasting error restarts the loop; once the hold has locked, only an error
    // beyond 40 um (a push) does.
    pcr::ActuatorConfig c = shipped_leg();
    pcr::PositioningConfig p = shipped_hysteresis();
    pcr::PiGains g = pcr::prepare_pi(c, p, 0.004f);
    CHECK_EQ(int(g.hold_lock_ticks), 125);  // 500 ms at 250 Hz
    CHECK_EQ(g.locked_restart_um, 40);
    auto jitter = [](int tick) { return tick % 5 == 2 ? 4978 : 4973; };  // 22-27 um off
    pcr::PiState s = {0.0f, false, 0, 0, 0};
    CHECK(pcr::pi_step(g, &s, 5000, 4991, 0).settled);
    int restarted_at = -1;
    for (int tick = 0; tick < g.hold_lock_ticks && restarted_at < 0; ++tick) {
        if (!pcr::pi_step(g, &s, 5000, 4973, 0).settled) restarted_at = tick;
    }
    CHECK_EQ(restarted_at, g.hold_restart_ticks - 1);  // a lasting overshoot: at once
    CHECK(pcr::pi_step(g, &s, 5000, 4991, 0).settled);
    for (int tick = 0; tick < 2500; ++tick) {  // 10 s past the lock time, jittering across 25 um
        pcr::PiOutput out = pcr::pi_step(g, &s, 5000, tick < g.hold_lock_ticks ? 4991 : jitter(tick), 0);
        CHECK(out.settled && out.duty == 0);
    }
    for (int tick = 0; tick < 250; ++tick) CHECK(pcr::pi_step(g, &s, 5000, 4962, 0).settled);  // 38 um
    for (int tick = 1; tick < g.hold_restart_ticks; ++tick) CHECK(pcr::pi_step(g, &s, 5000, 4958, 0).settled);
    CHECK(!pcr::pi_step(g, &s, 5000, 4958, 0).settled);  // 42 um for 100 ms: a push, corrected
    // A new target unlocks: it settles afresh and the lock time starts again.
    CHECK(pcr::pi_step(g, &s, 5000, 4992, 0).settled);
    CHECK(!pcr::pi_step(g, &s, 5100, 4992, 0).settled);
    CHECK(pcr::pi_step(g, &s, 5100, 5095, 0).settled);
    for (int tick = 1; tick < g.hold_restart_ticks; ++tick) CHECK(pcr::pi_step(g, &s, 5100, 5070, 0).settled);
    CHECK(!pcr::pi_step(g, &s, 5100, 5070, 0).settled);  // 30 um, within the lock time
    // A follower carried by its leader's feedforward is moving: its hold never locks.
    pcr::PiState f = {0.0f, false, 0, 0, 0};
    CHECK(pcr::pi_step(g, &f, 5000, 4995, 0).settled);
    for (int tick = 0; tick < 500; ++tick) CHECK(pcr::pi_step(g, &f, 5000, 4995, 900).settled);
    for (int tick = 1; tick < g.hold_restart_ticks; ++tick) CHECK(pcr::pi_step(g, &f, 5000, 4970, 900).settled);
    CHECK(!pcr::pi_step(g, &f, 5000, 4970, 900).settled);
}

TEST(pi_is_proportional_plus_integral_with_minimum_duty) {
    pcr::ActuatorConfig c = leg();
    c.kp_per_mm = 0.5f;
    c.ki_per_mm_s = 1.0f;
    c.integral_limit = 1.0f;
    c.min_duty = 0;
    c.deadband_um = 0;
    pcr::PiState s = {0.0f, false, 0, 0, 0};
    // e = 1 mm: P = 0.5, I after one 0.1 s step = 0.1 -> 0.6 * 4095 = 2457
    pcr::PiOutput out = pcr::pi_step(pcr::prepare_pi(c, no_hysteresis(), 0.1f), &s, 2000, 1000, 0);
    CHECK_EQ(out.duty, 2457);
    CHECK(s.integral_duty > 409.4f && s.integral_duty < 409.6f);  // 0.1 of full duty
    c.min_duty = 800;
    pcr::PiState zero = {0.0f, false, 0, 0, 0};
    out = pcr::pi_step(pcr::prepare_pi(c, no_hysteresis(), 0.004f), &zero, 1000, 1100, 0);  // tiny output raised to the minimum, sign kept
    CHECK_EQ(out.duty, -800);
}

TEST(pi_saturates_and_does_not_wind_up) {
    pcr::ActuatorConfig c = leg();
    c.kp_per_mm = 2.0f;
    c.ki_per_mm_s = 5.0f;
    c.integral_limit = 0.3f;
    c.max_duty = 3000;
    pcr::PiState s = {0.0f, false, 0, 0, 0};
    pcr::PiOutput out = {0, false};
    for (int i = 0; i < 1000; ++i) out = pcr::pi_step(pcr::prepare_pi(c, no_hysteresis(), 0.004f), &s, 9000, 1000, 0);  // 8 mm for 4 s
    CHECK_EQ(out.duty, 3000);
    CHECK(s.integral_duty == 0.0f);  // saturated by P alone from the start: never integrated
    // Small error, not saturated: integral grows but stops at its clamp.
    for (int i = 0; i < 5000; ++i) out = pcr::pi_step(pcr::prepare_pi(c, no_hysteresis(), 0.004f), &s, 1100, 1000, 0);
    CHECK(s.integral_duty <= 0.3f * 4095 && s.integral_duty > 0.299f * 4095);
    CHECK_EQ(out.duty, 2048);  // P 0.2 + I 0.3 = 0.5 of full duty
}

TEST(tracking_fault_needs_the_error_for_the_whole_time) {
    pcr::ActuatorConfig c = leg();
    c.tracking_limit_um = 2000;
    c.tracking_time_ms = 1500;
    c.stall_time_ms = 0;
    pcr::MotionMonitor m;
    pcr::monitor_reset(&m);
    CHECK_EQ(pcr::monitor_step(c, &m, 1000, 2500, 0, 4095), 0);
    CHECK_EQ(pcr::monitor_step(c, &m, 2499, 2500, 0, 4095), 0);
    CHECK_EQ(pcr::monitor_step(c, &m, 2500, 2500, 0, 4095), pcr::kMonitorTracking);
    CHECK_EQ(pcr::monitor_step(c, &m, 2600, 1999, 0, 4095), 0);  // back within the limit: window restarts
    CHECK_EQ(pcr::monitor_step(c, &m, 2700, -2500, 0, -4095), 0);
    CHECK_EQ(pcr::monitor_step(c, &m, 4199, -2500, 0, -4095), 0);
    CHECK_EQ(pcr::monitor_step(c, &m, 4200, -2500, 0, -4095), pcr::kMonitorTracking);
    c.tracking_time_ms = 0;  // disabled
    pcr::monitor_reset(&m);
    CHECK_EQ(pcr::monitor_step(c, &m, 0, 9000, 0, 0), 0);
    CHECK_EQ(pcr::monitor_step(c, &m, 100000, 9000, 0, 0), 0);
}

TEST(stall_fault_needs_drive_without_motion) {
    pcr::ActuatorConfig c = leg();
    c.tracking_time_ms = 0;
    c.stall_duty = 2000;
    c.stall_um = 50;
    c.stall_time_ms = 500;
    pcr::MotionMonitor m;
    pcr::monitor_reset(&m);
    CHECK_EQ(pcr::monitor_step(c, &m, 0, 3000, 1000, 2500), 0);
    CHECK_EQ(pcr::monitor_step(c, &m, 499, 3000, 1049, 2500), 0);
    CHECK_EQ(pcr::monitor_step(c, &m, 500, 3000, 1049, 2500), pcr::kMonitorStall);
    pcr::monitor_reset(&m);
    // Moving by at least stall_um restarts the window: a slow but moving actuator never stalls.
    for (uint32_t t = 0; t < 5000; t += 100) CHECK_EQ(pcr::monitor_step(c, &m, t, 3000, int32_t(t / 8), 2500), 0);
    pcr::monitor_reset(&m);
    // Below stall_duty (e.g. holding near the target) never counts.
    for (uint32_t t = 0; t < 5000; t += 100) CHECK_EQ(pcr::monitor_step(c, &m, t, 100, 1000, 1999), 0);
    // A stall_duty above full duty can never be reached (it must not wrap to a negative int16).
    c.stall_duty = 40000;
    pcr::monitor_reset(&m);
    for (uint32_t t = 0; t < 5000; t += 100) CHECK_EQ(pcr::monitor_step(c, &m, t, 3000, 1000, -4095), 0);
}

TEST(pot_plausibility_flags_readings_at_the_rails) {
    pcr::ActuatorConfig c = leg();
    c.pot_margin_counts = 0;
    CHECK(!pcr::pot_reading_implausible(c, 0));
    c.pot_margin_counts = 3;
    CHECK(pcr::pot_reading_implausible(c, 2));
    CHECK(!pcr::pot_reading_implausible(c, 3));
    CHECK(!pcr::pot_reading_implausible(c, 1020));
    CHECK(pcr::pot_reading_implausible(c, 1021));
}

TEST(default_configuration_is_valid_and_validation_rejects_bad_fields) {
    pcr::Config cfg;
    pcr::default_config(&cfg);
    CHECK(pcr::board_config_valid(cfg.board));
    CHECK_EQ(cfg.board.watchdog_ms, 200);
    for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) CHECK(pcr::actuator_config_valid(cfg.actuators[i]));
    CHECK_EQ(cfg.actuators[0].um_b, 10000);
    CHECK_EQ(cfg.actuators[9].um_b, 50000);
    pcr::ActuatorConfig c = cfg.actuators[0];
    pcr::ActuatorConfig bad = c;
    bad.adc_b = bad.adc_a;
    CHECK(!pcr::actuator_config_valid(bad));
    bad = c;
    bad.stroke_max_um = bad.stroke_min_um;
    CHECK(!pcr::actuator_config_valid(bad));
    bad = c;
    bad.index = pcr::kActuatorCount;
    CHECK(!pcr::actuator_config_valid(bad));
    bad = c;
    bad.kp_per_mm = -1.0f;
    CHECK(!pcr::actuator_config_valid(bad));
    bad = c;
    bad.ki_per_mm_s = 1.0f / 0.0f;
    CHECK(!pcr::actuator_config_valid(bad));
    bad = c;
    bad.min_duty = uint16_t(bad.max_duty + 1);
    CHECK(!pcr::actuator_config_valid(bad));
    bad = c;
    bad.um_b = 300000;
    CHECK(!pcr::actuator_config_valid(bad));
    for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) CHECK(pcr::positioning_config_valid(cfg.positioning[i]));
    pcr::PositioningConfig q = cfg.positioning[9];
    CHECK_EQ(int(q.index), 9);
    q.oversample = 0;
    CHECK(!pcr::positioning_config_valid(q));
    q = cfg.positioning[9];
    q.oversample = uint8_t(pcr::kMaxOversample + 1);
    CHECK(!pcr::positioning_config_valid(q));
    q = cfg.positioning[9];
    q.filter_ticks = 0;
    CHECK(!pcr::positioning_config_valid(q));
    q = cfg.positioning[9];
    q.filter_ticks = uint8_t(pcr::kMaxFilterTicks + 1);
    CHECK(!pcr::positioning_config_valid(q));
    q = cfg.positioning[9];
    q.index = pcr::kActuatorCount;
    CHECK(!pcr::positioning_config_valid(q));
    q = cfg.positioning[9];
    q.hysteresis_um = 10001;
    CHECK(!pcr::positioning_config_valid(q));
    pcr::BoardConfig b = cfg.board;
    b.loop_rate_hz = 2000;
    CHECK(!pcr::board_config_valid(b));
    b = cfg.board;
    b.watchdog_ms = 10;
    CHECK(!pcr::board_config_valid(b));
}
