// Little-endian byte readers and writers over caller-owned buffers (no heap).
#ifndef PCR_WIRE_BYTES_H
#define PCR_WIRE_BYTES_H

#include <stdint.h>
#include <string.h>

namespace pcr {

/// Appends little-endian values to a fixed buffer; remembers overflow instead of writing past the end.
class ByteWriter {
public:
    /// Writes into `buf`, at most `cap` bytes.
    ByteWriter(uint8_t *buf, uint16_t cap) : buf_(buf), cap_(cap), len_(0), overflow_(false) {}
    /// Appends one value (u8 .. f32, little-endian; f32 as its IEEE-754 bits).
    void u8(uint8_t v) {
        if (len_ >= cap_) { overflow_ = true; return; }
        buf_[len_++] = v;
    }
    void u16(uint16_t v) { u8(uint8_t(v)); u8(uint8_t(v >> 8)); }
    void u32(uint32_t v) { u16(uint16_t(v)); u16(uint16_t(v >> 16)); }
    void i16(int16_t v) { u16(uint16_t(v)); }
    void i32(int32_t v) { u32(uint32_t(v)); }
    void f32(float v) {
        uint32_t bits;
        memcpy(&bits, &v, sizeof bits);
        u32(bits);
    }
    /// Field-list visitor (field_lists.h): writes each field, ignoring its name.
    void operator()(const char *, uint8_t v) { u8(v); }
    void operator()(const char *, uint16_t v) { u16(v); }
    void operator()(const char *, uint32_t v) { u32(v); }
    void operator()(const char *, int16_t v) { i16(v); }
    void operator()(const char *, int32_t v) { i32(v); }
    void operator()(const char *, float v) { f32(v); }
    /// Bytes written so far.
    uint16_t len() const { return len_; }
    /// True if every write fitted.
    bool ok() const { return !overflow_; }

private:
    uint8_t *buf_;
    uint16_t cap_;
    uint16_t len_;
    bool overflow_;
};

/// Reads little-endian values from a buffer; reading past the end yields 0 and marks the reader bad.
class ByteReader {
public:
    /// Reads from the `len` bytes at `buf`.
    ByteReader(const uint8_t *buf, uint16_t len) : buf_(buf), len_(len), pos_(0), bad_(false) {}
    /// Reads one value (u8 .. f32, little-endian; f32 from its IEEE-754 bits).
    uint8_t u8() {
        if (pos_ >= len_) { bad_ = true; return 0; }
        return buf_[pos_++];
    }
    uint16_t u16() { uint16_t lo = u8(); return uint16_t(lo | (uint16_t(u8()) << 8)); }
    uint32_t u32() { uint32_t lo = u16(); return lo | (uint32_t(u16()) << 16); }
    int16_t i16() { return int16_t(u16()); }
    int32_t i32() { return int32_t(u32()); }
    float f32() {
        uint32_t bits = u32();
        float v;
        memcpy(&v, &bits, sizeof v);
        return v;
    }
    /// Field-list visitor (field_lists.h): reads each field, ignoring its name.
    void operator()(const char *, uint8_t &v) { v = u8(); }
    void operator()(const char *, uint16_t &v) { v = u16(); }
    void operator()(const char *, uint32_t &v) { v = u32(); }
    void operator()(const char *, int16_t &v) { v = i16(); }
    void operator()(const char *, int32_t &v) { v = i32(); }
    void operator()(const char *, float &v) { v = f32(); }
    /// Bytes not read yet.
    uint16_t remaining() const { return uint16_t(len_ - pos_); }
    /// True if every read so far was in bounds.
    bool ok() const { return !bad_; }

private:
    const uint8_t *buf_;
    uint16_t len_;
    uint16_t pos_;
    bool bad_;
};

}  // namespace pcr

#endif
