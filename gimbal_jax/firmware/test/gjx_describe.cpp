#include "gjx_describe.hpp"

#include <string.h>

namespace gjx {
namespace {

struct Text {
  char* p; size_t cap; size_t n;
  void ch(char c) { if (n + 1 < cap) { p[n++] = c; p[n] = 0; } }
  void str(const char* s) { while (*s) ch(*s++); }
  void dec(uint32_t v) {
    char b[12]; int k = 0;
    do { b[k++] = static_cast<char>('0' + v % 10); v /= 10; } while (v);
    while (k) ch(b[--k]);
  }
  void sdec(int32_t v) {
    if (v < 0) { ch('-'); dec(static_cast<uint32_t>(-(static_cast<int64_t>(v)))); } else dec(static_cast<uint32_t>(v));
  }
  void hex(uint32_t v, int digits) {
    for (int i = digits - 1; i >= 0; --i) ch("0123456789abcdef"[(v >> (4 * i)) & 15]);
  }
  void f32(float x) { uint32_t u; memcpy(&u, &x, 4); hex(u, 8); }
  void key(const char* k) { if (n) ch(' '); str(k); ch('='); }
  void u(const char* k, uint32_t v) { key(k); dec(v); }
  void fa(const char* k, const float* a, unsigned m) {
    key(k); for (unsigned i = 0; i < m; ++i) { if (i) ch(','); f32(a[i]); }
  }
};

template <class M>
size_t finish(const Frame& f, const M& m, uint8_t* out) {
  uint8_t p[kMaxPayload];
  const size_t len = encode_payload(m, p);
  return encode_frame(f.msg_id, f.seq, p, len, out);
}

}  // namespace

size_t describe_and_reencode(const Frame& f, char* desc, size_t cap, uint8_t* out) {
  Text t{desc, cap, 0};
  if (cap) desc[0] = 0;
  const Decode d = check_payload(f.msg_id, f.payload, f.len);
  if (d != Decode::Ok) return 0;
  switch (f.msg_id) {
    case SET_POINT: {
      SetPoint m; decode(f, m);
      t.u("t_us", m.t_us); t.u("n", m.n); t.fa("q", m.q, m.n); t.fa("qd", m.qd, m.n);
      return finish(f, m, out);
    }
    case SET_GAINS: {
      SetGains m; decode(f, m);
      t.u("controller", m.controller); t.u("first", m.first); t.u("count", m.count);
      t.u("n", m.n); t.u("last", m.last); t.fa("values", m.values, m.count * m.n);
      return finish(f, m, out);
    }
    case HELLO: {
      Hello m; decode(f, m);
      t.u("version", m.version);
      return finish(f, m, out);
    }
    case TEST_MODE: {
      TestMode m; decode(f, m);
      t.u("mode", m.mode); t.u("duration_ms", m.duration_ms); t.u("argument", m.argument);
      return finish(f, m, out);
    }
    case SET_TARGET: {
      SetTarget m; decode(f, m);
      t.u("t_us", m.t_us); t.u("kind", m.kind);
      const float v[6] = {m.x, m.y, m.z, m.vx, m.vy, m.vz};
      const char* names[6] = {"x", "y", "z", "vx", "vy", "vz"};
      for (int k = 0; k < 6; ++k) { t.key(names[k]); t.f32(v[k]); }
      return finish(f, m, out);
    }
    case ENABLE: case DISABLE: case HEARTBEAT: case CLEAR_FAULT:
      t.str("-");
      return encode_frame(f.msg_id, f.seq, f.payload, 0, out);
    case TELEMETRY: {
      Telemetry m; decode(f, m);
      t.u("boot_id", m.boot_id); t.u("t_us", m.t_us); t.u("flags", m.flags);
      t.u("fault", m.fault); t.u("n", m.n); t.u("sp_seq", m.sp_seq); t.u("cmd_seq", m.cmd_seq);
      t.key("counts");
      for (unsigned j = 0; j < m.n; ++j) { if (j) t.ch(','); t.sdec(m.counts[j]); }
      t.fa("gyro", m.gyro, m.n); t.fa("voltage", m.voltage, m.n); t.fa("current", m.current, m.n);
      return finish(f, m, out);
    }
    case ACK: {
      Ack m; decode(f, m);
      t.u("msg_id", m.msg_id); t.u("seq", m.seq);
      return finish(f, m, out);
    }
    case NACK: {
      Nack m; decode(f, m);
      t.u("msg_id", m.msg_id); t.u("seq", m.seq); t.u("reason", m.reason);
      return finish(f, m, out);
    }
    case FAULT: {
      Fault m; decode(f, m);
      t.u("code", m.code); t.u("flags", m.flags); t.u("t_us", m.t_us);
      return finish(f, m, out);
    }
    case INFO: {
      Info m; decode(f, m);
      t.u("version", m.version); t.u("n", m.n); t.u("boot_id", m.boot_id); t.u("t_us", m.t_us);
      t.u("control_rate_hz", m.control_rate_hz); t.u("watchdog_hold_ms", m.watchdog_hold_ms);
      t.u("watchdog_disable_ms", m.watchdog_disable_ms); t.u("supported", m.supported);
      t.u("controllers", m.controllers); t.key("clock_scale"); t.f32(m.clock_scale);
      t.key("firmware_id");
      for (int k = 0; k < 8; ++k) t.hex(static_cast<uint8_t>(m.firmware_id[k]), 2);
      t.fa("counts_per_rev", m.counts_per_rev, m.n); t.fa("reduction", m.reduction, m.n);
      t.fa("limit_lo", m.limit_lo, m.n); t.fa("limit_hi", m.limit_hi, m.n);
      return finish(f, m, out);
    }
    default:
      return 0;
  }
}

}  // namespace gjx
