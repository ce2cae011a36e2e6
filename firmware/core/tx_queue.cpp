#include "tx_queue.h"

namespace pcr {

bool TxQueue::push(const uint8_t *data, uint16_t n) {
    if (n > kTxQueueSize - len_) return false;
    for (uint16_t i = 0; i < n; ++i) buf_[(head_ + len_ + i) % kTxQueueSize] = data[i];
    len_ = uint16_t(len_ + n);
    return true;
}

uint16_t TxQueue::front_run(const uint8_t **data) const {
    *data = buf_ + head_;
    uint16_t to_end = uint16_t(kTxQueueSize - head_);
    return len_ < to_end ? len_ : to_end;
}

void TxQueue::pop(uint16_t n) {
    if (n > len_) n = len_;
    head_ = uint16_t((head_ + n) % kTxQueueSize);
    len_ = uint16_t(len_ - n);
}

}  // namespace pcr
