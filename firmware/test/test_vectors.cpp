// The shared protocol vectors (docs/protocol-vectors.txt) against the firmware codec.
#include <cstdlib>
#include <cstring>

#include "check.h"
#include "frame.h"
#include "message_fields.h"
#include "messages.h"
#include "vectors.h"

using namespace pcrtest;

namespace pcrtest {

bool same_fields(const FieldList &actual, const FieldList &expected, std::string *why) {
    if (actual.size() != expected.size()) {
        *why = "field count " + std::to_string(actual.size()) + " vs " + std::to_string(expected.size());
        return false;
    }
    for (size_t i = 0; i < actual.size(); ++i) {
        const std::string &a = actual[i].second;
        const std::string &e = expected[i].second;
        bool is_float = a.find_first_of(".en") != std::string::npos || e.find_first_of(".en") != std::string::npos;
        bool equal = is_float ? std::strtof(a.c_str(), 0) == std::strtof(e.c_str(), 0) : a == e;
        if (actual[i].first != expected[i].first || !equal) {
            *why = actual[i].first + "=" + a + " vs " + expected[i].first + "=" + e;
            return false;
        }
    }
    return true;
}

}  // namespace pcrtest

namespace {

int type_byte(const std::string &name) {
    static const struct { const char *name; int type; } kTypes[] = {
        {"HELLO", pcr::kMsgHello},         {"CONFIG_BOARD", pcr::kMsgConfigBoard},
        {"CONFIG_ACTUATOR", pcr::kMsgConfigActuator}, {"CONFIG_POSITIONING", pcr::kMsgConfigPositioning},
        {"SAVE_CONFIG", pcr::kMsgSaveConfig},
        {"SETPOINTS", pcr::kMsgSetpoints}, {"FAULT_ACK", pcr::kMsgFaultAck},
        {"READY", pcr::kMsgReady},         {"TELEMETRY", pcr::kMsgTelemetry},
        {"FAULT", pcr::kMsgFault},         {"ACK", pcr::kMsgAck},
        {"ERROR", pcr::kMsgError}};
    for (size_t i = 0; i < sizeof kTypes / sizeof kTypes[0]; ++i) {
        if (name == kTypes[i].name) return kTypes[i].type;
    }
    return -1;
}

Bytes body_of(const Block &b) {
    if (b.payload.size() < pcr::kHeaderLen + pcr::kCrcLen) return Bytes();
    return Bytes(b.payload.begin() + pcr::kHeaderLen, b.payload.end() - pcr::kCrcLen);
}

/// Feeds `wire` to a fresh receiver; returns the events in order.
struct Received {
    int frames;
    int drops;
    pcr::FrameError last_error;
    Bytes body;
    pcr::RxFrame frame;
};

Received receive(const Bytes &wire) {
    static pcr::FrameReceiver rx;
    rx.reset();
    Received r = {0, 0, pcr::kFrameOk, Bytes(), pcr::RxFrame()};
    for (size_t i = 0; i < wire.size(); ++i) {
        pcr::RxFrame f;
        pcr::FrameError e;
        pcr::FrameReceiver::Event ev = rx.push(wire[i], &f, &e);
        if (ev == pcr::FrameReceiver::kFrame) {
            ++r.frames;
            r.frame = f;
            r.body.assign(f.body, f.body + f.body_len);
        } else if (ev == pcr::FrameReceiver::kDropped) {
            ++r.drops;
            r.last_error = e;
        }
    }
    return r;
}

template <class M>
void check_fields(const Block &b, M &m) {
    Describe d;
    visit(d, m);
    std::string why;
    if (!same_fields(d.out, b.fields, &why)) pcrtest::fail(__FILE__, __LINE__, b.name + ": " + why);
}

template <class M>
void check_encoding(const Block &b, uint16_t (*encode)(const M &, uint8_t *, uint16_t)) {
    M m;
    std::memset(&m, 0, sizeof m);
    Fill fill(b);
    visit(fill, m);
    CHECK(fill.ok);
    uint8_t body[pcr::kMaxBody];
    uint16_t n = encode(m, body, sizeof body);
    if (Bytes(body, body + n) != body_of(b)) pcrtest::fail(__FILE__, __LINE__, "encoding of " + b.name);
}

template <class M>
void check_decoding(const Block &b, bool (*decode)(const uint8_t *, uint16_t, M *)) {
    Bytes body = body_of(b);
    M m;
    CHECK(decode(body.data(), uint16_t(body.size()), &m));
    check_fields(b, m);
}

}  // namespace

TEST(crc_and_cobs_primitives_match_the_vectors) {
    VectorFile file = load_vectors();
    CHECK(file.loaded);
    int crcs = 0, cobs = 0;
    for (size_t i = 0; i < file.primitives.size(); ++i) {
        const PrimitiveVector &p = file.primitives[i];
        if (p.kind == "crc16") {
            CHECK_EQ(pcr::crc16_ccitt(p.input.data(), uint16_t(p.input.size())), uint16_t(p.crc));
            ++crcs;
        } else {
            uint8_t enc[300];
            uint16_t n = pcr::cobs_encode(p.input.data(), uint16_t(p.input.size()), enc, sizeof enc);
            CHECK(Bytes(enc, enc + n) == p.output);
            uint8_t dec[300];
            uint16_t m = 0;
            CHECK(pcr::cobs_decode(p.output.data(), uint16_t(p.output.size()), dec, sizeof dec, &m));
            CHECK(Bytes(dec, dec + m) == p.input);
            ++cobs;
        }
    }
    CHECK_EQ(crcs, 2);
    CHECK_EQ(cobs, 7);
    const uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
    CHECK_EQ(pcr::crc16_ccitt(check, 9), 0x29B1);
}

TEST(message_vectors_pass_the_frame_layer_both_ways) {
    VectorFile file = load_vectors();
    int seen = 0;
    for (size_t i = 0; i < file.blocks.size(); ++i) {
        const Block &b = file.blocks[i];
        if (b.kind != "vector") continue;
        ++seen;
        Received r = receive(b.wire);
        CHECK_EQ(r.frames, 1);
        CHECK_EQ(r.drops, 0);
        CHECK_EQ(int(r.frame.version), 1);
        CHECK_EQ(int(r.frame.type), type_byte(b.type));
        CHECK_EQ(long(r.frame.seq), b.seq);
        CHECK(r.body == body_of(b));
        uint8_t wire[pcr::kMaxWire];
        Bytes body = body_of(b);
        uint16_t n = pcr::encode_frame(uint8_t(type_byte(b.type)), uint16_t(b.seq), body.data(),
                                       uint16_t(body.size()), wire, sizeof wire);
        if (Bytes(wire, wire + n) != b.wire) pcrtest::fail(__FILE__, __LINE__, "encode_frame of " + b.name);
    }
    CHECK(seen >= 14);
}

TEST(message_vectors_match_the_firmware_structs) {
    VectorFile file = load_vectors();
    int checked = 0;
    for (size_t i = 0; i < file.blocks.size(); ++i) {
        const Block &b = file.blocks[i];
        if (b.kind != "vector") continue;
        ++checked;
        if (b.type == "HELLO" || b.type == "SAVE_CONFIG") {
            CHECK(body_of(b).empty());
        } else if (b.type == "CONFIG_BOARD") {
            check_decoding<pcr::BoardConfig>(b, pcr::decode_board_config);
            check_encoding<pcr::BoardConfig>(b, pcr::encode_board_config);
        } else if (b.type == "CONFIG_ACTUATOR") {
            check_decoding<pcr::ActuatorConfig>(b, pcr::decode_actuator_config);
            check_encoding<pcr::ActuatorConfig>(b, pcr::encode_actuator_config);
        } else if (b.type == "CONFIG_POSITIONING") {
            check_decoding<pcr::PositioningConfig>(b, pcr::decode_positioning_config);
            check_encoding<pcr::PositioningConfig>(b, pcr::encode_positioning_config);
        } else if (b.type == "SETPOINTS") {
            check_decoding<pcr::Setpoints>(b, pcr::decode_setpoints);
        } else if (b.type == "FAULT_ACK") {
            check_decoding<pcr::FaultAck>(b, pcr::decode_fault_ack);
        } else if (b.type == "READY") {
            check_encoding<pcr::Ready>(b, pcr::encode_ready);
        } else if (b.type == "TELEMETRY") {
            check_encoding<pcr::Telemetry>(b, pcr::encode_telemetry);
        } else if (b.type == "FAULT") {
            check_encoding<pcr::FaultReport>(b, pcr::encode_fault);
        } else if (b.type == "ACK") {
            check_encoding<pcr::Ack>(b, pcr::encode_ack);
        } else if (b.type == "ERROR") {
            check_encoding<pcr::ErrorReply>(b, pcr::encode_error);
        } else {
            pcrtest::fail(__FILE__, __LINE__, "unknown type " + b.type);
        }
    }
    CHECK(checked >= 15);
}

TEST(frame_level_reject_vectors_are_dropped_for_the_stated_reason) {
    VectorFile file = load_vectors();
    int frame_level = 0;
    for (size_t i = 0; i < file.blocks.size(); ++i) {
        const Block &b = file.blocks[i];
        if (b.kind != "reject") continue;
        Received r = receive(b.wire);
        pcr::FrameError expected = b.error == "cobs"       ? pcr::kFrameCobs
                                   : b.error == "short"    ? pcr::kFrameShort
                                   : b.error == "oversize" ? pcr::kFrameOversize
                                   : b.error == "crc"      ? pcr::kFrameCrc
                                                           : pcr::kFrameOk;
        if (expected == pcr::kFrameOk) {
            CHECK_EQ(r.frames, 1);  // version/type/length: judged by the board (test_board.cpp)
            continue;
        }
        ++frame_level;
        CHECK_EQ(r.frames, 0);
        CHECK_EQ(r.drops, 1);
        if (r.last_error != expected) pcrtest::fail(__FILE__, __LINE__, "reject " + b.name + " wrong reason");
    }
    CHECK_EQ(frame_level, 5);
}
