// C ABI of the core for the host (ctypes: tests/test_firmware.py; a native virtual device).
// Callers allocate every object (gjx_sizeof_*); nothing here allocates.
#include <string.h>

#include "gjx_capi.hpp"
#include "gjx_control.hpp"
#include "gjx_describe.hpp"
#include "gjx_device.hpp"
#include "gjx_hybrid.hpp"
#include "gjx_protocol.hpp"

using namespace gjx;

// host/gjx_solver_capi.cpp: a gjx::Hybrid in its box (native_solver.NativeSolver)
extern "C" uint32_t gjx_hybrid_solve(void* box, const float* t, const float* q_prev, float* q,
                                     SolveInfo* info);
extern "C" void gjx_hybrid_reset(void* box);

namespace {

// decoded frames as records: msg_id, seq (LE), len, payload
void frame_record(const Frame& f, void* ctx) {
  Out& o = *static_cast<Out*>(ctx);
  const uint8_t h[4] = {f.msg_id, static_cast<uint8_t>(f.seq), static_cast<uint8_t>(f.seq >> 8),
                        f.len};
  put(o, h, 4);
  put(o, f.payload, f.len);
}

// the on-board solver of a device: a Hybrid box of gjx_solver_capi.cpp
uint32_t hybrid_solve(const float* t, const float* q_prev, float* q, void* hybrid) {
  SolveInfo info;
  gjx_hybrid_solve(hybrid, t, q_prev, q, &info);
  return info.status;
}
void hybrid_reset(void* hybrid) { gjx_hybrid_reset(hybrid); }

// emitted frames as records: telemetry flag, len (LE u16), frame bytes
void emit_record(const uint8_t* frame, size_t len, bool telemetry, void* ctx) {
  Out& o = *static_cast<Out*>(ctx);
  const uint8_t h[3] = {static_cast<uint8_t>(telemetry), static_cast<uint8_t>(len),
                        static_cast<uint8_t>(len >> 8)};
  put(o, h, 3);
  put(o, frame, len);
}

}  // namespace

extern "C" {

uint32_t gjx_abi_version() { return 1; }
size_t gjx_sizeof_decoder() { return sizeof(FrameDecoder); }
size_t gjx_sizeof_device() { return sizeof(DeviceBox); }
size_t gjx_sizeof_config() { return sizeof(DeviceConfig); }
size_t gjx_sizeof_sensors() { return sizeof(Sensors); }

uint8_t gjx_crc8(const uint8_t* d, size_t n) { return crc8(d, n); }
uint16_t gjx_crc16(const uint8_t* d, size_t n) { return crc16(d, n); }

size_t gjx_encode_frame(uint8_t mid, uint16_t seq, const uint8_t* p, size_t n, uint8_t* out) {
  return encode_frame(mid, seq, p, n, out);
}

void gjx_decoder_init(void* d, uint8_t version, uint32_t timeout_us) {
  static_cast<FrameDecoder*>(d)->init(version, timeout_us);
}
size_t gjx_decoder_feed(void* d, const uint8_t* data, size_t n, uint32_t now_us, uint8_t* out,
                        size_t cap) {
  Out o{out, cap, 0};
  static_cast<FrameDecoder*>(d)->feed(data, n, now_us, frame_record, &o);
  return o.len;
}
size_t gjx_decoder_expire(void* d, uint32_t now_us, uint8_t* out, size_t cap) {
  Out o{out, cap, 0};
  static_cast<FrameDecoder*>(d)->expire(now_us, frame_record, &o);
  return o.len;
}
void gjx_decoder_stats(const void* d, int64_t* s) {
  const DecoderStats& st = static_cast<const FrameDecoder*>(d)->stats();
  const int64_t v[8] = {st.frames, st.crc_errors, st.header_errors, st.bad_headers, st.resyncs,
                        st.garbage_bytes, st.timeouts, st.foreign_version};
  memcpy(s, v, sizeof v);
}

// One frame (its bytes): decoded, described, re-encoded. Returns the re-encoded length (0: not
// one whole valid frame, or a payload that does not decode).
size_t gjx_frame_roundtrip(const uint8_t* frame, size_t n, uint8_t* out, char* desc,
                           size_t desc_cap) {
  FrameDecoder dec;
  dec.init();
  Frame got{};
  bool one = false;
  struct Ctx { Frame* f; bool* one; } c{&got, &one};
  dec.feed(frame, n, 0, [](const Frame& f, void* x) {
    Ctx& k = *static_cast<Ctx*>(x); *k.f = f; *k.one = true; }, &c);
  if (!one || dec.stats().frames != 1 || dec.buffered()) return 0;
  return describe_and_reencode(got, desc, desc_cap, out);
}

// Controllers over a sequence. state is carried (in/out); with state_in (T x S) each step
// starts from that row instead. out rows: v, saturated, the state after the step.
void gjx_pi_run(const float* gains, float dt, float gear_ratio, float back_emf, float* state,
                size_t T, const float* in3, const float* state_in, float* out6) {
  PiGains g; memcpy(&g, gains, sizeof g);
  PiState s; memcpy(&s, state, sizeof s);
  const float alpha = pi_alpha(g.vel_filter_hz, dt);
  for (size_t k = 0; k < T; ++k) {
    if (state_in) memcpy(&s, state_in + 4 * k, sizeof s);
    bool sat = false;
    const float* x = in3 + 3 * k;
    const float v = pi_step(g, s, alpha, x[0], x[1], x[2], dt, gear_ratio, back_emf, &sat);
    float* o = out6 + 6 * k;
    o[0] = v; o[1] = sat ? 1.0f : 0.0f;
    memcpy(o + 2, &s, sizeof s);
  }
  memcpy(state, &s, sizeof s);
}

void gjx_stab_run(const float* gains, float dt, const float* motor, float* state, size_t T,
                  const float* in6, const float* state_in, float* out9) {
  StabGains g; memcpy(&g, gains, sizeof g);
  StabState s; memcpy(&s, state, sizeof s);
  const Motor m{motor[0], motor[1], motor[2], motor[3]};
  const float beta = stab_beta(g.dob_hz, dt);
  for (size_t k = 0; k < T; ++k) {
    if (state_in) memcpy(&s, state_in + 7 * k, sizeof s);
    bool sat = false;
    const float* x = in6 + 6 * k;
    const float v = stab_step(g, s, beta, x[0], x[1], x[2], x[3], x[4], x[5], dt, m, &sat);
    float* o = out9 + 9 * k;
    o[0] = v; o[1] = sat ? 1.0f : 0.0f;
    memcpy(o + 2, &s, sizeof s);
  }
  memcpy(state, &s, sizeof s);
}

void gjx_extrapolate(float q, float qd, float age_s, float horizon_s, float* q_ref, float* ff) {
  extrapolate(q, qd, age_s, horizon_s, q_ref, ff);
}

size_t gjx_device_boot(void* box, const void* cfg, uint32_t boot_id, const void* sensors,
                       uint8_t* out, size_t cap) {
  DeviceBox& b = *static_cast<DeviceBox*>(box);
  memcpy(&b.cfg, cfg, sizeof b.cfg);
  b.out = Out{out, cap, 0};
  b.dev.boot(b.cfg, boot_id, *static_cast<const Sensors*>(sensors), emit_record, &b.out);
  return b.out.len;
}
size_t gjx_device_receive(void* box, const uint8_t* data, size_t n, uint8_t* out, size_t cap) {
  DeviceBox& b = *static_cast<DeviceBox*>(box);
  b.out = Out{out, cap, 0};
  b.dev.receive(data, n);
  return b.out.len;
}
size_t gjx_device_control(void* box, const void* sensors, float* v, uint8_t* out, size_t cap) {
  DeviceBox& b = *static_cast<DeviceBox*>(box);
  b.out = Out{out, cap, 0};
  b.dev.control(*static_cast<const Sensors*>(sensors), v);
  return b.out.len;
}
size_t gjx_device_finish(void* box, const void* sensors, uint8_t* out, size_t cap) {
  DeviceBox& b = *static_cast<DeviceBox*>(box);
  b.out = Out{out, cap, 0};
  b.dev.finish(*static_cast<const Sensors*>(sensors));
  return b.out.len;
}
void gjx_device_reference(const void* box, float* out) {
  const DeviceBox& b = *static_cast<const DeviceBox*>(box);
  for (unsigned j = 0; j < b.cfg.n; ++j) out[j] = b.dev.reference(j);
}
void gjx_device_set_test_hook(void* box, TestHook hook, void* ctx) {
  static_cast<DeviceBox*>(box)->dev.set_test_hook(hook, ctx);
}
// SET_TARGET with the solver in hybrid (a box of gjx_hybrid_open; null: not offered)
void gjx_device_set_solver(void* box, void* hybrid) {
  DeviceBox& b = *static_cast<DeviceBox*>(box);
  b.ik = IkSolver{hybrid_solve, hybrid_reset, hybrid};
  b.dev.set_solver(hybrid ? &b.ik : nullptr);
}
void gjx_device_ik_stats(const void* box, int64_t* s) {
  const Device& d = static_cast<const DeviceBox*>(box)->dev;
  s[0] = d.solves();
  s[1] = d.not_solved();
}
void gjx_device_skip(void* box, uint32_t k) { static_cast<DeviceBox*>(box)->dev.skip(k); }
void gjx_device_decoder_stats(const void* box, int64_t* s) {
  gjx_decoder_stats(&static_cast<const DeviceBox*>(box)->dev.decoder(), s);
}
void gjx_device_status(const void* box, int64_t* s) {
  const Device& d = static_cast<const DeviceBox*>(box)->dev;
  const int64_t v[6] = {static_cast<int64_t>(d.state()), d.fault_code(), d.flags(), d.t_us(),
                        d.boot_id(), d.limit_clamps()};
  memcpy(s, v, sizeof v);
}

}  // extern "C"
