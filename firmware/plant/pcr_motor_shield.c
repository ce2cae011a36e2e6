/*
 * pcr_motor_shield.c - Adafruit Motor Shield v2 models (see pcr_motor_shield.h).
 */
#include "pcr_motor_shield.h"

#include <stdlib.h>
#include <string.h>

/* Channels of each motor on the shield: PWM, IN2, IN1 (Adafruit's map). */
static const uint8_t motor_channels[PCR_SHIELD_MOTORS][3] = {
    {8, 9, 10}, {13, 12, 11}, {2, 3, 4}, {7, 6, 5}};

void pcr_shield_bus_init(pcr_shield_bus *bus, uint8_t base_address, uint8_t count) {
    memset(bus, 0, sizeof(*bus));
    bus->base_address = base_address;
    bus->count = count > PCR_SHIELD_MAX ? PCR_SHIELD_MAX : count;
    bus->selected = -1;
    for (int s = 0; s < bus->count; ++s) {
        pcr_pca9685 *chip = &bus->chip[s];
        chip->reg[PCR_PCA9685_MODE1] = 0x11;
        chip->reg[PCR_PCA9685_MODE2] = 0x04;
        chip->reg[PCR_PCA9685_PRE_SCALE] = 0x1E;
        for (int ch = 0; ch < 16; ++ch) {
            chip->reg[PCR_PCA9685_LED0_ON_L + 4 * ch + 3] = 0x10; /* full off */
        }
    }
}

pcr_shield_bus *pcr_shield_bus_create(uint8_t base_address, uint8_t count) {
    pcr_shield_bus *bus = malloc(sizeof(*bus));
    if (bus != NULL) pcr_shield_bus_init(bus, base_address, count);
    return bus;
}

void pcr_shield_bus_destroy(pcr_shield_bus *bus) { free(bus); }

bool pcr_shield_bus_start(pcr_shield_bus *bus, uint8_t address7, bool read) {
    int index = (int)address7 - (int)bus->base_address;
    (void)read;
    if (index < 0 || index >= bus->count) {
        bus->selected = -1;
        return false;
    }
    bus->selected = (int8_t)index;
    bus->chip[index].pointer_set = false;
    return true;
}

/* A write to ALL_LED_* lands in the same byte of every channel. */
static void store(pcr_pca9685 *chip, uint8_t reg, uint8_t value) {
    chip->reg[reg] = value;
    if (reg >= PCR_PCA9685_ALL_LED_ON_L && reg < PCR_PCA9685_ALL_LED_ON_L + 4) {
        for (int ch = 0; ch < 16; ++ch) {
            chip->reg[PCR_PCA9685_LED0_ON_L + 4 * ch + (reg - PCR_PCA9685_ALL_LED_ON_L)] = value;
        }
    }
}

static void advance_pointer(pcr_pca9685 *chip) {
    if (chip->reg[PCR_PCA9685_MODE1] & PCR_PCA9685_MODE1_AI) chip->pointer += 1;
}

bool pcr_shield_bus_write(pcr_shield_bus *bus, uint8_t byte) {
    if (bus->selected < 0) return false;
    pcr_pca9685 *chip = &bus->chip[bus->selected];
    if (!chip->pointer_set) {
        chip->pointer = byte;
        chip->pointer_set = true;
        return true;
    }
    store(chip, chip->pointer, byte);
    advance_pointer(chip);
    return true;
}

uint8_t pcr_shield_bus_read(pcr_shield_bus *bus) {
    if (bus->selected < 0) return 0xFF;
    pcr_pca9685 *chip = &bus->chip[bus->selected];
    uint8_t value = chip->reg[chip->pointer];
    advance_pointer(chip);
    return value;
}

void pcr_shield_bus_stop(pcr_shield_bus *bus) { bus->selected = -1; }

bool pcr_shield_bus_transaction(pcr_shield_bus *bus, uint8_t address7, const uint8_t *data,
                                uint16_t len) {
    bool ack = pcr_shield_bus_start(bus, address7, false);
    for (uint16_t i = 0; ack && i < len; ++i) ack = pcr_shield_bus_write(bus, data[i]);
    pcr_shield_bus_stop(bus);
    return ack;
}

double pcr_pca9685_channel_duty(const pcr_pca9685 *chip, int channel) {
    if (channel < 0 || channel > 15 || (chip->reg[PCR_PCA9685_MODE1] & PCR_PCA9685_MODE1_SLEEP)) {
        return 0.0;
    }
    const uint8_t *led = &chip->reg[PCR_PCA9685_LED0_ON_L + 4 * channel];
    if (led[3] & 0x10) return 0.0; /* full off wins */
    if (led[1] & 0x10) return 1.0; /* full on */
    unsigned on = (unsigned)led[0] | ((unsigned)(led[1] & 0x0F) << 8);
    unsigned off = (unsigned)led[2] | ((unsigned)(led[3] & 0x0F) << 8);
    return (double)((off - on) & 0x0FFF) / 4096.0;
}

double pcr_shield_motor_duty(const pcr_shield_bus *bus, int shield, int motor) {
    if (shield < 0 || shield >= bus->count || motor < 1 || motor > PCR_SHIELD_MOTORS) return 0.0;
    const pcr_pca9685 *chip = &bus->chip[shield];
    const uint8_t *ch = motor_channels[motor - 1];
    bool in2 = pcr_pca9685_channel_duty(chip, ch[1]) > 0.5;
    bool in1 = pcr_pca9685_channel_duty(chip, ch[2]) > 0.5;
    double pwm = pcr_pca9685_channel_duty(chip, ch[0]);
    if (in1 && !in2) return pwm;
    if (in2 && !in1) return -pwm;
    return 0.0;
}
