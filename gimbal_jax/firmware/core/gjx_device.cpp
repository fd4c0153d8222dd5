// The device state machine: see gjx_device.hpp and gimbal_jax/hil/device.py (the table).
#include "gjx_device.hpp"

#include <math.h>
#include <string.h>

#include "gjx_hybrid.hpp"  // SolveStatus (header only: the solver is called through IkSolver)

namespace gjx {
namespace {

static_assert(sizeof(PiGains) == kPiGainCount * sizeof(float), "PiGains: GAIN_SETS order");
static_assert(sizeof(StabGains) == kStabGainCount * sizeof(float), "StabGains: GAIN_SETS order");
constexpr uint32_t kFullPiMask = (1u << kPiGainCount) - 1;
constexpr uint32_t kFullStabMask = (1u << kStabGainCount) - 1;

inline bool finite(float x) { return x - x == 0.0f; }  // false for inf and nan

}  // namespace

void Device::boot(const DeviceConfig& cfg, uint32_t boot_id, const Sensors& s, Emit emit,
                  void* ctx) {
  cfg_ = &cfg;
  emit_ = emit;
  ctx_ = ctx;
  boot_id_ = boot_id ? boot_id : 1;
  step_count_ = 0;
  dt_ = static_cast<float>(cfg.period_us * 1e-6);
  state_ = State::Off;
  fault_code_ = 0;
  flags_ = tx_seq_ = sp_seq_ = cmd_seq_ = 0;
  overrun_ = have_sp_ = have_last_counts_ = stalling_ = false;
  last_heartbeat_us_ = sp_t_us_ = stall_since_us_ = 0;
  limit_clamps_ = 0;
  solves_ = not_solved_ = 0;
  staged_mask_ = 0;
  for (unsigned j = 0; j < kMaxJoints; ++j) {
    pi_[j] = cfg.pi[j];
    stab_[j] = cfg.stab[j];
    sp_q_[j] = sp_qd_[j] = hold_q_[j] = v_[j] = ref_[j] = 0.0f;
    last_counts_[j] = 0;
    rad_per_count_[j] = j < cfg.n ? static_cast<float>(
        2.0 * 3.14159265358979323846 / cfg.counts_per_rev[j] / cfg.reduction[j]) : 0.0f;
  }
  apply_gains();
  decoder_.init(kProtocolVersion, cfg.inter_byte_timeout_us);
  latest_ = s;
  reset_controller(s);
}

// (c + 1/2) 2 pi / CPR / N: the mid-count rule of components/sensors.py (S2)
float Device::angle(unsigned j, int32_t counts) const {
  return (static_cast<float>(counts) + 0.5f) * rad_per_count_[j];
}

void Device::apply_gains() {
  for (unsigned j = 0; j < cfg_->n; ++j) {
    alpha_[j] = pi_alpha(pi_[j].vel_filter_hz, dt_);
    beta_[j] = stab_beta(stab_[j].dob_hz, dt_);
  }
}

void Device::reset_controller(const Sensors& s) {
  for (unsigned j = 0; j < cfg_->n; ++j) {
    const float q = angle(j, s.counts[j]);
    pi_init(pis_[j], q);
    stab_init(sts_[j], s.rate[j], q, 0.0f);
  }
}

void Device::send(uint8_t msg_id, const uint8_t* payload, size_t len, bool telemetry) {
  uint8_t buf[kMaxFrame];
  const size_t k = encode_frame(msg_id, tx_seq_, payload, len, buf);
  tx_seq_ = static_cast<uint16_t>(tx_seq_ + 1);
  if (emit_ && k) emit_(buf, k, telemetry, ctx_);
}

void Device::ack(uint8_t mid, uint16_t seq) {
  uint8_t p[kMaxPayload];
  send(ACK, p, encode_payload(Ack{mid, seq}, p), false);
}

void Device::nack(uint8_t mid, uint16_t seq, uint8_t reason) {
  uint8_t p[kMaxPayload];
  send(NACK, p, encode_payload(Nack{mid, seq, reason}, p), false);
}

void Device::fault(uint8_t code) {
  state_ = State::Faulted;
  fault_code_ = code;
  have_sp_ = false;
  uint8_t p[kMaxPayload];
  send(FAULT, p, encode_payload(Fault{code, 0, t_us()}, p), false);
}

void Device::send_info() {
  Info m;
  memset(&m, 0, sizeof m);
  m.version = kProtocolVersion;
  m.n = cfg_->n;
  m.boot_id = boot_id_;
  m.t_us = t_us();
  m.control_rate_hz = static_cast<uint16_t>((1000000u + cfg_->period_us / 2) / cfg_->period_us);
  m.watchdog_hold_ms = static_cast<uint16_t>((cfg_->watchdog_hold_us + 500) / 1000);
  m.watchdog_disable_ms = static_cast<uint16_t>((cfg_->watchdog_disable_us + 500) / 1000);
  m.supported = kSupportedHostIds | (test_hook_ ? (1u << TEST_MODE) : 0u) |
                (ik_ ? (1u << SET_TARGET) : 0u);
  m.controllers = static_cast<uint8_t>(1u << cfg_->controller);
  m.clock_scale = cfg_->clock_scale;
  memcpy(m.firmware_id, cfg_->firmware_id, 8);
  for (unsigned j = 0; j < cfg_->n; ++j) {
    m.counts_per_rev[j] = cfg_->counts_per_rev[j];
    m.reduction[j] = cfg_->reduction[j];
    m.limit_lo[j] = cfg_->limit_lo[j];
    m.limit_hi[j] = cfg_->limit_hi[j];
  }
  uint8_t p[kMaxPayload];
  send(INFO, p, encode_payload(m, p), false);
}

void Device::receive(const uint8_t* data, size_t len) {
  decoder_.expire(t_us(), &Device::on_frame, this);
  decoder_.feed(data, len, t_us(), &Device::on_frame, this);
}

void Device::handle(const Frame& f) {
  const uint8_t mid = f.msg_id;
  const uint16_t seq = f.seq;
  if (mid == SET_TARGET && !ik_) return nack(mid, seq, NACK_UNKNOWN);  // any payload
  const Decode d = check_payload(mid, f.payload, f.len);
  if (d != Decode::Ok) {
    nack(mid, seq, d == Decode::UnknownId ? NACK_UNKNOWN : NACK_BAD_PAYLOAD);
    return;
  }
  const int64_t now = t_us64();
  switch (mid) {
    case HEARTBEAT:
      last_heartbeat_us_ = now;
      return;
    case HELLO:
      send_info();
      return;
    case SET_POINT: {
      SetPoint m;
      decode(f, m);
      if (m.n != cfg_->n) return nack(mid, seq, NACK_BAD_PAYLOAD);
      for (unsigned j = 0; j < m.n; ++j)
        if (!finite(m.q[j]) || !finite(m.qd[j])) return nack(mid, seq, NACK_NOT_FINITE);
      if (state_ != State::Enabled) return nack(mid, seq, NACK_NOT_ENABLED);
      if (!fresh(m.t_us, now, &sp_t_us_)) return nack(mid, seq, NACK_STALE);
      for (unsigned j = 0; j < m.n; ++j) { sp_q_[j] = m.q[j]; sp_qd_[j] = m.qd[j]; }
      have_sp_ = true;
      sp_seq_ = seq;
      return;
    }
    case ENABLE:
      if (state_ == State::Faulted) return nack(mid, seq, NACK_FAULTED);
      last_heartbeat_us_ = now;
      if (state_ != State::Enabled) {  // OFF or HOLD: start from where the joints are
        reset_controller(latest_);
        for (unsigned j = 0; j < cfg_->n; ++j) hold_q_[j] = angle(j, latest_.counts[j]);
        have_sp_ = false;
        state_ = State::Enabled;
        if (ik_ && ik_->reset) ik_->reset(ik_->ctx);  // each enabled run draws the same numbers
      }
      cmd_seq_ = seq;
      return ack(mid, seq);
    case DISABLE:
      if (state_ != State::Faulted) state_ = State::Off;
      have_sp_ = false;
      cmd_seq_ = seq;
      return ack(mid, seq);
    case CLEAR_FAULT:
      if (state_ == State::Faulted) state_ = State::Off;
      fault_code_ = 0;
      stalling_ = false;
      cmd_seq_ = seq;
      return ack(mid, seq);
    case SET_GAINS: {
      SetGains m;
      decode(f, m);
      return set_gains(f, m);
    }
    case SET_TARGET:
      return set_target(f);
    case TEST_MODE: {
      if (!test_hook_) return nack(mid, seq, NACK_UNKNOWN);
      if (state_ != State::Off) return nack(mid, seq, NACK_STATE);
      TestMode m;
      decode(f, m);
      if (!test_hook_(m.mode, m.duration_ms, m.argument, test_ctx_))
        return nack(mid, seq, NACK_UNSUPPORTED);
      return ack(mid, seq);
    }
    default:
      return nack(mid, seq, NACK_UNKNOWN);
  }
}

bool Device::fresh(uint32_t t_us, int64_t now, int64_t* at) const {
  // the u32 stamp's wrap nearest now (device.py _unwrap_t)
  const int32_t delta = static_cast<int32_t>(t_us - static_cast<uint32_t>(now));
  const int64_t ad = delta < 0 ? -static_cast<int64_t>(delta) : delta;
  if (ad > static_cast<int64_t>(cfg_->extrapolate_us)) return false;
  *at = now + delta;
  return true;
}

// SET_TARGET (docs/protocol.md "On-board IK"; hil/device.py Firmware._set_target): checked as
// SET_POINT is (kind and zero length: bad payload, then finite, enabled, stale), solved, then
// applied as the SET_POINT of its solution would be.
void Device::set_target(const Frame& f) {
  const uint8_t mid = f.msg_id;
  const uint16_t seq = f.seq;
  SetTarget m;
  decode(f, m);
  if (m.kind != TARGET_POINT && m.kind != TARGET_DIRECTION)
    return nack(mid, seq, NACK_BAD_PAYLOAD);
  float p[3] = {m.x, m.y, m.z}, pd[3] = {m.vx, m.vy, m.vz};
  for (unsigned k = 0; k < 3; ++k)
    if (!finite(p[k]) || !finite(pd[k])) return nack(mid, seq, NACK_NOT_FINITE);
  const float norm2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
  if (!(norm2 > 0.0f) || !finite(norm2)) return nack(mid, seq, NACK_BAD_PAYLOAD);
  if (state_ != State::Enabled) return nack(mid, seq, NACK_NOT_ENABLED);
  const int64_t now = t_us64();
  int64_t at;
  if (!fresh(m.t_us, now, &at)) return nack(mid, seq, NACK_STALE);
  if (m.kind == TARGET_DIRECTION) {
    const float k = kDirectionM / sqrtf(norm2);
    for (unsigned i = 0; i < 3; ++i) { p[i] *= k; pd[i] *= k; }
  }
  float q[kMaxJoints], qd[kMaxJoints];
  const uint32_t status = solve_target(p, pd, have_sp_ ? sp_q_ : hold_q_, q, qd);
  if (status != STATUS_OK && status != STATUS_CLAMPED && status != STATUS_SINGULAR) {
    not_solved_++;
    return nack(mid, seq, NACK_NOT_SOLVED);
  }
  sp_t_us_ = at;
  for (unsigned j = 0; j < cfg_->n; ++j) { sp_q_[j] = q[j]; sp_qd_[j] = qd[j]; }
  have_sp_ = true;
  sp_seq_ = seq;
}

uint32_t Device::solve_target(const float p[3], const float pd[3], const float* q_prev,
                              float* q, float* qd) {
  const float step = kFfStepS;
  const float p2[3] = {p[0] + pd[0] * step, p[1] + pd[1] * step, p[2] + pd[2] * step};
  const uint32_t status = ik_->solve(p, q_prev, q, ik_->ctx);
  float q2[kMaxJoints];
  ik_->solve(p2, q, q2, ik_->ctx);
  solves_ += 2;
  for (unsigned j = 0; j < cfg_->n; ++j) {
    const float w = cfg_->controller == CONTROLLER_STABILISED ? stab_[j].omega_max
                                                              : pi_[j].omega_max;
    const float r = (q2[j] - q[j]) / step;
    qd[j] = r < -w ? -w : (r > w ? w : r);
  }
  return status;
}

void Device::set_gains(const Frame& f, const SetGains& m) {
  const uint8_t mid = f.msg_id;
  const uint16_t seq = f.seq;
  if (m.controller != cfg_->controller) return nack(mid, seq, NACK_UNSUPPORTED);
  const unsigned count_all = m.controller == CONTROLLER_STABILISED ? kStabGainCount
                                                                   : kPiGainCount;
  if (m.n != cfg_->n || static_cast<unsigned>(m.first) + m.count > count_all) {
    staged_mask_ = 0;
    return nack(mid, seq, NACK_BAD_PAYLOAD);
  }
  const unsigned nv = static_cast<unsigned>(m.count) * m.n;
  for (unsigned k = 0; k < nv; ++k) {
    if (!finite(m.values[k])) {
      staged_mask_ = 0;
      return nack(mid, seq, NACK_NOT_FINITE);
    }
  }
  for (unsigned k = 0; k < m.count; ++k) {
    for (unsigned j = 0; j < m.n; ++j) staged_[m.first + k][j] = m.values[k * m.n + j];
    staged_mask_ |= 1u << (m.first + k);
  }
  if (m.last) {
    const uint32_t full = m.controller == CONTROLLER_STABILISED ? kFullStabMask : kFullPiMask;
    const bool complete = staged_mask_ == full;
    staged_mask_ = 0;
    if (!complete) return nack(mid, seq, NACK_BAD_PAYLOAD);  // a part was lost: apply nothing
    for (unsigned j = 0; j < cfg_->n; ++j) {
      float g[kStabGainCount];  // one joint's set in GAIN_SETS order = the struct's fields
      for (unsigned k = 0; k < count_all; ++k) g[k] = staged_[k][j];
      if (m.controller == CONTROLLER_STABILISED)
        memcpy(&stab_[j], g, sizeof stab_[j]);
      else
        memcpy(&pi_[j], g, sizeof pi_[j]);
    }
    apply_gains();
    cmd_seq_ = seq;
  }
  ack(mid, seq);
}

void Device::control(const Sensors& s, float* v) {
  decoder_.expire(t_us(), &Device::on_frame, this);
  const int64_t now = t_us64();
  const unsigned n = cfg_->n;
  float q_meas[kMaxJoints];
  for (unsigned j = 0; j < n; ++j) q_meas[j] = angle(j, s.counts[j]);
  uint16_t flags = 0;
  // watchdog: hold, then disable (escalation)
  const int64_t silent = now - last_heartbeat_us_;
  if (state_ == State::Enabled && silent > static_cast<int64_t>(cfg_->watchdog_hold_us)) {
    state_ = State::Hold;
    for (unsigned j = 0; j < n; ++j) hold_q_[j] = q_meas[j];
    uint8_t p[kMaxPayload];
    send(FAULT, p, encode_payload(Fault{FAULT_WATCHDOG, FLAG_HOLD, t_us()}, p), false);
  }
  if (state_ == State::Hold && silent > static_cast<int64_t>(cfg_->watchdog_disable_us))
    fault(FAULT_HOST_SILENT);
  for (unsigned j = 0; j < n; ++j) v[j] = 0.0f;
  if (enabled()) {
    const float extrap_s = static_cast<float>(cfg_->extrapolate_us * 1e-6);
    const float age_s = static_cast<float>(static_cast<double>(now - sp_t_us_) * 1e-6);
    bool clamped_any = false;
    bool strong_stuck = false;
    for (unsigned j = 0; j < n; ++j) {
      float q_ref, ff;
      if (state_ == State::Hold || !have_sp_) {
        q_ref = hold_q_[j];
        ff = 0.0f;
      } else {
        extrapolate(sp_q_[j], sp_qd_[j], age_s, extrap_s, &q_ref, &ff);
      }
      // every reference clamped to the joint limits (its feed-forward dropped)
      float clamped = q_ref < cfg_->limit_lo[j] ? cfg_->limit_lo[j]
                                                : (q_ref > cfg_->limit_hi[j] ? cfg_->limit_hi[j]
                                                                             : q_ref);
      if (clamped != q_ref) { clamped_any = true; ff = 0.0f; }
      ref_[j] = clamped;
      bool sat = false;
      float vj;
      if (cfg_->controller == CONTROLLER_STABILISED) {
        const Motor m{cfg_->gear_ratio[j], cfg_->resistance[j], cfg_->torque_constant[j],
                      cfg_->back_emf[j]};
        vj = stab_step(stab_[j], sts_[j], beta_[j], q_meas[j], s.rate[j], clamped, ff, 0.0f,
                       s.tau_grav[j], dt_, m, &sat);
      } else {
        vj = pi_step(pi_[j], pis_[j], alpha_[j], q_meas[j], clamped, ff, dt_,
                     cfg_->gear_ratio[j], cfg_->back_emf[j], &sat);
      }
      // a voltage that would drive a joint further past a limit is cut
      if ((q_meas[j] >= cfg_->limit_hi[j] && vj > 0.0f) ||
          (q_meas[j] <= cfg_->limit_lo[j] && vj < 0.0f)) {
        flags |= FLAG_AT_LIMIT;
        vj = 0.0f;
      }
      v[j] = vj;
      const float vmax = cfg_->controller == CONTROLLER_STABILISED ? stab_[j].v_max
                                                                   : pi_[j].v_max;
      const float av = vj < 0.0f ? -vj : vj;
      if (cfg_->stall_check && have_last_counts_ && av >= 0.5f * vmax &&
          s.counts[j] == last_counts_[j])
        strong_stuck = true;
    }
    if (clamped_any) { flags |= FLAG_AT_LIMIT; limit_clamps_++; }
    // counts unchanged for encoder_stall_us while the drive is strong: FAULT_ENCODER
    if (strong_stuck) {
      if (!stalling_) { stalling_ = true; stall_since_us_ = now; }
      if (now - stall_since_us_ >= static_cast<int64_t>(cfg_->encoder_stall_us))
        fault(FAULT_ENCODER);
    } else {
      stalling_ = false;
    }
    if (!enabled())
      for (unsigned j = 0; j < n; ++j) v[j] = 0.0f;
  } else {
    reset_controller(s);
    for (unsigned j = 0; j < n; ++j) ref_[j] = 0.0f;
  }
  for (unsigned j = 0; j < n; ++j) { last_counts_[j] = s.counts[j]; v_[j] = v[j]; }
  have_last_counts_ = true;
  flags_ = flags;
}

void Device::finish(const Sensors& s) {
  step_count_++;
  latest_ = s;
  uint16_t flags = flags_;
  if (enabled()) flags |= FLAG_ENABLED;
  if (state_ == State::Hold) flags |= FLAG_HOLD;
  if (fault_code_) flags |= FLAG_FAULT;
  for (unsigned j = 0; j < cfg_->n; ++j) {
    const float vmax = cfg_->controller == CONTROLLER_STABILISED ? stab_[j].v_max : pi_[j].v_max;
    const float av = v_[j] < 0.0f ? -v_[j] : v_[j];
    if (av >= vmax) flags |= FLAG_SATURATED;
  }
  if (overrun_) { flags |= FLAG_OVERRUN; overrun_ = false; }
  if (cfg_->has_gyro) flags |= FLAG_GYRO;
  flags_ = flags;
  Telemetry m;
  m.boot_id = boot_id_;
  m.t_us = t_us();
  m.flags = flags;
  m.fault = fault_code_;
  m.n = cfg_->n;
  m.sp_seq = sp_seq_;
  m.cmd_seq = cmd_seq_;
  for (unsigned j = 0; j < cfg_->n; ++j) {
    m.counts[j] = s.counts[j];
    m.gyro[j] = s.rate[j];
    m.voltage[j] = v_[j];
    m.current[j] = s.current[j];
  }
  uint8_t p[kMaxPayload];
  send(TELEMETRY, p, encode_payload(m, p), true);
}

void Device::skip(uint32_t k) {
  if (k) { step_count_ += k; overrun_ = true; }
}

}  // namespace gjx
