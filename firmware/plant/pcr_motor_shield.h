/*
 * pcr_motor_shield.h - Adafruit Motor Shield v2 models on the I2C bus.
 *
 * Each shield is a PCA9685 16-channel, 12-bit PWM controller driving two
 * TB6612 dual H-bridges (four DC motors).  The model keeps the PCA9685's
 * 256-byte register file, honours the register pointer with and without
 * MODE1 auto-increment, the ALL_LED registers, full-on / full-off bits and
 * SLEEP, and decodes the four motors' signed duty cycles through the
 * shield's channel map (PWM/IN2/IN1): M1 8/9/10, M2 13/12/11, M3 2/3/4,
 * M4 7/6/5.  TB6612 truth table: IN1 high, IN2 low drives forward (positive
 * duty); IN1 low, IN2 high backward; both high (short brake) or both low
 * (coast) drive nothing.
 *
 * Byte-level (start / address / data / stop) so the simavr TWI glue can feed
 * it, plus a whole-transaction helper for the native HAL's i2c_write.
 */
#ifndef PCR_MOTOR_SHIELD_H
#define PCR_MOTOR_SHIELD_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Most shields one bus model holds. */
#define PCR_SHIELD_MAX 8
/** DC motors per shield. */
#define PCR_SHIELD_MOTORS 4

/** PCA9685 register addresses the model interprets. */
enum {
    PCR_PCA9685_MODE1 = 0x00,
    PCR_PCA9685_MODE2 = 0x01,
    PCR_PCA9685_LED0_ON_L = 0x06,
    PCR_PCA9685_ALL_LED_ON_L = 0xFA,
    PCR_PCA9685_PRE_SCALE = 0xFE
};

/** MODE1 bits. */
enum { PCR_PCA9685_MODE1_SLEEP = 0x10, PCR_PCA9685_MODE1_AI = 0x20 };

/** One PCA9685: its register file and the I2C register pointer. */
typedef struct pcr_pca9685 {
    uint8_t reg[256];      /**< register file */
    uint8_t pointer;       /**< next register to write */
    bool pointer_set;      /**< the first data byte of this transaction has set the pointer */
} pcr_pca9685;

/** The shields on one bus, at consecutive addresses from base_address. */
typedef struct pcr_shield_bus {
    uint8_t base_address;        /**< 7-bit address of shield 0 (0x60 by default) */
    uint8_t count;               /**< shields present */
    int8_t selected;             /**< shield addressed by the current transaction, -1 none */
    pcr_pca9685 chip[PCR_SHIELD_MAX]; /**< one PCA9685 per shield */
} pcr_shield_bus;

/** Power-on state: MODE1 = SLEEP|ALLCALL (0x11), MODE2 = 0x04, all outputs off. */
void pcr_shield_bus_init(pcr_shield_bus *bus, uint8_t base_address, uint8_t count);

/** Allocate and init a bus (for foreign callers); NULL if out of memory. */
pcr_shield_bus *pcr_shield_bus_create(uint8_t base_address, uint8_t count);
/** Free a bus from pcr_shield_bus_create (NULL is fine). */
void pcr_shield_bus_destroy(pcr_shield_bus *bus);

/** I2C start plus 7-bit address and R/W bit. Returns true (ACK) if a shield has that address. */
bool pcr_shield_bus_start(pcr_shield_bus *bus, uint8_t address7, bool read);
/** One data byte written to the selected shield. Returns true (ACK) if one is selected. */
bool pcr_shield_bus_write(pcr_shield_bus *bus, uint8_t byte);
/** One data byte read from the selected shield (register at the pointer, then increment). */
uint8_t pcr_shield_bus_read(pcr_shield_bus *bus);
/** I2C stop: ends the transaction. */
void pcr_shield_bus_stop(pcr_shield_bus *bus);

/** A whole write transaction (start, address, bytes, stop). True if every byte was ACKed. */
bool pcr_shield_bus_transaction(pcr_shield_bus *bus, uint8_t address7, const uint8_t *data,
                                uint16_t len);

/** Output of one PCA9685 channel as a duty cycle 0..1 (0 while the chip sleeps). */
double pcr_pca9685_channel_duty(const pcr_pca9685 *chip, int channel);

/**
 * Signed duty of motor `motor` (1..4) on shield `shield`: +PWM duty forward,
 * -PWM duty backward, 0 for brake, coast or a missing shield/motor.
 */
double pcr_shield_motor_duty(const pcr_shield_bus *bus, int shield, int motor);

#ifdef __cplusplus
}
#endif

#endif /* PCR_MOTOR_SHIELD_H */
