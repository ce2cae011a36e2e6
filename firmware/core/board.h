/* The actuator board: the top-level object of the firmware logic.
 *
 * A host (Arduino sketch, native emulator, unit test) fills a pcr_hal, calls
 * init once (and again to emulate a reset), then calls poll as often as it can.
 * Everything else (serial protocol, PI loop, watchdog, faults, telemetry, the
 * Motor Shield driver) happens inside poll. See README.md beside this file.
 *
 * The C API below is stable and is what foreign hosts (Rust via `cc`) bind to;
 * the C++ class is what the sketch and the unit tests use.
 */
#ifndef PCR_BOARD_H
#define PCR_BOARD_H

#include <stddef.h>
#include <stdint.h>
#include "hal.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Opaque board instance living in caller-provided storage. */
typedef struct pcr_board pcr_board;

/** Bytes of storage one board needs. */
size_t pcr_board_storage_size(void);

/** Alignment that storage must have. */
size_t pcr_board_storage_align(void);

/** Construct a board in `storage` (pcr_board_storage_size() bytes, suitably
 *  aligned) and initialise it: load the configuration from EEPROM (or defaults),
 *  brake all motors, queue the READY frame. `hal` must outlive the board.
 *  Calling it again on the same storage is a board reset (all state lost). */
pcr_board *pcr_board_init(void *storage, const pcr_hal *hal);

/** Do all pending work: read serial bytes, run the PI tick if one is due,
 *  check the watchdog, send queued frames. Call at least every 1 ms of
 *  board time (the sketch calls it in loop(); a simulator after each step). */
void pcr_board_poll(pcr_board *board);

/** Current board state (0 idle, 1 running, 2 faulted; docs/protocol.md 2.1). */
uint8_t pcr_board_state(const pcr_board *board);

/** Latched fault bits (docs/protocol.md 4). */
uint16_t pcr_board_faults(const pcr_board *board);

#ifdef __cplusplus
}
#endif

#ifdef __cplusplus
#include "board_impl.h"
#endif

#endif /* PCR_BOARD_H */
