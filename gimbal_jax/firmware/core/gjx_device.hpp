// The device state machine of the hardware-link specification (gimbal_jax/hil/device.py's
// table): OFF / ENABLED / HOLD / FAULTED, the watchdog's hold -> disable escalation, latched
// faults cleared only by CLEAR_FAULT, the setpoint cleared at boot / ENABLE / DISABLE, stale
// setpoints refused, limits, extrapolation, SET_GAINS in parts applied atomically.
//
// The board layer owns the hardware; per control period it calls
//   control(sensors)  -> voltages to apply (parser timeout, watchdog, controller)
//   finish(sensors)   -> clock + 1 period, the telemetry frame (sensors read after applying)
// and receive(bytes) whenever bytes arrive. Outgoing frames go to an Emit callback, numbered
// by the device (one sequence per sender); telemetry is marked so a full link may drop it.
//
// On-board IK (optional; docs/protocol.md "On-board IK"): with a solver hook (set_solver) the
// device advertises SET_TARGET and solves each target itself (solve_target). The core calls
// the solver only through the hook, so a build without the exported solver (no
// gjx_solver_config.hpp, none of firmware/solver/) builds the same core and NACKs SET_TARGET
// unknown; the board layer registers gjx_solver::solve when built with GJX_ONBOARD_IK.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "gjx_control.hpp"
#include "gjx_protocol.hpp"

namespace gjx {

// Everything a build fixes (the generated gjx_config.hpp fills one from a gimbal config).
struct DeviceConfig {
  uint8_t n;                      // joints
  uint8_t controller;             // CONTROLLER_CASCADED_PI or CONTROLLER_STABILISED
  uint8_t has_gyro;               // FLAG_GYRO in telemetry
  uint8_t stall_check;            // FAULT_ENCODER detection on (off for an ideal plant)
  uint32_t period_us;             // control period
  uint32_t watchdog_hold_us;      // timing.WATCHDOG_HOLD_S
  uint32_t watchdog_disable_us;   // timing.WATCHDOG_DISABLE_S
  uint32_t extrapolate_us;        // timing.EXTRAPOLATE_S
  uint32_t inter_byte_timeout_us; // timing.INTER_BYTE_TIMEOUT_S
  uint32_t encoder_stall_us;      // timing.ENCODER_STALL_S
  float clock_scale;              // INFO: device s per real s (1 on hardware)
  char firmware_id[8];            // INFO (ASCII, NUL padded)
  float counts_per_rev[kMaxJoints];  // encoder counts per revolution of its shaft
  float reduction[kMaxJoints];       // encoder shaft : load (1: load side)
  float limit_lo[kMaxJoints], limit_hi[kMaxJoints];  // rad
  float gear_ratio[kMaxJoints], resistance[kMaxJoints], torque_constant[kMaxJoints],
      back_emf[kMaxJoints];                           // motor + gearhead, SI
  PiGains pi[kMaxJoints];         // default gains (boot), cascaded PI
  StabGains stab[kMaxJoints];     // default gains (boot), stabilised
};

// One reading of the sensors.
struct Sensors {
  int32_t counts[kMaxJoints];  // encoder counts
  float rate[kMaxJoints];      // joint rate rad/s (the payload gyro's joint rate)
  float current[kMaxJoints];   // motor current A
  float tau_grav[kMaxJoints];  // holding torque N m for the stabilised feed-forward (0: none)
};

enum class State : uint8_t { Off = 0, Enabled = 1, Hold = 2, Faulted = 3 };

using Emit = void (*)(const uint8_t* frame, size_t len, bool telemetry, void* ctx);
// TEST_MODE (optional, docs/protocol.md "Test mode"): plays a mode on purpose for the
// conformance suite; returns whether it can. Without a hook the device does not offer it.
using TestHook = bool (*)(uint8_t mode, uint16_t duration_ms, uint16_t argument, void* ctx);

// The on-board solver (SET_TARGET): solve writes q (n rad, finite and inside the joint limits)
// for a target point (3, m, base frame) from q_prev (n rad) and returns its status
// (gimbal_jax.status: gjx::SolveStatus of gjx_hybrid.hpp); reset (may be null) re-seeds its
// generator (RuntimeSolver.reset). The exported solver: gjx_solver::solve and reset.
struct IkSolver {
  uint32_t (*solve)(const float target[3], const float* q_prev, float* q, void* ctx);
  void (*reset)(void* ctx);
  void* ctx;
};
constexpr float kFfStepS = 0.002f;  // timing.FF_STEP_S: the rate feed-forward's step, s

class Device {
 public:
  // Power-up / reset: a new boot id, the clock at 0, motors off, setpoint and staged gains
  // cleared, the default gains; s is the first reading of the sensors.
  void boot(const DeviceConfig& cfg, uint32_t boot_id, const Sensors& s, Emit emit, void* ctx);
  // Bytes from the host at the current device time.
  void receive(const uint8_t* data, size_t len);
  // First half of a period: voltages v[n] to apply now.
  void control(const Sensors& s, float* v);
  // Second half: the clock advances one period, TELEMETRY of s (read after applying v).
  void finish(const Sensors& s);
  // k periods missed: the clock advances, FLAG_OVERRUN in the next telemetry.
  void skip(uint32_t k);
  // Offer TEST_MODE (kept across boot()): accepted with the motors off only.
  void set_test_hook(TestHook hook, void* ctx) { test_hook_ = hook; test_ctx_ = ctx; }
  // Offer SET_TARGET with this solver (kept across boot(); null: not offered). The device
  // keeps the pointer: s must outlive it.
  void set_solver(const IkSolver* s) { ik_ = s; }
  // The on-board IK of one target (hil/device.py Firmware.solve_target): q (n rad) the solve
  // of p (3, m, base frame) from q_prev (n rad); qd (n rad/s) the difference to the solve of
  // p + pd kFfStepS (pd m/s) from q, over kFfStepS, limited to +-omega_max; float32
  // throughout. Returns the first solve's status. Needs a solver (set_solver).
  uint32_t solve_target(const float p[3], const float pd[3], const float* q_prev, float* q,
                        float* qd);
  uint32_t solves() const { return solves_; }          // solver calls (two per SET_TARGET)
  uint32_t not_solved() const { return not_solved_; }  // SET_TARGETs NACKed not solved

  State state() const { return state_; }
  uint8_t fault_code() const { return fault_code_; }
  uint16_t flags() const { return flags_; }
  uint32_t t_us() const { return static_cast<uint32_t>(t_us64()); }
  uint32_t boot_id() const { return boot_id_; }
  const FrameDecoder& decoder() const { return decoder_; }
  uint32_t limit_clamps() const { return limit_clamps_; }
  // The clamped reference of the last control() (rad; the held position in HOLD), 0 while off.
  float reference(unsigned j) const { return ref_[j]; }

 private:
  static void on_frame(const Frame& f, void* self) { static_cast<Device*>(self)->handle(f); }
  void handle(const Frame& f);
  void set_gains(const Frame& f, const SetGains& m);
  void set_target(const Frame& f);
  // |t_us - now| <= extrapolate_us (the u32 stamp's wrap nearest now): its device time
  bool fresh(uint32_t t_us, int64_t now, int64_t* at) const;
  void apply_gains();
  void reset_controller(const Sensors& s);
  void fault(uint8_t code);
  void send(uint8_t msg_id, const uint8_t* payload, size_t len, bool telemetry);
  void ack(uint8_t mid, uint16_t seq);
  void nack(uint8_t mid, uint16_t seq, uint8_t reason);
  void send_info();
  float angle(unsigned j, int32_t counts) const;
  int64_t t_us64() const { return static_cast<int64_t>(step_count_) * cfg_->period_us; }
  bool enabled() const { return state_ == State::Enabled || state_ == State::Hold; }

  const DeviceConfig* cfg_;
  Emit emit_;
  void* ctx_;
  FrameDecoder decoder_;
  uint32_t boot_id_;
  uint64_t step_count_;
  float dt_;
  State state_;
  uint8_t fault_code_;
  uint16_t flags_, tx_seq_, sp_seq_, cmd_seq_;
  bool overrun_, have_sp_, have_last_counts_, stalling_;
  int64_t last_heartbeat_us_, sp_t_us_, stall_since_us_;
  float sp_q_[kMaxJoints], sp_qd_[kMaxJoints], hold_q_[kMaxJoints], v_[kMaxJoints],
      ref_[kMaxJoints];
  float rad_per_count_[kMaxJoints];
  int32_t last_counts_[kMaxJoints];
  Sensors latest_;
  PiGains pi_[kMaxJoints];
  StabGains stab_[kMaxJoints];
  float alpha_[kMaxJoints], beta_[kMaxJoints];
  PiState pis_[kMaxJoints];
  StabState sts_[kMaxJoints];
  float staged_[kStabGainCount][kMaxJoints];
  uint32_t staged_mask_;
  uint32_t limit_clamps_;
  TestHook test_hook_ = nullptr;
  void* test_ctx_ = nullptr;
  const IkSolver* ik_ = nullptr;
  uint32_t solves_ = 0, not_solved_ = 0;
};

}  // namespace gjx
