// libFuzzer target of the board's frame dispatch (core/board.cpp with the whole core), under
// ASan and UBSan, on the host tests' simulated hardware (test/fake_board.cpp).
//
// The input is a script of operations, so that frames reach the dispatch with a valid CRC
// and a session can be configured; each operation is one byte and its operands:
//   0 raw n bytes     n (0..63) raw bytes onto the line (garbage, half frames, delimiters)
//   1 frame t n body  a frame of type t with an n-byte body (0..kMaxBody), valid CRC
//   2 wait ms         run the board for 1..64 ms of simulated time (10 s in all at most)
//   3 session s       HELLO, CONFIG_BOARD and every CONFIG_ACTUATOR of the running
//                     configuration, with max_step_um from 2 bytes (0 becomes 1)
//   4 setpoints       10 targets of 2 bytes each (signed, 8 um per count)
//   5 actuator i k    CONFIG_ACTUATOR of actuator i: its running configuration with k (0..3)
//                     bytes replaced (offset, value)
//   6 positioning i k CONFIG_POSITIONING of actuator i, the same way
//   7 event e         e % 6: reset the board, a shield stops or resumes acknowledging, an open
//                     pot wire on a channel, FAULT_ACK of every fault, BRAKE, no serial room
// Checks after each operation: no memory error or undefined behaviour; every byte the board
// sends decodes as a whole frame of a board-to-host type with the right body length (one
// cut frame allowed per reset); once a control tick has passed, a board that is not running
// has every motor braked (while its shields acknowledge); no motor of a shield that
// acknowledges is driven harder than its actuator's max_duty; and at the end, with no more
// SETPOINTS, the watchdog leaves it not running and braked.
#include <stddef.h>
#include <stdint.h>

#include <vector>

#include "fake_board.h"
#include "frame.h"
#include "fuzz_check.h"
#include "messages.h"
#include "motor_shield.h"
#include "wire_bytes.h"

using pcrtest::SentFrame;
using pcrtest::Sim;

namespace {

/// Reads the operation script; past its end every read yields 0 and `done()` is true.
class Script {
public:
    Script(const uint8_t *data, size_t len) : data_(data), len_(len), pos_(0) {}
    bool done() const { return pos_ >= len_; }
    uint8_t u8() { return pos_ < len_ ? data_[pos_++] : 0; }
    uint16_t u16() {
        uint16_t lo = u8();
        return uint16_t(lo | (uint16_t(u8()) << 8));
    }

private:
    const uint8_t *data_;
    size_t len_;
    size_t pos_;
};

/// Time after a reset or a shield change by which a tick has braked or set up every motor:
/// the longest control-tick period (CONFIG_BOARD loop_rate_hz >= 50), plus the slack of one poll.
const double kTickMs = 21.0;

/// Simulated time after which a script's further waits are skipped: a script of nothing
/// but long waits would otherwise run for seconds and be reported as a hang.
const double kMaxScriptMs = 10000.0;

bool body_length_right(const SentFrame &f) {
    switch (f.type) {
    case pcr::kMsgReady: return f.body.size() == pcr::kReadyLen;
    case pcr::kMsgAck: return f.body.size() == pcr::kAckLen;
    case pcr::kMsgError: return f.body.size() == pcr::kErrorLen;
    case pcr::kMsgFault: return f.body.size() == pcr::kFaultLen;
    case pcr::kMsgTelemetry: {
        pcr::Telemetry t;
        return pcrtest::parse_telemetry(f.body, &t) && t.count == pcr::kActuatorCount;
    }
    default: return false;
    }
}

class Harness {
public:
    Harness() : resets_(0), elapsed_ms_(0), since_tick_ms_(0) { sim_.boot(); }

    void step(Script &s) {
        switch (s.u8() % 8) {
        case 0: raw(s); break;
        case 1: frame(s); break;
        case 2: wait(double(s.u8() % 64 + 1)); break;
        case 3: sim_.start_session(0xC0FFEE, uint16_t(s.u16() | 1)); break;
        case 4: setpoints(s); break;
        case 5: actuator(s); break;
        case 6: positioning(s); break;
        default: event(s); break;
        }
        check_output();
    }

    /// With no more SETPOINTS the watchdog (at most 200 ms) stops a running board.
    void finish() {
        if (sim_.board.state() != pcr::kStateRunning) return;
        sim_.run_ms(250);
        since_tick_ms_ += 250;
        FUZZ_CHECK(sim_.board.state() != pcr::kStateRunning);
        check_motors();
        check_output();
    }

private:
    void raw(Script &s) {
        uint8_t n = s.u8() % 64;
        for (uint8_t i = 0; i < n; ++i) sim_.hw.rx.push_back(s.u8());
    }

    void frame(Script &s) {
        uint8_t type = s.u8();
        uint8_t n = uint8_t(s.u8() % (pcr::kMaxBody + 1));
        uint8_t body[pcr::kMaxBody];
        for (uint8_t i = 0; i < n; ++i) body[i] = s.u8();
        sim_.send(type, body, n);
    }

    void wait(double ms) {
        if (elapsed_ms_ >= kMaxScriptMs) return;
        sim_.run_ms(ms);
        elapsed_ms_ += ms;
        since_tick_ms_ += ms;
        check_motors();
    }

    /// Braked unless running (once a tick has passed), and within every max_duty.
    void check_motors() {
        bool shields_ack = sim_.hw.shield_acks[0] && sim_.hw.shield_acks[1] && sim_.hw.shield_acks[2];
        if (since_tick_ms_ >= kTickMs && shields_ack && sim_.board.state() != pcr::kStateRunning) {
            FUZZ_CHECK(sim_.all_braked());
        }
        check_duty_limits();
    }

    /// No motor is driven harder than its actuator's max_duty (one actuator per motor slot).
    /// A shield that does not acknowledge keeps whatever it was last told: the board cannot
    /// reach it, so its motors are not judged.
    void check_duty_limits() {
        const pcr::Config &c = sim_.board.config();
        uint16_t slots = 0;
        for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) slots = uint16_t(slots | (1u << c.actuators[i].motor));
        if (__builtin_popcount(slots) != pcr::kActuatorCount || since_tick_ms_ < kTickMs) return;
        for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) {
            if (!sim_.hw.shield_acks[c.actuators[i].motor / pcr::kMotorsPerShield]) continue;
            int duty = sim_.hw.motor_duty(c.actuators[i].motor);
            FUZZ_CHECK((duty < 0 ? -duty : duty) <= int(c.actuators[i].max_duty));
        }
    }

    void setpoints(Script &s) {
        int32_t targets[pcr::kActuatorCount];
        for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) targets[i] = int32_t(int16_t(s.u16())) * 8;
        sim_.send_setpoints(targets);
    }

    void actuator(Script &s) {
        uint8_t body[pcr::kConfigActuatorLen];
        const pcr::ActuatorConfig &c = sim_.board.config().actuators[s.u8() % pcr::kActuatorCount];
        uint16_t n = pcr::encode_actuator_config(c, body, sizeof body);
        patch(s, body, n);
        sim_.send(pcr::kMsgConfigActuator, body, n);
    }

    void positioning(Script &s) {
        uint8_t body[pcr::kConfigPositioningLen];
        const pcr::PositioningConfig &p = sim_.board.config().positioning[s.u8() % pcr::kActuatorCount];
        uint16_t n = pcr::encode_positioning_config(p, body, sizeof body);
        patch(s, body, n);
        sim_.send(pcr::kMsgConfigPositioning, body, n);
    }

    static void patch(Script &s, uint8_t *body, uint16_t n) {
        uint8_t k = s.u8() % 4;
        for (uint8_t i = 0; i < k; ++i) {
            uint8_t at = uint8_t(s.u8() % n);
            body[at] = s.u8();
        }
    }

    void event(Script &s) {
        uint8_t e = s.u8();
        switch (e % 6) {
        case 0:
            sim_.boot();
            ++resets_;
            since_tick_ms_ = 0;
            break;
        case 1:  // a shield that acknowledges again is set up by the next tick
            sim_.hw.shield_acks[(e / 6) % 3] = !sim_.hw.shield_acks[(e / 6) % 3];
            since_tick_ms_ = 0;
            break;
        case 2: sim_.hw.open_wire_channel = int(e / 6) % 17 - 1; break;
        case 3: sim_.send_fault_ack(0xFFFF); break;
        case 4: sim_.send_brake(); break;
        default: sim_.hw.tx_space = 0; break;
        }
    }

    void check_output() {
        std::vector<SentFrame> frames = sim_.take_frames();
        for (size_t i = 0; i < frames.size(); ++i) FUZZ_CHECK(body_length_right(frames[i]));
        FUZZ_CHECK(sim_.host_drops <= resets_);
    }

    Sim sim_;
    int resets_;
    double elapsed_ms_;     ///< simulated time the script's waits took
    double since_tick_ms_;  ///< simulated time since the last reset or shield change
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t len) {
    Script script(data, len);
    Harness harness;
    while (!script.done()) harness.step(script);
    harness.finish();
    return 0;
}
