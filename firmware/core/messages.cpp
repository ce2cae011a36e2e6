#include "messages.h"

#include "wire_bytes.h"

namespace pcr {

namespace {

uint16_t finish(const ByteWriter &w) { return w.ok() ? w.len() : 0; }

}  // namespace

uint16_t encode_board_config(const BoardConfig &m, uint8_t *out, uint16_t cap) {
    ByteWriter w(out, cap);
    w.u16(m.watchdog_ms);
    w.u16(m.loop_rate_hz);
    w.u16(m.idle_telemetry_ms);
    return finish(w);
}

uint16_t encode_actuator_config(const ActuatorConfig &m, uint8_t *out, uint16_t cap) {
    ByteWriter w(out, cap);
    w.u8(m.index);
    w.u8(m.flags);
    w.u16(m.adc_a);
    w.i32(m.um_a);
    w.u16(m.adc_b);
    w.i32(m.um_b);
    w.i32(m.stroke_min_um);
    w.i32(m.stroke_max_um);
    w.f32(m.kp_per_mm);
    w.f32(m.ki_per_mm_s);
    w.f32(m.integral_limit);
    w.u16(m.max_duty);
    w.u16(m.min_duty);
    w.u16(m.deadband_um);
    w.u16(m.tracking_limit_um);
    w.u16(m.tracking_time_ms);
    w.u16(m.stall_duty);
    w.u16(m.stall_um);
    w.u16(m.stall_time_ms);
    w.u8(m.adc_channel);
    w.u8(m.motor);
    w.u8(m.pot_margin_counts);
    return finish(w);
}

uint16_t encode_ready(const Ready &m, uint8_t *out, uint16_t cap) {
    ByteWriter w(out, cap);
    w.u8(m.firmware_major);
    w.u8(m.firmware_minor);
    w.u8(m.firmware_patch);
    w.u8(m.protocol_version);
    w.u8(m.actuator_count);
    w.u8(m.reset_cause);
    w.u8(m.config_source);
    w.u8(m.state);
    return finish(w);
}

uint16_t encode_telemetry(const Telemetry &m, uint8_t *out, uint16_t cap) {
    if (m.count > kMaxActuators || m.force_count > m.count) return 0;
    ByteWriter w(out, cap);
    w.u16(m.setpoint_seq);
    w.u32(m.board_time_ms);
    w.u8(m.state);
    w.u16(m.faults);
    w.u16(m.loop_overruns);
    w.u16(m.loop_us_max);
    w.u16(m.rx_dropped);
    w.u16(m.settled_mask);
    w.u16(m.limit_mask);
    w.u16(m.tracking_mask);
    w.u16(m.stall_mask);
    w.u8(m.count);
    w.u8(m.force_count);
    for (uint8_t i = 0; i < m.count; ++i) {
        w.i32(m.actuators[i].position_um);
        w.i16(m.actuators[i].output);
    }
    for (uint8_t i = 0; i < m.force_count; ++i) w.i16(m.force_mn[i]);
    return finish(w);
}

uint16_t encode_fault(const FaultReport &m, uint8_t *out, uint16_t cap) {
    ByteWriter w(out, cap);
    w.u16(m.faults);
    w.u16(m.new_faults);
    w.u16(m.actuator_mask);
    w.u32(m.board_time_ms);
    w.u16(m.setpoint_seq);
    return finish(w);
}

uint16_t encode_ack(const Ack &m, uint8_t *out, uint16_t cap) {
    ByteWriter w(out, cap);
    w.u8(m.acked_type);
    w.u16(m.acked_seq);
    return finish(w);
}

uint16_t encode_error(const ErrorReply &m, uint8_t *out, uint16_t cap) {
    ByteWriter w(out, cap);
    w.u8(m.rejected_type);
    w.u16(m.rejected_seq);
    w.u8(m.code);
    return finish(w);
}

bool decode_board_config(const uint8_t *body, uint16_t len, BoardConfig *m) {
    if (len != kConfigBoardLen) return false;
    ByteReader r(body, len);
    m->watchdog_ms = r.u16();
    m->loop_rate_hz = r.u16();
    m->idle_telemetry_ms = r.u16();
    return r.ok();
}

bool decode_actuator_config(const uint8_t *body, uint16_t len, ActuatorConfig *m) {
    if (len != kConfigActuatorLen) return false;
    ByteReader r(body, len);
    m->index = r.u8();
    m->flags = r.u8();
    m->adc_a = r.u16();
    m->um_a = r.i32();
    m->adc_b = r.u16();
    m->um_b = r.i32();
    m->stroke_min_um = r.i32();
    m->stroke_max_um = r.i32();
    m->kp_per_mm = r.f32();
    m->ki_per_mm_s = r.f32();
    m->integral_limit = r.f32();
    m->max_duty = r.u16();
    m->min_duty = r.u16();
    m->deadband_um = r.u16();
    m->tracking_limit_um = r.u16();
    m->tracking_time_ms = r.u16();
    m->stall_duty = r.u16();
    m->stall_um = r.u16();
    m->stall_time_ms = r.u16();
    m->adc_channel = r.u8();
    m->motor = r.u8();
    m->pot_margin_counts = r.u8();
    return r.ok();
}

bool decode_setpoints(const uint8_t *body, uint16_t len, Setpoints *m) {
    if (len < 1) return false;
    ByteReader r(body, len);
    m->count = r.u8();
    if (m->count > kMaxActuators || len != 1 + 4 * uint16_t(m->count)) return false;
    for (uint8_t i = 0; i < m->count; ++i) m->target_um[i] = r.i32();
    return r.ok();
}

bool decode_fault_ack(const uint8_t *body, uint16_t len, FaultAck *m) {
    if (len != kFaultAckLen) return false;
    ByteReader r(body, len);
    m->clear_mask = r.u16();
    return r.ok();
}

}  // namespace pcr
