// Protocol v2 frame codec of the gimbal link (device side).
//
// Written from gimbal_jax/hil/protocol.py (its LAYOUTS table is the byte layout's single
// source; docs/serial-link.md the principles). Portable C++17: no heap, no exceptions,
// no OS or Arduino headers.
//
// Frame (multi-byte fields little-endian):
//   0  2  start marker A5 5A       5  2  sequence number (u16, per sender)
//   2  1  protocol version (2)     7  1  CRC-8 (poly 0x07, init 0) of bytes 2..6
//   3  1  payload length L <= 128  8  L  payload
//   4  1  message id               8+L 2 CRC-16/CCITT-FALSE of bytes 2..8+L-1
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "gjx_joints.hpp"  // kMaxJoints

namespace gjx {

constexpr uint8_t kStart0 = 0xA5, kStart1 = 0x5A;
constexpr uint8_t kProtocolVersion = 2;
constexpr size_t kMaxPayload = 128, kHeaderSize = 8, kMaxFrame = kHeaderSize + kMaxPayload + 2;

// message ids
enum : uint8_t {
  SET_POINT = 1, SET_GAINS = 2, ENABLE = 3, DISABLE = 4, HEARTBEAT = 5, HELLO = 6,
  CLEAR_FAULT = 7, TEST_MODE = 8,  // TEST_MODE: optional (Device::set_test_hook)
  SET_TARGET = 9,                  // optional: on-board IK (Device::set_solver)
  TELEMETRY = 0x81, ACK = 0x82, NACK = 0x83, FAULT = 0x84, INFO = 0x85,
};
// telemetry flags
enum : uint16_t {
  FLAG_ENABLED = 1, FLAG_HOLD = 2, FLAG_AT_LIMIT = 4, FLAG_SATURATED = 8, FLAG_GYRO = 16,
  FLAG_FAULT = 32, FLAG_OVERRUN = 64,
};
// fault codes
enum : uint8_t { FAULT_WATCHDOG = 1, FAULT_ENCODER = 2, FAULT_HOST_SILENT = 4 };
// NACK reasons
enum : uint8_t {
  NACK_BAD_PAYLOAD = 1, NACK_NOT_FINITE = 2, NACK_UNKNOWN = 3, NACK_FAULTED = 4,
  NACK_STALE = 5, NACK_NOT_ENABLED = 6, NACK_UNSUPPORTED = 7, NACK_STATE = 8,
  NACK_NOT_SOLVED = 9,
};
// SET_TARGET kinds: a point (m, base frame) or a direction (any non-zero length)
enum : uint8_t { TARGET_POINT = 0, TARGET_DIRECTION = 1 };
constexpr float kDirectionM = 1e6f;  // protocol.DIRECTION_M: m along a TARGET_DIRECTION
// controllers of SET_GAINS
enum : uint8_t { CONTROLLER_CASCADED_PI = 0, CONTROLLER_STABILISED = 1 };
constexpr unsigned kPiGainCount = 9;     // protocol.GAIN_SETS[CONTROLLER_CASCADED_PI]
constexpr unsigned kStabGainCount = 17;  // protocol.GAIN_SETS[CONTROLLER_STABILISED]
// host message ids this device supports (INFO "supported": bit k = id k; not the optional
// TEST_MODE and SET_TARGET, advertised when the device has their hook)
constexpr uint32_t kSupportedHostIds = (1u << SET_POINT) | (1u << SET_GAINS) | (1u << ENABLE) |
                                       (1u << DISABLE) | (1u << HEARTBEAT) | (1u << HELLO) |
                                       (1u << CLEAR_FAULT);

uint8_t crc8(const uint8_t* data, size_t len);
uint16_t crc16(const uint8_t* data, size_t len, uint16_t init = 0xFFFF);

// One frame's bytes into out (>= kHeaderSize + len + 2 bytes); returns its size, or 0 when
// len > kMaxPayload.
size_t encode_frame(uint8_t msg_id, uint16_t seq, const uint8_t* payload, size_t len,
                    uint8_t* out, uint8_t version = kProtocolVersion);

struct Frame {
  uint8_t msg_id;
  uint16_t seq;
  uint8_t len;
  uint8_t payload[kMaxPayload];
};

// ---------------------------------------------------------------- payloads (LAYOUTS)
// Array capacities: the most values of each array a payload of kMaxPayload bytes holds.
struct SetPoint {      // "<IB", f4[n] q, f4[n] qd
  uint32_t t_us; uint8_t n; float q[15]; float qd[15];
};
struct SetGains {      // "<BBBBB", f4[count*n] values (gain-major)
  uint8_t controller, first, count, n, last; float values[30];
};
struct Hello { uint8_t version; };
struct TestMode { uint8_t mode; uint16_t duration_ms, argument; };  // "<BHH"
struct SetTarget {     // "<IBffffff": t_us, kind, target x y z (m or direction), rate (m/s, 1/s)
  uint32_t t_us; uint8_t kind; float x, y, z, vx, vy, vz;
};
struct Telemetry {     // "<IIHBBHH", i4[n] counts, f4[n] gyro, voltage, current
  uint32_t boot_id, t_us; uint16_t flags; uint8_t fault, n; uint16_t sp_seq, cmd_seq;
  int32_t counts[7]; float gyro[7], voltage[7], current[7];
};
struct Ack { uint8_t msg_id; uint16_t seq; };
struct Nack { uint8_t msg_id; uint16_t seq; uint8_t reason; };
struct Fault { uint8_t code; uint16_t flags; uint32_t t_us; };
struct Info {          // "<BBIIHHHIBf8s", f4[n] counts_per_rev, reduction, limit_lo, limit_hi
  uint8_t version, n; uint32_t boot_id, t_us; uint16_t control_rate_hz, watchdog_hold_ms,
  watchdog_disable_ms; uint32_t supported; uint8_t controllers; float clock_scale;
  char firmware_id[8]; float counts_per_rev[kMaxJoints], reduction[kMaxJoints],
  limit_lo[kMaxJoints], limit_hi[kMaxJoints];
};

// decode_payload's outcome: the layout of the id matched, it did not (a ProtocolError in
// protocol.py: NACK_BAD_PAYLOAD), or the id has no layout (NACK_UNKNOWN).
enum class Decode : uint8_t { Ok, BadPayload, UnknownId };

// Whether a payload matches its id's layout (fixed part, then the arrays its n gives).
Decode check_payload(uint8_t msg_id, const uint8_t* p, size_t len);
Decode decode(const Frame& f, SetPoint& out);
Decode decode(const Frame& f, SetGains& out);
Decode decode(const Frame& f, Hello& out);
Decode decode(const Frame& f, TestMode& out);
Decode decode(const Frame& f, SetTarget& out);
Decode decode(const Frame& f, Telemetry& out);
Decode decode(const Frame& f, Ack& out);
Decode decode(const Frame& f, Nack& out);
Decode decode(const Frame& f, Fault& out);
Decode decode(const Frame& f, Info& out);
// Payload bytes of a message into p (>= kMaxPayload bytes); returns the length, 0 if an
// array count exceeds the payload.
size_t encode_payload(const SetPoint& m, uint8_t* p);
size_t encode_payload(const SetGains& m, uint8_t* p);
size_t encode_payload(const Hello& m, uint8_t* p);
size_t encode_payload(const TestMode& m, uint8_t* p);
size_t encode_payload(const SetTarget& m, uint8_t* p);
size_t encode_payload(const Telemetry& m, uint8_t* p);
size_t encode_payload(const Ack& m, uint8_t* p);
size_t encode_payload(const Nack& m, uint8_t* p);
size_t encode_payload(const Fault& m, uint8_t* p);
size_t encode_payload(const Info& m, uint8_t* p);

// ---------------------------------------------------------------- receiver
// Counters of protocol.FrameDecoder.stats(), plus foreign_version (-1: none seen).
struct DecoderStats {
  uint32_t frames, crc_errors, header_errors, bad_headers, resyncs, garbage_bytes, timeouts;
  int32_t foreign_version;
};

using FrameSink = void (*)(const Frame& frame, void* ctx);

// Incremental receiver, byte for byte the algorithm of protocol.FrameDecoder: garbage, a bad
// header check, a foreign version or length, a bad CRC-16 or a truncated frame drop one byte
// and resynchronise on the next start marker, each counted; a partial frame is dropped after
// timeout_us of silence (expire). feed() of a chunk counts as protocol.py's feed() of the same
// chunk (a run of garbage across its internal refills is one resync).
class FrameDecoder {
 public:
  void init(uint8_t version = kProtocolVersion, uint32_t timeout_us = 5000);
  void feed(const uint8_t* data, size_t len, uint32_t now_us, FrameSink sink, void* ctx);
  void expire(uint32_t now_us, FrameSink sink, void* ctx);
  const DecoderStats& stats() const { return stats_; }
  size_t buffered() const { return len_; }

 private:
  void scan(bool final, FrameSink sink, void* ctx);
  void skip(size_t k) { head_ += k; len_ -= k; stats_.garbage_bytes += static_cast<uint32_t>(k); }
  uint8_t at(size_t i) const { return buf_[head_ + i]; }

  static constexpr size_t kCap = 2 * kMaxFrame;
  uint8_t buf_[kCap];
  size_t head_, len_;
  uint8_t version_;
  uint32_t timeout_us_, last_byte_us_;
  bool have_last_byte_, merge_resync_;
  DecoderStats stats_;
  Frame frame_;
};

}  // namespace gjx
