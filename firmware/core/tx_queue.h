// Outgoing byte queue: whole frames go in or none of them; the serial port takes bytes as it has room.
#ifndef PCR_TX_QUEUE_H
#define PCR_TX_QUEUE_H

#include <stdint.h>

namespace pcr {

/// Bytes the board can queue for sending: four TELEMETRY frames and some replies.
const uint16_t kTxQueueSize = 512;

/// A ring buffer of bytes.
class TxQueue {
public:
    /// Empties the queue (at board init: nothing half-sent survives a reset).
    void reset() { head_ = 0; len_ = 0; }
    /// Appends all `n` bytes, or nothing (returns false) if they do not fit.
    bool push(const uint8_t *data, uint16_t n);
    /// Longest run of queued bytes that is contiguous in memory (at the front).
    uint16_t front_run(const uint8_t **data) const;
    /// Drops `n` bytes from the front.
    void pop(uint16_t n);
    /// Bytes queued and not yet handed to the serial port.
    uint16_t len() const { return len_; }

private:
    uint8_t buf_[kTxQueueSize];
    uint16_t head_;
    uint16_t len_;
};

}  // namespace pcr

#endif
