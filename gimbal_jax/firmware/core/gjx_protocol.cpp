// Protocol v2 codec: see gjx_protocol.hpp and gimbal_jax/hil/protocol.py.
#include "gjx_protocol.hpp"

#include <string.h>

namespace gjx {
namespace {

struct Crc8Table {
  uint8_t t[256];
  constexpr Crc8Table() : t() {
    for (int b = 0; b < 256; ++b) {
      uint8_t c = static_cast<uint8_t>(b);
      for (int i = 0; i < 8; ++i) c = (c & 0x80) ? static_cast<uint8_t>((c << 1) ^ 0x07)
                                                 : static_cast<uint8_t>(c << 1);
      t[b] = c;
    }
  }
};
constexpr Crc8Table kCrc8;

// CRC-16/CCITT-FALSE, one table entry per byte (512 bytes of flash; the bitwise loop costs
// ~6 instructions a bit, most of a control period's budget for an 80-byte telemetry frame)
struct Crc16Table {
  uint16_t t[256];
  constexpr Crc16Table() : t() {
    for (int b = 0; b < 256; ++b) {
      uint16_t c = static_cast<uint16_t>(b << 8);
      for (int i = 0; i < 8; ++i)
        c = (c & 0x8000) ? static_cast<uint16_t>((c << 1) ^ 0x1021) : static_cast<uint16_t>(c << 1);
      t[b] = c;
    }
  }
};
constexpr Crc16Table kCrc16;

// little-endian writer / reader over a payload
struct Writer {
  uint8_t* p; size_t n;
  void u8(uint8_t v) { p[n++] = v; }
  void u16(uint16_t v) { u8(static_cast<uint8_t>(v)); u8(static_cast<uint8_t>(v >> 8)); }
  void u32(uint32_t v) { u16(static_cast<uint16_t>(v)); u16(static_cast<uint16_t>(v >> 16)); }
  void i32(int32_t v) { uint32_t u; memcpy(&u, &v, 4); u32(u); }
  void f32(float v) { uint32_t u; memcpy(&u, &v, 4); u32(u); }
};
struct Reader {
  const uint8_t* p; size_t n;
  uint8_t u8() { return p[n++]; }
  uint16_t u16() { uint16_t lo = u8(); return static_cast<uint16_t>(lo | (u8() << 8)); }
  uint32_t u32() { uint32_t lo = u16(); return lo | (static_cast<uint32_t>(u16()) << 16); }
  int32_t i32() { uint32_t u = u32(); int32_t v; memcpy(&v, &u, 4); return v; }
  float f32() { uint32_t u = u32(); float v; memcpy(&v, &u, 4); return v; }
};

// Each layout: fixed part's size, the byte offset of n (and of count; -1 none), the bytes of
// the per-joint arrays per joint, and the bytes of the count*n arrays per value.
struct LayoutInfo { uint8_t id; uint8_t fixed; int8_t n_at; int8_t count_at; uint8_t per_n;
                    uint8_t per_count_n; };
constexpr LayoutInfo kLayouts[] = {
    {SET_POINT, 5, 4, -1, 8, 0},   {SET_GAINS, 5, 3, 2, 0, 4}, {ENABLE, 0, -1, -1, 0, 0},
    {DISABLE, 0, -1, -1, 0, 0},    {HEARTBEAT, 0, -1, -1, 0, 0}, {HELLO, 1, -1, -1, 0, 0},
    {CLEAR_FAULT, 0, -1, -1, 0, 0}, {TEST_MODE, 5, -1, -1, 0, 0}, {SET_TARGET, 29, -1, -1, 0, 0},
    {TELEMETRY, 16, 11, -1, 16, 0}, {ACK, 3, -1, -1, 0, 0},
    {NACK, 4, -1, -1, 0, 0},       {FAULT, 7, -1, -1, 0, 0},    {INFO, 33, 1, -1, 16, 0},
};

}  // namespace

uint8_t crc8(const uint8_t* data, size_t len) {
  uint8_t c = 0;
  for (size_t i = 0; i < len; ++i) c = kCrc8.t[c ^ data[i]];
  return c;
}

uint16_t crc16(const uint8_t* data, size_t len, uint16_t init) {
  uint16_t c = init;
  for (size_t i = 0; i < len; ++i)
    c = static_cast<uint16_t>((c << 8) ^ kCrc16.t[((c >> 8) ^ data[i]) & 0xFF]);
  return c;
}

size_t encode_frame(uint8_t msg_id, uint16_t seq, const uint8_t* payload, size_t len,
                    uint8_t* out, uint8_t version) {
  if (len > kMaxPayload) return 0;
  out[0] = kStart0; out[1] = kStart1; out[2] = version; out[3] = static_cast<uint8_t>(len);
  out[4] = msg_id; out[5] = static_cast<uint8_t>(seq); out[6] = static_cast<uint8_t>(seq >> 8);
  out[7] = crc8(out + 2, 5);
  if (len) memcpy(out + kHeaderSize, payload, len);
  const uint16_t c = crc16(out + 2, 6 + len);
  out[kHeaderSize + len] = static_cast<uint8_t>(c);
  out[kHeaderSize + len + 1] = static_cast<uint8_t>(c >> 8);
  return kHeaderSize + len + 2;
}

Decode check_payload(uint8_t msg_id, const uint8_t* p, size_t len) {
  for (const LayoutInfo& l : kLayouts) {
    if (l.id != msg_id) continue;
    if (len < l.fixed) return Decode::BadPayload;
    size_t need = l.fixed;
    if (l.n_at >= 0) {
      const size_t n = p[l.n_at];
      need += l.per_n * n;
      if (l.count_at >= 0) need += static_cast<size_t>(l.per_count_n) * p[l.count_at] * n;
    }
    return need == len ? Decode::Ok : Decode::BadPayload;
  }
  return Decode::UnknownId;
}

#define GJX_CHECK(f)                                                    \
  do {                                                                   \
    const Decode d_ = check_payload((f).msg_id, (f).payload, (f).len);   \
    if (d_ != Decode::Ok) return d_;                                     \
  } while (0)

Decode decode(const Frame& f, SetPoint& m) {
  if (f.msg_id != SET_POINT) return Decode::BadPayload;
  GJX_CHECK(f);
  Reader r{f.payload, 0};
  m.t_us = r.u32(); m.n = r.u8();
  for (unsigned j = 0; j < m.n; ++j) m.q[j] = r.f32();
  for (unsigned j = 0; j < m.n; ++j) m.qd[j] = r.f32();
  return Decode::Ok;
}

Decode decode(const Frame& f, SetGains& m) {
  if (f.msg_id != SET_GAINS) return Decode::BadPayload;
  GJX_CHECK(f);
  Reader r{f.payload, 0};
  m.controller = r.u8(); m.first = r.u8(); m.count = r.u8(); m.n = r.u8(); m.last = r.u8();
  for (unsigned k = 0; k < static_cast<unsigned>(m.count) * m.n; ++k) m.values[k] = r.f32();
  return Decode::Ok;
}

Decode decode(const Frame& f, Hello& m) {
  if (f.msg_id != HELLO) return Decode::BadPayload;
  GJX_CHECK(f);
  m.version = f.payload[0];
  return Decode::Ok;
}

Decode decode(const Frame& f, TestMode& m) {
  if (f.msg_id != TEST_MODE) return Decode::BadPayload;
  GJX_CHECK(f);
  Reader r{f.payload, 0};
  m.mode = r.u8(); m.duration_ms = r.u16(); m.argument = r.u16();
  return Decode::Ok;
}

Decode decode(const Frame& f, SetTarget& m) {
  if (f.msg_id != SET_TARGET) return Decode::BadPayload;
  GJX_CHECK(f);
  Reader r{f.payload, 0};
  m.t_us = r.u32(); m.kind = r.u8();
  m.x = r.f32(); m.y = r.f32(); m.z = r.f32(); m.vx = r.f32(); m.vy = r.f32(); m.vz = r.f32();
  return Decode::Ok;
}

Decode decode(const Frame& f, Telemetry& m) {
  if (f.msg_id != TELEMETRY) return Decode::BadPayload;
  GJX_CHECK(f);
  Reader r{f.payload, 0};
  m.boot_id = r.u32(); m.t_us = r.u32(); m.flags = r.u16(); m.fault = r.u8(); m.n = r.u8();
  m.sp_seq = r.u16(); m.cmd_seq = r.u16();
  for (unsigned j = 0; j < m.n; ++j) m.counts[j] = r.i32();
  for (unsigned j = 0; j < m.n; ++j) m.gyro[j] = r.f32();
  for (unsigned j = 0; j < m.n; ++j) m.voltage[j] = r.f32();
  for (unsigned j = 0; j < m.n; ++j) m.current[j] = r.f32();
  return Decode::Ok;
}

Decode decode(const Frame& f, Ack& m) {
  if (f.msg_id != ACK) return Decode::BadPayload;
  GJX_CHECK(f);
  Reader r{f.payload, 0};
  m.msg_id = r.u8(); m.seq = r.u16();
  return Decode::Ok;
}

Decode decode(const Frame& f, Nack& m) {
  if (f.msg_id != NACK) return Decode::BadPayload;
  GJX_CHECK(f);
  Reader r{f.payload, 0};
  m.msg_id = r.u8(); m.seq = r.u16(); m.reason = r.u8();
  return Decode::Ok;
}

Decode decode(const Frame& f, Fault& m) {
  if (f.msg_id != FAULT) return Decode::BadPayload;
  GJX_CHECK(f);
  Reader r{f.payload, 0};
  m.code = r.u8(); m.flags = r.u16(); m.t_us = r.u32();
  return Decode::Ok;
}

Decode decode(const Frame& f, Info& m) {
  if (f.msg_id != INFO) return Decode::BadPayload;
  GJX_CHECK(f);
  Reader r{f.payload, 0};
  m.version = r.u8(); m.n = r.u8();
  if (m.n > kMaxJoints) return Decode::BadPayload;  // cannot happen in 128 bytes
  m.boot_id = r.u32(); m.t_us = r.u32(); m.control_rate_hz = r.u16();
  m.watchdog_hold_ms = r.u16(); m.watchdog_disable_ms = r.u16(); m.supported = r.u32();
  m.controllers = r.u8(); m.clock_scale = r.f32();
  for (int k = 0; k < 8; ++k) m.firmware_id[k] = static_cast<char>(r.u8());
  for (unsigned j = 0; j < m.n; ++j) m.counts_per_rev[j] = r.f32();
  for (unsigned j = 0; j < m.n; ++j) m.reduction[j] = r.f32();
  for (unsigned j = 0; j < m.n; ++j) m.limit_lo[j] = r.f32();
  for (unsigned j = 0; j < m.n; ++j) m.limit_hi[j] = r.f32();
  return Decode::Ok;
}

size_t encode_payload(const SetPoint& m, uint8_t* p) {
  if (m.n > 15) return 0;
  Writer w{p, 0};
  w.u32(m.t_us); w.u8(m.n);
  for (unsigned j = 0; j < m.n; ++j) w.f32(m.q[j]);
  for (unsigned j = 0; j < m.n; ++j) w.f32(m.qd[j]);
  return w.n;
}

size_t encode_payload(const SetGains& m, uint8_t* p) {
  const unsigned k = static_cast<unsigned>(m.count) * m.n;
  if (k > 30) return 0;
  Writer w{p, 0};
  w.u8(m.controller); w.u8(m.first); w.u8(m.count); w.u8(m.n); w.u8(m.last);
  for (unsigned i = 0; i < k; ++i) w.f32(m.values[i]);
  return w.n;
}

size_t encode_payload(const Hello& m, uint8_t* p) { p[0] = m.version; return 1; }

size_t encode_payload(const TestMode& m, uint8_t* p) {
  Writer w{p, 0};
  w.u8(m.mode); w.u16(m.duration_ms); w.u16(m.argument);
  return w.n;
}

size_t encode_payload(const SetTarget& m, uint8_t* p) {
  Writer w{p, 0};
  w.u32(m.t_us); w.u8(m.kind);
  w.f32(m.x); w.f32(m.y); w.f32(m.z); w.f32(m.vx); w.f32(m.vy); w.f32(m.vz);
  return w.n;
}

size_t encode_payload(const Telemetry& m, uint8_t* p) {
  if (m.n > 7) return 0;
  Writer w{p, 0};
  w.u32(m.boot_id); w.u32(m.t_us); w.u16(m.flags); w.u8(m.fault); w.u8(m.n);
  w.u16(m.sp_seq); w.u16(m.cmd_seq);
  for (unsigned j = 0; j < m.n; ++j) w.i32(m.counts[j]);
  for (unsigned j = 0; j < m.n; ++j) w.f32(m.gyro[j]);
  for (unsigned j = 0; j < m.n; ++j) w.f32(m.voltage[j]);
  for (unsigned j = 0; j < m.n; ++j) w.f32(m.current[j]);
  return w.n;
}

size_t encode_payload(const Ack& m, uint8_t* p) {
  Writer w{p, 0};
  w.u8(m.msg_id); w.u16(m.seq);
  return w.n;
}

size_t encode_payload(const Nack& m, uint8_t* p) {
  Writer w{p, 0};
  w.u8(m.msg_id); w.u16(m.seq); w.u8(m.reason);
  return w.n;
}

size_t encode_payload(const Fault& m, uint8_t* p) {
  Writer w{p, 0};
  w.u8(m.code); w.u16(m.flags); w.u32(m.t_us);
  return w.n;
}

size_t encode_payload(const Info& m, uint8_t* p) {
  if (m.n > kMaxJoints) return 0;
  Writer w{p, 0};
  w.u8(m.version); w.u8(m.n); w.u32(m.boot_id); w.u32(m.t_us); w.u16(m.control_rate_hz);
  w.u16(m.watchdog_hold_ms); w.u16(m.watchdog_disable_ms); w.u32(m.supported);
  w.u8(m.controllers); w.f32(m.clock_scale);
  for (int k = 0; k < 8; ++k) w.u8(static_cast<uint8_t>(m.firmware_id[k]));
  for (unsigned j = 0; j < m.n; ++j) w.f32(m.counts_per_rev[j]);
  for (unsigned j = 0; j < m.n; ++j) w.f32(m.reduction[j]);
  for (unsigned j = 0; j < m.n; ++j) w.f32(m.limit_lo[j]);
  for (unsigned j = 0; j < m.n; ++j) w.f32(m.limit_hi[j]);
  return w.n;
}

// ---------------------------------------------------------------- receiver

void FrameDecoder::init(uint8_t version, uint32_t timeout_us) {
  head_ = len_ = 0;
  version_ = version;
  timeout_us_ = timeout_us;
  last_byte_us_ = 0;
  have_last_byte_ = merge_resync_ = false;
  stats_ = DecoderStats{0, 0, 0, 0, 0, 0, 0, -1};
}

void FrameDecoder::feed(const uint8_t* data, size_t len, uint32_t now_us, FrameSink sink,
                        void* ctx) {
  if (len) { last_byte_us_ = now_us; have_last_byte_ = true; }
  merge_resync_ = false;
  while (len) {
    if (head_) { memmove(buf_, buf_ + head_, len_); head_ = 0; }
    size_t k = kCap - len_;
    if (k > len) k = len;
    memcpy(buf_ + len_, data, k);
    len_ += k; data += k; len -= k;
    scan(false, sink, ctx);
  }
  merge_resync_ = false;
}

void FrameDecoder::expire(uint32_t now_us, FrameSink sink, void* ctx) {
  if (!len_ || !have_last_byte_ || static_cast<uint32_t>(now_us - last_byte_us_) < timeout_us_)
    return;
  stats_.timeouts++;
  merge_resync_ = false;
  scan(true, sink, ctx);
}

// protocol.FrameDecoder._scan on buf_[head_, head_+len_).  merge_resync_ is set when a scan
// ended skipping a garbage run (everything but a trailing A5) and the same feed() refills the
// buffer: the run continues, as protocol.py (one buffer for the whole chunk) counts it once.
void FrameDecoder::scan(bool final, FrameSink sink, void* ctx) {
  for (;;) {
    size_t i = 0;
    while (i + 1 < len_ && !(at(i) == kStart0 && at(i + 1) == kStart1)) ++i;
    if (i + 1 >= len_) {  // no start marker
      const size_t keep = (len_ && at(len_ - 1) == kStart0 && !final) ? 1 : 0;
      if (len_ - keep) {
        if (!merge_resync_) stats_.resyncs++;
        skip(len_ - keep);
        merge_resync_ = true;
      } else {
        merge_resync_ = merge_resync_ && keep;
      }
      return;
    }
    if (i) {
      if (!merge_resync_) stats_.resyncs++;
      skip(i);
    }
    merge_resync_ = false;
    if (len_ < kHeaderSize) {
      if (final) { skip(1); continue; }
      return;
    }
    const uint8_t ver = at(2), length = at(3);
    if (crc8(buf_ + head_ + 2, 5) != at(7)) {
      stats_.crc_errors++;
      stats_.header_errors++;
      skip(1);
      continue;
    }
    if (ver != version_ || length > kMaxPayload) {
      stats_.bad_headers++;
      if (ver != version_) stats_.foreign_version = ver;
      skip(1);
      continue;
    }
    const size_t end = kHeaderSize + length + 2;
    if (len_ < end) {
      if (final) { skip(1); continue; }
      return;
    }
    const uint16_t want = static_cast<uint16_t>(at(end - 2) | (at(end - 1) << 8));
    if (crc16(buf_ + head_ + 2, end - 4) != want) {
      stats_.crc_errors++;
      skip(1);
      continue;
    }
    frame_.msg_id = at(4);
    frame_.seq = static_cast<uint16_t>(at(5) | (at(6) << 8));
    frame_.len = length;
    memcpy(frame_.payload, buf_ + head_ + kHeaderSize, length);
    stats_.frames++;
    head_ += end; len_ -= end;
    if (sink) sink(frame_, ctx);
  }
}

}  // namespace gjx
