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

}  // namespace

TEST(calibration_is_linear_through_both_points_and_rounds) {
    pcr::ActuatorConfig c = leg();
    c.adc_a = 100;
    c.um_a = 0;
    c.adc_b = 900;
    c.um_b = 10000;  // 12.5 um per count
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c), 100), 0);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c), 900), 10000);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c), 500), 5000);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c), 101), 13);   // 12.5 rounds away from zero
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c), 99), -13);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c), 1023), 11538);  // 923 counts * 12.5 = 11537.5
    c.adc_a = 1000;  // a pot wired the other way round
    c.um_a = -1500;
    c.adc_b = 20;
    c.um_b = 48500;
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c), 1000), -1500);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c), 20), 48500);
    CHECK_EQ(pcr::adc_to_um(pcr::prepare_calibration(c), 510), 23500);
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

TEST(pi_output_is_zero_inside_the_deadband_and_holds_the_integral) {
    pcr::ActuatorConfig c = leg();
    c.deadband_um = 30;
    pcr::PiState s = {400.0f};
    pcr::PiOutput out = pcr::pi_step(pcr::prepare_pi(c, 0.004f), &s, 5000, 5030);
    CHECK_EQ(out.duty, 0);
    CHECK(out.settled);
    CHECK(s.integral_duty == 400.0f);
    pcr::PiState fresh = {0.0f};
    out = pcr::pi_step(pcr::prepare_pi(c, 0.004f), &fresh, 5000, 5031);
    CHECK(!out.settled);
    CHECK(out.duty < 0);
}

TEST(pi_is_proportional_plus_integral_with_minimum_duty) {
    pcr::ActuatorConfig c = leg();
    c.kp_per_mm = 0.5f;
    c.ki_per_mm_s = 1.0f;
    c.integral_limit = 1.0f;
    c.min_duty = 0;
    c.deadband_um = 0;
    pcr::PiState s = {0.0f};
    // e = 1 mm: P = 0.5, I after one 0.1 s step = 0.1 -> 0.6 * 4095 = 2457
    pcr::PiOutput out = pcr::pi_step(pcr::prepare_pi(c, 0.1f), &s, 2000, 1000);
    CHECK_EQ(out.duty, 2457);
    CHECK(s.integral_duty > 409.4f && s.integral_duty < 409.6f);  // 0.1 of full duty
    c.min_duty = 800;
    pcr::PiState zero = {0.0f};
    out = pcr::pi_step(pcr::prepare_pi(c, 0.004f), &zero, 1000, 1100);  // tiny output raised to the minimum, sign kept
    CHECK_EQ(out.duty, -800);
}

TEST(pi_saturates_and_does_not_wind_up) {
    pcr::ActuatorConfig c = leg();
    c.kp_per_mm = 2.0f;
    c.ki_per_mm_s = 5.0f;
    c.integral_limit = 0.3f;
    c.max_duty = 3000;
    pcr::PiState s = {0.0f};
    pcr::PiOutput out = {0, false};
    for (int i = 0; i < 1000; ++i) out = pcr::pi_step(pcr::prepare_pi(c, 0.004f), &s, 9000, 1000);  // 8 mm for 4 s
    CHECK_EQ(out.duty, 3000);
    CHECK(s.integral_duty == 0.0f);  // saturated by P alone from the start: never integrated
    // Small error, not saturated: integral grows but stops at its clamp.
    for (int i = 0; i < 5000; ++i) out = pcr::pi_step(pcr::prepare_pi(c, 0.004f), &s, 1100, 1000);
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
    pcr::BoardConfig b = cfg.board;
    b.loop_rate_hz = 2000;
    CHECK(!pcr::board_config_valid(b));
    b = cfg.board;
    b.watchdog_ms = 10;
    CHECK(!pcr::board_config_valid(b));
}
