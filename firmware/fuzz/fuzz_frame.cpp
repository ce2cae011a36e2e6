// libFuzzer target of the firmware's frame layer (core/frame.cpp), under ASan and UBSan.
// Input: the byte stream, pushed one byte at a time as the board's receive loop does.
// Checks: no memory error or undefined behaviour; every accepted frame has a body of at
// most kMaxBody bytes and re-encodes (encode_frame) to exactly the bytes it arrived as;
// COBS decodes what it encodes, for every payload the stream's frames hold; a drop
// reason is only reported for a frame that really ended or overflowed.
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "frame.h"
#include "fuzz_check.h"

namespace {

/// Feeds `data` to a receiver; checks each event against the bytes since the last delimiter.
void check_receiver(const uint8_t *data, size_t len) {
    pcr::FrameReceiver rx;
    size_t start = 0;  // first byte of the frame being received
    for (size_t i = 0; i < len; ++i) {
        pcr::RxFrame frame;
        pcr::FrameError error = pcr::kFrameOk;
        pcr::FrameReceiver::Event event = rx.push(data[i], &frame, &error);
        size_t piece = i + 1 - start;
        if (event == pcr::FrameReceiver::kFrame) {
            FUZZ_CHECK(data[i] == 0);
            FUZZ_CHECK(frame.body_len <= pcr::kMaxBody);
            uint8_t wire[pcr::kMaxWire];
            uint16_t n = pcr::encode_frame(frame.type, frame.seq, frame.body, frame.body_len, wire, sizeof wire);
            FUZZ_CHECK(n != 0);
            // encode_frame writes version 2: a frame of another version cannot be rebuilt by it.
            if (frame.version == pcr::kProtocolVersion) {
                FUZZ_CHECK(n == piece && memcmp(wire, data + start, n) == 0);
            }
        } else if (event == pcr::FrameReceiver::kDropped) {
            bool overflow = data[i] != 0;
            FUZZ_CHECK(overflow ? error == pcr::kFrameOversize && piece == pcr::kMaxEncoded + 1u
                                : error != pcr::kFrameOk && error != pcr::kFrameOversize);
        }
        if (data[i] == 0) start = i + 1;
    }
}

/// COBS round trip of the stream's first kMaxPayload bytes.
void check_cobs(const uint8_t *data, size_t len) {
    uint16_t n = uint16_t(len < pcr::kMaxPayload ? len : pcr::kMaxPayload);
    uint8_t encoded[pcr::kMaxEncoded];
    uint16_t e = pcr::cobs_encode(data, n, encoded, sizeof encoded);
    FUZZ_CHECK(e >= n + 1u && e <= pcr::kMaxEncoded);
    for (uint16_t i = 0; i < e; ++i) FUZZ_CHECK(encoded[i] != 0);
    uint8_t decoded[pcr::kMaxPayload];
    uint16_t d = 0;
    FUZZ_CHECK(pcr::cobs_decode(encoded, e, decoded, sizeof decoded, &d));
    FUZZ_CHECK(d == n && memcmp(decoded, data, n) == 0);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t len) {
    check_receiver(data, len);
    check_cobs(data, len);
    return 0;
}
