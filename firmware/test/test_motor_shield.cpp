// The PCA9685 / TB6612 driver against the register model of fake_board.
#include "check.h"
#include "fake_board.h"
#include "motor_shield.h"

using namespace pcrtest;

TEST(shield_init_sets_prescale_auto_increment_and_brakes) {
    FakeHardware hw;
    pcr::MotorShields shields;
    shields.reset();
    CHECK(shields.init_shield(&hw.hal, 1));
    CHECK(shields.shield_ready(1));
    CHECK(!shields.shield_ready(0));
    CHECK_EQ(int(hw.regs[1][pcr::kPcaPrescale]), 3);
    CHECK_EQ(int(hw.regs[1][pcr::kPcaMode1]), 0x20);
    CHECK_EQ(int(hw.regs[1][pcr::kPcaMode2]), 0x04);
    for (uint8_t slot = 4; slot < 8; ++slot) CHECK(hw.motor_braked(slot));
}

TEST(drive_sets_direction_and_pwm_on_every_motor_of_the_channel_map) {
    FakeHardware hw;
    pcr::MotorShields shields;
    shields.reset();
    CHECK(shields.init_shield(&hw.hal, 0));
    const int16_t duties[4] = {1000, -2000, 4095, -1};
    for (uint8_t m = 0; m < 4; ++m) CHECK(shields.drive(&hw.hal, m, duties[m]));
    for (uint8_t m = 0; m < 4; ++m) CHECK_EQ(hw.motor_duty(m), duties[m]);
    // M1 forward: IN1 (ch 10) full on, IN2 (ch 9) full off, PWM (ch 8) OFF = 1000.
    const uint8_t *ch8 = hw.regs[0] + pcr::kPcaLed0OnL + 4 * 8;
    CHECK_EQ(int(ch8[2] | (ch8[3] << 8)), 1000);
    CHECK_EQ(int(hw.regs[0][pcr::kPcaLed0OnL + 4 * 10 + 1]), 0x10);
    CHECK_EQ(int(hw.regs[0][pcr::kPcaLed0OnL + 4 * 9 + 3]), 0x10);
    CHECK(shields.drive(&hw.hal, 1, 0));
    CHECK(hw.motor_braked(1));
}

TEST(drive_sends_only_what_changed) {
    FakeHardware hw;
    pcr::MotorShields shields;
    shields.reset();
    CHECK(shields.init_shield(&hw.hal, 0));
    CHECK(shields.drive(&hw.hal, 2, 1500));
    int writes = hw.i2c_writes;
    CHECK(shields.drive(&hw.hal, 2, 1500));
    CHECK_EQ(hw.i2c_writes, writes);  // unchanged: nothing sent
    CHECK(shields.drive(&hw.hal, 2, 1600));
    CHECK_EQ(hw.i2c_writes, writes + 1);  // same direction: one PWM-only write
    CHECK_EQ(hw.motor_duty(2), 1600);
    CHECK(shields.drive(&hw.hal, 2, -1600));
    CHECK_EQ(hw.i2c_writes, writes + 2);  // direction change: one burst of three channels
    CHECK_EQ(hw.motor_duty(2), -1600);
}

TEST(a_nack_is_reported_and_retried) {
    FakeHardware hw;
    pcr::MotorShields shields;
    shields.reset();
    hw.shield_acks[2] = false;
    CHECK(!shields.init_shield(&hw.hal, 2));
    CHECK(!shields.shield_ready(2));
    CHECK(shields.init_shield(&hw.hal, 0));
    hw.shield_acks[0] = false;
    CHECK(!shields.drive(&hw.hal, 0, 500));
    hw.shield_acks[0] = true;
    int writes = hw.i2c_writes;
    CHECK(shields.drive(&hw.hal, 0, 500));  // the failed state is not cached: sent again
    CHECK(hw.i2c_writes > writes);
    CHECK_EQ(hw.motor_duty(0), 500);
}
