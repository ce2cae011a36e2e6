// Arduino Mega 2560 sketch of the actuator board: a thin HAL over the Arduino core and
// Wire; all behaviour lives in ../core (see ../core/README.md and docs/protocol.md).
#include <Arduino.h>
#include <Wire.h>
#include <avr/eeprom.h>
#include <avr/sleep.h>

#include "../core/board.h"

#ifndef PCR_BAUD
#error "PCR_BAUD comes from the Makefile"
#endif

namespace {

pcr::Board board;
pcr_hal hal;

uint32_t hal_micros(void *) { return micros(); }

uint16_t hal_adc_read(void *, uint8_t channel) { return uint16_t(analogRead(channel)); }

bool hal_i2c_write(void *, uint8_t addr, const uint8_t *data, uint8_t len) {
    Wire.beginTransmission(addr);
    Wire.write(data, len);
    return Wire.endTransmission() == 0;
}

int16_t hal_serial_read(void *) { return int16_t(Serial.read()); }

uint16_t hal_serial_tx_space(void *) { return uint16_t(Serial.availableForWrite()); }

void hal_serial_write(void *, const uint8_t *data, uint16_t len) { Serial.write(data, len); }

uint8_t hal_eeprom_read(void *, uint16_t addr) { return eeprom_read_byte(reinterpret_cast<uint8_t *>(addr)); }

void hal_eeprom_write(void *, uint16_t addr, uint8_t value) {
    eeprom_update_byte(reinterpret_cast<uint8_t *>(addr), value);
}

}  // namespace

void setup() {
    uint8_t reset_cause = MCUSR & 0x1F;  // PORF, EXTRF, BORF, WDRF, JTRF: the READY bit layout
    MCUSR = 0;
    Serial.begin(PCR_BAUD);
    Wire.begin();
    Wire.setClock(400000);             // PCA9685 supports Fm; 100 kHz would not fit the tick
    Wire.setWireTimeout(3000, true);   // a hung bus must not hang the PI loop: NACK instead
    hal.ctx = 0;
    hal.micros = hal_micros;
    hal.adc_read = hal_adc_read;
    hal.i2c_write = hal_i2c_write;
    hal.serial_read = hal_serial_read;
    hal.serial_tx_space = hal_serial_tx_space;
    hal.serial_write = hal_serial_write;
    hal.eeprom_read = hal_eeprom_read;
    hal.eeprom_write = hal_eeprom_write;
    hal.read_force_mn = 0;  // no load cells on this board
    hal.eeprom_size = E2END + 1;
    hal.reset_cause = reset_cause;
    board.init(&hal);
}

void loop() {
    board.poll();
    // Idle sleep until the next interrupt: timer0 (every 1.024 ms), UART RX/TX or TWI.
    set_sleep_mode(SLEEP_MODE_IDLE);
    sleep_mode();
}
