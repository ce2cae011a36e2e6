#include "frame.h"

namespace pcr {

uint16_t crc16_ccitt(const uint8_t *data, uint16_t len) {
    // Byte-at-a-time form of the 0x1021 polynomial (no table, no bit loop: ~10x faster on AVR).
    uint16_t crc = 0xFFFF;
    for (uint16_t i = 0; i < len; ++i) {
        uint8_t x = uint8_t((crc >> 8) ^ data[i]);
        x ^= uint8_t(x >> 4);
        crc = uint16_t((crc << 8) ^ (uint16_t(x) << 12) ^ (uint16_t(x) << 5) ^ x);
    }
    return crc;
}

uint16_t cobs_encode(const uint8_t *data, uint16_t len, uint8_t *out, uint16_t cap) {
    if (cap == 0) return 0;
    uint16_t code_at = 0;
    uint16_t o = 1;
    uint8_t code = 1;
    for (uint16_t i = 0; i < len; ++i) {
        if (data[i] != 0) {
            if (o >= cap) return 0;
            out[o++] = data[i];
            ++code;
        }
        bool block_full = code == 0xFF && i + 1 < len;
        if (data[i] == 0 || block_full) {
            if (o >= cap) return 0;
            out[code_at] = code;
            code_at = o++;
            code = 1;
        }
    }
    out[code_at] = code;
    return o;
}

bool cobs_decode(const uint8_t *data, uint16_t len, uint8_t *out, uint16_t cap, uint16_t *out_len) {
    uint16_t i = 0;
    uint16_t o = 0;
    while (i < len) {
        uint8_t code = data[i++];
        if (code == 0) return false;
        uint16_t run = uint16_t(code - 1);
        if (run > len - i) return false;
        for (uint16_t k = 0; k < run; ++k) {
            if (data[i] == 0 || o >= cap) return false;
            out[o++] = data[i++];
        }
        if (code != 0xFF && i < len) {
            if (o >= cap) return false;
            out[o++] = 0;
        }
    }
    *out_len = o;
    return true;
}

uint16_t encode_frame(uint8_t type, uint16_t seq, const uint8_t *body, uint16_t body_len, uint8_t *out,
                      uint16_t cap) {
    if (body_len > kMaxBody) return 0;
    uint8_t payload[kMaxPayload];
    payload[0] = kProtocolVersion;
    payload[1] = type;
    payload[2] = uint8_t(seq);
    payload[3] = uint8_t(seq >> 8);
    for (uint16_t i = 0; i < body_len; ++i) payload[kHeaderLen + i] = body[i];
    uint16_t n = uint16_t(kHeaderLen + body_len);
    uint16_t crc = crc16_ccitt(payload, n);
    payload[n++] = uint8_t(crc);
    payload[n++] = uint8_t(crc >> 8);
    if (cap < 1) return 0;
    uint16_t encoded = cobs_encode(payload, n, out, uint16_t(cap - 1));
    if (encoded == 0) return 0;
    out[encoded] = 0;
    return uint16_t(encoded + 1);
}

void FrameReceiver::reset() {
    len_ = 0;
    overflowed_ = false;
}

FrameReceiver::Event FrameReceiver::push(uint8_t byte, RxFrame *frame, FrameError *error) {
    if (byte != 0) {
        if (overflowed_) return kNothing;
        if (len_ >= kMaxEncoded) {
            overflowed_ = true;
            *error = kFrameOversize;
            return kDropped;
        }
        encoded_[len_++] = byte;
        return kNothing;
    }
    uint16_t len = len_;
    bool overflowed = overflowed_;
    reset();
    if (overflowed || len == 0) return kNothing;
    uint16_t n = 0;
    if (!cobs_decode(encoded_, len, decoded_, kMaxPayload, &n)) {
        *error = kFrameCobs;
        return kDropped;
    }
    if (n < kHeaderLen + kCrcLen) {
        *error = kFrameShort;
        return kDropped;
    }
    uint16_t body_end = uint16_t(n - kCrcLen);
    uint16_t sent = uint16_t(decoded_[body_end] | (uint16_t(decoded_[body_end + 1]) << 8));
    if (crc16_ccitt(decoded_, body_end) != sent) {
        *error = kFrameCrc;
        return kDropped;
    }
    frame->version = decoded_[0];
    frame->type = decoded_[1];
    frame->seq = uint16_t(decoded_[2] | (uint16_t(decoded_[3]) << 8));
    frame->body = decoded_ + kHeaderLen;
    frame->body_len = uint16_t(body_end - kHeaderLen);
    return kFrame;
}

}  // namespace pcr
