// Protocol v2 (issue 9, "Nothing moves unless the operator is engaged"): sessions, the step
// limit, BRAKE, the link watchdog at its edge, and the brake at boot.
#include <cmath>
#include <cstdlib>

#include "check.h"
#include "fake_board.h"
#include "frame.h"
#include "wire_bytes.h"

using namespace pcrtest;

namespace {

/// Every actuator where the fake plant starts (legs 1 mm, cables 5 mm): a target that asks for no motion.
void hold_targets(int32_t *targets) {
    for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) targets[i] = i < 6 ? 1000 : 5000;
}

uint8_t error_code_of(const SentFrame *f) { return f && f->body.size() == 4 ? f->body[3] : 0; }

/// The ERROR codes among `frames`, in order.
std::vector<int> error_codes(const std::vector<SentFrame> &frames) {
    std::vector<int> codes;
    for (size_t i = 0; i < frames.size(); ++i) {
        if (frames[i].type == pcr::kMsgError) codes.push_back(error_code_of(&frames[i]));
    }
    return codes;
}

uint32_t ready_session(const SentFrame *ready) {
    if (!ready || ready->body.size() != pcr::kReadyLen) return 0xFFFFFFFFu;
    pcr::ByteReader r(ready->body.data() + 8, 4);
    return r.u32();
}

/// Sends one SETPOINTS, runs 5 ms and returns what the board answered.
std::vector<SentFrame> setpoints_answer(Sim &sim, const int32_t *targets) {
    sim.send_setpoints(targets);
    sim.run_ms(5);
    return sim.take_frames();
}

/// True if one SETPOINTS was refused with `code`, a TELEMETRY followed, and the board stayed braked.
bool refused_braked(Sim &sim, const int32_t *targets, uint8_t code) {
    std::vector<SentFrame> frames = setpoints_answer(sim, targets);
    pcr::Telemetry t;
    bool ok = error_codes(frames) == std::vector<int>(1, code) && last_telemetry(frames, &t);
    return ok && t.state != pcr::kStateRunning && sim.board.state() != pcr::kStateRunning && sim.all_braked();
}

bool accepted_running(Sim &sim, const int32_t *targets) {
    std::vector<SentFrame> frames = setpoints_answer(sim, targets);
    pcr::Telemetry t;
    return error_codes(frames).empty() && last_telemetry(frames, &t) && t.state == pcr::kStateRunning &&
           t.setpoint_seq == uint16_t(sim.host_seq - 1);
}

void send_all_actuator_configs(Sim &sim, uint8_t count) {
    for (uint8_t i = 0; i < count; ++i) sim.send_config(sim.board.config().actuators[i]);
}

}  // namespace

// ---------------------------------------------------------------- sessions

TEST(setpoints_before_any_hello_are_refused_and_nothing_moves) {
    Sim sim;
    sim.boot();
    sim.take_frames();
    int32_t far[pcr::kActuatorCount];
    for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) far[i] = i < 6 ? 9000 : 45000;
    std::vector<SentFrame> frames = setpoints_answer(sim, far);
    CHECK(error_codes(frames) == std::vector<int>(1, pcr::kErrNoSession));
    pcr::Telemetry t;
    CHECK(last_telemetry(frames, &t));
    CHECK_EQ(int(t.state), pcr::kStateIdle);
    CHECK_EQ(t.session_id, 0u);
    CHECK_EQ(int(t.setpoint_seq), 0);  // not accepted
    // A freshly reset board that keeps getting the old host's stream stays braked.
    sim.stream_setpoints(far, 25.0, 1000);
    frames = sim.take_frames();
    CHECK_EQ(count_type(frames, pcr::kMsgError), 25);
    CHECK(sim.all_braked());
    CHECK_EQ(int(sim.board.state()), pcr::kStateIdle);
    CHECK(std::fabs(sim.hw.plant[0].position_um - 1000.0) < 1.0);
    CHECK(std::fabs(sim.hw.plant[9].position_um - 5000.0) < 1.0);
}

TEST(configuration_sent_before_the_hello_does_not_open_a_session) {
    Sim sim;
    sim.boot();
    sim.send_board_config(sim.board.config().board);
    send_all_actuator_configs(sim, pcr::kActuatorCount);
    sim.run_ms(5);
    CHECK_EQ(count_type(sim.take_frames(), pcr::kMsgAck), 1 + pcr::kActuatorCount);  // accepted, but not a session
    int32_t hold[pcr::kActuatorCount];
    hold_targets(hold);
    CHECK(refused_braked(sim, hold, pcr::kErrNoSession));
    sim.send_hello(5);  // the configuration has to come after it
    sim.run_ms(5);
    sim.take_frames();
    CHECK(refused_braked(sim, hold, pcr::kErrNoSession));
}

TEST(a_session_needs_hello_board_config_and_every_actuator_config) {
    Sim sim;
    sim.boot();
    sim.take_frames();
    int32_t hold[pcr::kActuatorCount];
    hold_targets(hold);
    sim.send_hello(0xCAFE0001u);
    sim.run_ms(5);
    std::vector<SentFrame> frames = sim.take_frames();
    CHECK_EQ(ready_session(first_of(frames, pcr::kMsgReady)), 0xCAFE0001u);
    CHECK_EQ(sim.board.session_id(), 0xCAFE0001u);
    CHECK(refused_braked(sim, hold, pcr::kErrNoSession));  // HELLO alone
    sim.send_board_config(sim.board.config().board);
    CHECK(refused_braked(sim, hold, pcr::kErrNoSession));  // + CONFIG_BOARD
    send_all_actuator_configs(sim, pcr::kActuatorCount - 1);
    CHECK(refused_braked(sim, hold, pcr::kErrNoSession));  // + all but the last actuator
    sim.send_config(sim.board.config().actuators[pcr::kActuatorCount - 1]);
    sim.run_ms(5);
    sim.take_frames();
    CHECK(accepted_running(sim, hold));
    pcr::Telemetry t;
    sim.run_ms(150);
    CHECK(last_telemetry(sim.take_frames(), &t));
    CHECK_EQ(t.session_id, 0xCAFE0001u);
    CHECK_EQ(int(t.faults), 0);
}

TEST(a_second_hello_closes_the_session_until_it_is_configured_again) {
    Sim sim;
    sim.boot();
    sim.start_session(11);
    int32_t hold[pcr::kActuatorCount];
    hold_targets(hold);
    CHECK(accepted_running(sim, hold));
    sim.send_hello(12);
    sim.run_ms(5);
    std::vector<SentFrame> frames = sim.take_frames();
    CHECK_EQ(ready_session(first_of(frames, pcr::kMsgReady)), 12u);
    CHECK_EQ(int(sim.board.state()), pcr::kStateIdle);
    CHECK(sim.all_braked());
    CHECK(refused_braked(sim, hold, pcr::kErrNoSession));
    sim.send_board_config(sim.board.config().board);
    send_all_actuator_configs(sim, pcr::kActuatorCount);
    sim.run_ms(5);
    sim.take_frames();
    CHECK(accepted_running(sim, hold));
    pcr::Telemetry t;
    CHECK(last_telemetry(setpoints_answer(sim, hold), &t));
    CHECK_EQ(t.session_id, 12u);
    // The same id again is a new session too (a host retrying its HELLO configures again).
    sim.send_hello(12);
    sim.run_ms(5);
    sim.take_frames();
    CHECK(refused_braked(sim, hold, pcr::kErrNoSession));
}

TEST(hello_needs_a_non_zero_session_id_in_a_four_byte_body) {
    Sim sim;
    sim.boot();
    sim.start_session(21);
    sim.send_hello(0);
    sim.run_ms(5);
    std::vector<SentFrame> frames = sim.take_frames();
    CHECK(error_codes(frames) == std::vector<int>(1, pcr::kErrBadValue));
    CHECK_EQ(count_type(frames, pcr::kMsgReady), 0);
    CHECK_EQ(sim.board.session_id(), 21u);  // ignored: the session goes on
    int32_t hold[pcr::kActuatorCount];
    hold_targets(hold);
    CHECK(accepted_running(sim, hold));
    sim.send(pcr::kMsgHello, 0, 0);  // the v1 HELLO
    sim.run_ms(5);
    frames = sim.take_frames();
    CHECK(error_codes(frames) == std::vector<int>(1, pcr::kErrBadLength));
    CHECK_EQ(int(sim.board.state()), pcr::kStateRunning);
}

// ---------------------------------------------------------------- step limit

namespace {

/// A session with max_step_um = 1500 on every actuator; leg 0 is jammed at 1 mm (its pot
/// reads ~997 um) while the host ramps its target up in steps of 600 um to 2200 um, each
/// within the limit of the previous target and of the measured position.
void ramp_a_jammed_leg(Sim &sim, int32_t *targets) {
    sim.boot();
    sim.start_session(1, 1500);
    sim.hw.plant[0].stuck = true;
    hold_targets(targets);
    CHECK(accepted_running(sim, targets));
    for (int32_t t = 1600; t <= 2200; t += 600) {
        targets[0] = t;
        CHECK(accepted_running(sim, targets));
        sim.run_ms(35);
    }
    sim.take_frames();
}

/// A SETPOINTS refused with ERROR step: fault bit 5 latched, every motor braked, one FAULT
/// frame naming `offenders`, a TELEMETRY after it, the seq not advanced.
void check_step_refusal(Sim &sim, const int32_t *targets, uint16_t offenders) {
    uint16_t seq_before = uint16_t(sim.host_seq - 1);
    std::vector<SentFrame> frames = setpoints_answer(sim, targets);
    CHECK(error_codes(frames) == std::vector<int>(1, pcr::kErrStep));
    CHECK_EQ(int(sim.board.state()), pcr::kStateFaulted);
    CHECK(sim.board.faults() & pcr::kFaultStep);
    CHECK_EQ(int(pcr::kFaultStep), 1 << 5);
    CHECK(sim.all_braked());
    CHECK_EQ(count_type(frames, pcr::kMsgFault), 1);
    const SentFrame *fault = first_of(frames, pcr::kMsgFault);
    if (fault) {
        pcr::ByteReader r(fault->body.data(), uint16_t(fault->body.size()));
        CHECK(r.u16() & pcr::kFaultStep);
        CHECK_EQ(int(r.u16()), pcr::kFaultStep);
        CHECK_EQ(int(r.u16()), int(offenders));
    }
    CHECK(!frames.empty() && frames.back().type == pcr::kMsgTelemetry);  // ERROR, FAULT, then TELEMETRY
    pcr::Telemetry t;
    CHECK(last_telemetry(frames, &t));
    CHECK_EQ(int(t.state), pcr::kStateFaulted);
    CHECK_EQ(int(t.setpoint_seq), int(seq_before));
}

}  // namespace

TEST(a_target_beyond_the_step_limit_from_the_present_target_is_refused_whole) {
    Sim sim;
    int32_t targets[pcr::kActuatorCount];
    ramp_a_jammed_leg(sim, targets);
    // 500 um is close to where leg 0 really is (~1 mm) but 1700 um from its present target.
    targets[0] = 500;
    targets[4] = 1500;  // a legal change on another actuator: refused with the rest of the frame
    check_step_refusal(sim, targets, 1 << 0);
    CHECK_EQ(int(sim.board.config().actuators[0].max_step_um), 1500);
}

TEST(a_target_beyond_the_step_limit_from_the_measured_position_is_refused_whole) {
    Sim sim;
    int32_t targets[pcr::kActuatorCount];
    ramp_a_jammed_leg(sim, targets);
    // 600 um from the present target (2200), 1800 um from the measured ~1 mm.
    targets[0] = 2800;
    check_step_refusal(sim, targets, 1 << 0);
}

TEST(the_fault_frame_names_every_offending_actuator) {
    Sim sim;
    int32_t targets[pcr::kActuatorCount];
    ramp_a_jammed_leg(sim, targets);
    targets[0] = 500;          // from the present target
    targets[7] = 5000 + 1501;  // cable 7: from both
    check_step_refusal(sim, targets, (1 << 0) | (1 << 7));
}

TEST(a_disabled_actuator_is_not_step_checked) {
    // Its setpoint is ignored anyway (it stays braked), so it cannot be a step.
    Sim sim;
    sim.boot();
    sim.start_session(1, 1500);
    pcr::ActuatorConfig c = sim.board.config().actuators[3];
    c.flags = 0;  // disabled
    sim.send_config(c);
    sim.run_ms(5);
    sim.take_frames();
    int32_t targets[pcr::kActuatorCount];
    hold_targets(targets);
    targets[3] = 9000;
    CHECK(accepted_running(sim, targets));
    sim.run_ms(100);
    CHECK(sim.hw.motor_braked(3));
    CHECK(std::fabs(sim.hw.plant[3].position_um - 1000.0) < 1.0);
}

TEST(targets_within_the_step_limit_are_accepted_and_braked_means_measured) {
    Sim sim;
    int32_t targets[pcr::kActuatorCount];
    ramp_a_jammed_leg(sim, targets);
    targets[0] = 2800;
    setpoints_answer(sim, targets);  // refused: step
    CHECK(sim.board.faults() & pcr::kFaultStep);
    sim.hw.plant[0].stuck = false;
    sim.send_fault_ack(0xFFFF);
    sim.run_ms(5);
    CHECK_EQ(int(sim.board.state()), pcr::kStateIdle);
    // Braked, the present target is the measured position (~1 mm), not the last accepted
    // target (2200 um): 200 um is 800 um from the leg but 2000 um from that old target.
    targets[0] = 200;
    CHECK(accepted_running(sim, targets));
    // Steps of 1000 um, each well within 1500 of the last target and of the leg, are obeyed.
    for (int32_t t = 1000; t <= 5000; t += 1000) {
        targets[0] = t;
        CHECK(accepted_running(sim, targets));
        sim.stream_setpoints(targets, 25.0, 400);
    }
    CHECK_EQ(int(sim.board.faults()), 0);
    CHECK(std::fabs(sim.hw.plant[0].position_um - 5000.0) <= 100.0);
}

TEST(the_step_check_uses_the_position_in_the_calibration_just_received) {
    // The host's calibration of leg 0 reads 3 mm more than the built-in one. Its SETPOINTS,
    // queued right behind the configuration (no PI tick in between), asks for the position
    // the leg is at in the new calibration: not a step.
    Sim sim;
    sim.boot();
    sim.take_frames();
    sim.send_hello(77);
    sim.send_board_config(sim.board.config().board);
    pcr::ActuatorConfig shifted = sim.board.config().actuators[0];
    shifted.um_a += 3000;
    shifted.um_b += 3000;
    shifted.stroke_max_um += 3000;
    for (uint8_t i = 1; i < pcr::kActuatorCount; ++i) sim.send_config(sim.board.config().actuators[i]);
    sim.run_ms(5);
    sim.take_frames();
    sim.send_config(shifted);  // the last one of the session, in the same poll as the SETPOINTS
    int32_t targets[pcr::kActuatorCount];
    hold_targets(targets);
    targets[0] = 4000;  // 1 mm in the old calibration
    sim.send_setpoints(targets);
    sim.run_ms(0.25);   // one poll reads both (118 bytes), before its PI tick
    std::vector<SentFrame> frames = sim.take_frames();
    CHECK(error_codes(frames).empty());
    CHECK_EQ(int(sim.board.state()), pcr::kStateRunning);
    CHECK_EQ(int(sim.board.faults()), 0);
}

TEST(max_step_um_must_be_1_to_50000) {
    Sim sim;
    sim.boot();
    sim.take_frames();
    const uint16_t values[] = {0, 1, 50000, 50001};
    const bool valid[] = {false, true, true, false};
    for (int k = 0; k < 4; ++k) {
        pcr::ActuatorConfig c = sim.board.config().actuators[3];
        c.max_step_um = values[k];
        sim.send_config(c);
        sim.run_ms(5);
        std::vector<SentFrame> frames = sim.take_frames();
        if (valid[k]) {
            CHECK_EQ(count_type(frames, pcr::kMsgAck), 1);
            CHECK_EQ(int(sim.board.config().actuators[3].max_step_um), int(values[k]));
        } else {
            CHECK(error_codes(frames) == std::vector<int>(1, pcr::kErrBadValue));
            CHECK(sim.board.config().actuators[3].max_step_um != values[k]);
        }
    }
}

// ---------------------------------------------------------------- BRAKE

TEST(brake_stops_a_running_board_and_answers_with_telemetry) {
    Sim sim;
    sim.boot();
    sim.start_session();
    const int32_t far[pcr::kActuatorCount] = {9000, 9000, 9000, 9000, 9000, 9000, 45000, 45000, 45000, 45000};
    sim.stream_setpoints(far, 25.0, 200);
    CHECK_EQ(int(sim.board.state()), pcr::kStateRunning);
    CHECK(!sim.all_braked());
    sim.take_frames();
    sim.send_brake();
    sim.run_ms(1);  // no tick needed: braked in the handler
    std::vector<SentFrame> frames = sim.take_frames();
    CHECK_EQ(int(sim.board.state()), pcr::kStateIdle);
    CHECK(sim.all_braked());
    CHECK_EQ(count_type(frames, pcr::kMsgTelemetry), 1);
    CHECK_EQ(count_type(frames, pcr::kMsgError), 0);
    pcr::Telemetry t;
    CHECK(last_telemetry(frames, &t));
    CHECK_EQ(int(t.state), pcr::kStateIdle);
    for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) CHECK_EQ(int(t.actuators[i].output), 0);
    sim.run_ms(300);  // braked: no watchdog fault
    CHECK_EQ(int(sim.board.faults()), 0);
    // The session and the seq check stay: the host's next SETPOINTS is obeyed, a replay is stale.
    sim.take_frames();
    sim.host_seq = uint16_t(sim.host_seq - 2);
    sim.send_setpoints(far);
    sim.run_ms(5);
    CHECK(error_codes(sim.take_frames()) == std::vector<int>(1, pcr::kErrStale));
    sim.host_seq = uint16_t(sim.host_seq + 5);
    CHECK(accepted_running(sim, far));
}

TEST(brake_works_before_any_hello) {
    Sim sim;
    sim.boot();
    sim.take_frames();
    sim.send_brake();
    sim.run_ms(1);
    std::vector<SentFrame> frames = sim.take_frames();
    CHECK_EQ(count_type(frames, pcr::kMsgTelemetry), 1);
    CHECK_EQ(count_type(frames, pcr::kMsgError), 0);
    pcr::Telemetry t;
    CHECK(last_telemetry(frames, &t));
    CHECK_EQ(t.session_id, 0u);
    CHECK_EQ(int(t.state), pcr::kStateIdle);
    CHECK(sim.all_braked());
}

TEST(brake_leaves_a_faulted_board_faulted) {
    Sim sim;
    sim.boot();
    sim.start_session();
    int32_t hold[pcr::kActuatorCount];
    hold_targets(hold);
    CHECK(accepted_running(sim, hold));
    sim.run_ms(300);  // watchdog
    CHECK_EQ(int(sim.board.state()), pcr::kStateFaulted);
    sim.take_frames();
    sim.send_brake();
    sim.run_ms(1);
    std::vector<SentFrame> frames = sim.take_frames();
    pcr::Telemetry t;
    CHECK(last_telemetry(frames, &t));
    CHECK_EQ(int(t.state), pcr::kStateFaulted);
    CHECK_EQ(int(t.faults), pcr::kFaultWatchdog);
    CHECK_EQ(int(sim.board.state()), pcr::kStateFaulted);
    CHECK(sim.all_braked());
    uint8_t body[1] = {0};
    sim.send(pcr::kMsgBrake, body, 1);  // BRAKE has no body
    sim.run_ms(1);
    CHECK(error_codes(sim.take_frames()) == std::vector<int>(1, pcr::kErrBadLength));
}

// ---------------------------------------------------------------- link watchdog

namespace {

/// With watchdog_ms `wd`: a SETPOINTS accepted at the first poll after it is sent, then no
/// fault 1 ms and one poll step (0.25 ms, the granularity of Sim::run_ms and of this check)
/// before `wd`, and the fault exactly at `wd`.
void check_watchdog_edge(uint16_t wd) {
    Sim sim;
    sim.boot();
    pcr::BoardConfig b = sim.board.config().board;
    b.watchdog_ms = wd;
    sim.start_session();
    sim.send_board_config(b);
    sim.run_ms(5);
    CHECK_EQ(count_type(sim.take_frames(), pcr::kMsgAck), 1);
    int32_t hold[pcr::kActuatorCount];
    hold_targets(hold);
    sim.send_setpoints(hold);
    sim.run_ms(0.25);  // accepted now: the watchdog counts from this poll
    CHECK_EQ(int(sim.board.state()), pcr::kStateRunning);
    sim.run_ms(wd - 1);
    CHECK_EQ(int(sim.board.state()), pcr::kStateRunning);
    sim.run_ms(0.75);
    CHECK_EQ(int(sim.board.state()), pcr::kStateRunning);  // wd - 0.25 ms
    sim.run_ms(0.25);
    CHECK_EQ(int(sim.board.state()), pcr::kStateFaulted);  // wd: `>=`
    CHECK_EQ(int(sim.board.faults()), pcr::kFaultWatchdog);
    CHECK(sim.all_braked());
}

}  // namespace

TEST(link_watchdog_fires_at_watchdog_ms_and_not_before) {
    check_watchdog_edge(200);
    check_watchdog_edge(20);
    check_watchdog_edge(57);
}

TEST(link_watchdog_ms_must_be_20_to_200) {
    Sim sim;
    sim.boot();
    sim.take_frames();
    const uint16_t values[] = {19, 20, 200, 201, 10000};
    const bool valid[] = {false, true, true, false, false};
    for (int k = 0; k < 5; ++k) {
        pcr::BoardConfig b = sim.board.config().board;
        b.watchdog_ms = values[k];
        sim.send_board_config(b);
        sim.run_ms(5);
        std::vector<SentFrame> frames = sim.take_frames();
        if (valid[k]) {
            CHECK_EQ(count_type(frames, pcr::kMsgAck), 1);
            CHECK_EQ(int(sim.board.config().board.watchdog_ms), int(values[k]));
        } else {
            CHECK(error_codes(frames) == std::vector<int>(1, pcr::kErrBadValue));
            CHECK(sim.board.config().board.watchdog_ms != values[k]);
        }
    }
}

// ---------------------------------------------------------------- brake at boot

namespace {

/// Watches every I2C write of a boot: whether a motor of the shield written to decoded as
/// driving after it (the shields are written one after the other: shield 1 can only stop
/// once it is written to).
struct BootWatch {
    int writes;
    int writes_while_driving;
    int first_eeprom_read_after;  ///< I2C writes done when the EEPROM was first read (-1: not read)
};

BootWatch *watch_of(void *arg) { return static_cast<BootWatch *>(arg); }

void after_write(FakeHardware *hw, void *arg) {
    BootWatch *w = watch_of(arg);
    ++w->writes;
    for (uint8_t m = 0; m < 4; ++m) {
        if (hw->motor_duty(uint8_t(4 * hw->last_i2c_shield + m)) != 0) {
            ++w->writes_while_driving;
            return;
        }
    }
}

BootWatch *eeprom_watch = 0;
uint8_t (*real_eeprom_read)(void *, uint16_t) = 0;

uint8_t watched_eeprom_read(void *ctx, uint16_t addr) {
    if (eeprom_watch && eeprom_watch->first_eeprom_read_after < 0) {
        eeprom_watch->first_eeprom_read_after = eeprom_watch->writes;
    }
    return real_eeprom_read(ctx, addr);
}

/// Reboots `sim` (an MCU-only reset: the shields keep their registers) and watches it.
BootWatch reboot_watched(Sim &sim) {
    BootWatch w = {0, 0, -1};
    sim.hw.on_i2c_write = after_write;
    sim.hw.on_i2c_write_arg = &w;
    eeprom_watch = &w;
    real_eeprom_read = sim.hw.hal.eeprom_read;
    sim.hw.hal.eeprom_read = watched_eeprom_read;
    sim.boot();
    sim.hw.hal.eeprom_read = real_eeprom_read;
    sim.hw.on_i2c_write = 0;
    eeprom_watch = 0;
    return w;
}

}  // namespace

TEST(boot_brakes_every_motor_first_even_if_the_shields_were_driving) {
    Sim sim;
    sim.boot();
    sim.start_session();
    const int32_t far[pcr::kActuatorCount] = {9000, 9000, 9000, 9000, 9000, 9000, 45000, 45000, 45000, 45000};
    sim.stream_setpoints(far, 25.0, 200);
    int driving = 0;
    for (uint8_t slot = 0; slot < pcr::kActuatorCount; ++slot) driving += sim.hw.motor_duty(slot) != 0;
    CHECK_EQ(driving, int(pcr::kActuatorCount));  // every motor under PWM when the MCU resets
    BootWatch w = reboot_watched(sim);
    CHECK(w.writes > 0);
    CHECK_EQ(w.writes_while_driving, 0);  // a shield's very first write already stopped its motors
    CHECK(w.first_eeprom_read_after >= 3 * 3);  // three writes per shield before the EEPROM
    CHECK(sim.all_braked());
    CHECK_EQ(int(sim.board.state()), pcr::kStateIdle);
}

// ---------------------------------------------------------------- the TELEMETRY stream

namespace {

/// Runs `ms` in 1 ms steps, sending `targets` every `setpoint_ms` (0: none), and returns
/// the longest gap between two TELEMETRY frames and how many were sent.
void telemetry_gaps(Sim &sim, const int32_t *targets, int setpoint_ms, int ms, int *longest_ms, int *count) {
    int last = -1;
    *longest_ms = 0;
    *count = 0;
    for (int t = 0; t < ms; ++t) {
        if (setpoint_ms > 0 && t % setpoint_ms == 0) sim.send_setpoints(targets);
        sim.run_ms(1);
        int telemetry = count_type(sim.take_frames(), pcr::kMsgTelemetry);
        if (telemetry == 0) continue;
        if (last >= 0 && t - last > *longest_ms) *longest_ms = t - last;
        last = t;
        *count += telemetry;
    }
}

}  // namespace

// The host relies on it on a noisy line (docs/protocol.md Sec. 2.4): TELEMETRY at most
// idle_telemetry_ms apart in every state, the answers to slower SETPOINTS included, and at
// most one stream frame per idle_telemetry_ms between two answers.
TEST(telemetry_streams_every_idle_telemetry_ms_running_or_braked) {
    Sim sim;
    sim.boot();
    sim.start_session(21);
    pcr::BoardConfig streaming = sim.board.config().board;
    streaming.idle_telemetry_ms = 20;
    sim.send_board_config(streaming);
    sim.run_ms(5);
    sim.take_frames();
    int32_t hold[pcr::kActuatorCount];
    hold_targets(hold);
    int longest = 0;
    int count = 0;
    telemetry_gaps(sim, hold, 40, 1000, &longest, &count);  // SETPOINTS at 25 Hz
    CHECK_EQ(int(sim.board.state()), pcr::kStateRunning);
    CHECK(longest <= 21);
    CHECK(count >= 50);
    CHECK(count <= 75 + 1);  // tick_hz * (1 + floor(40 / 20)), the budget pcr-config checks
    sim.send_brake();
    telemetry_gaps(sim, hold, 0, 1000, &longest, &count);  // braked, no SETPOINTS
    CHECK(longest <= 21);
    CHECK(count >= 48);
    CHECK(count <= 51);
}
