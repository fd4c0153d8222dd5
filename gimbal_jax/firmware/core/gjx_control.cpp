// See gjx_control.hpp; each line names the Python expression it computes.
#include "gjx_control.hpp"

#include <math.h>

namespace gjx {
namespace {

constexpr float kTwoPi = static_cast<float>(2.0 * 3.14159265358979323846);
constexpr float kMinusTwoPi = static_cast<float>(-2.0 * 3.14159265358979323846);

inline float clip(float x, float lo, float hi) {  // xp.clip
  return x < lo ? lo : (x > hi ? hi : x);
}
inline int sign(float x) { return (x > 0.0f) - (x < 0.0f); }  // xp.sign (finite x)

}  // namespace

// ---------------------------------------------------------------- cascaded PI

float pi_alpha(float vel_filter_hz, float dt) {
  return 1.0f - expf(kMinusTwoPi * vel_filter_hz * dt);  // 1 - exp(-2 pi f_v dt)
}

void pi_init(PiState& s, float q0) { s = PiState{q0, 0.0f, 0.0f, 0.0f}; }

float pi_step(const PiGains& g, PiState& s, float alpha, float q_meas, float q_ref,
              float omega_ff, float dt, float gear_ratio, float back_emf, bool* saturated) {
  const float omega_raw = (q_meas - s.q_prev) / dt;                    // (q - q_prev)/dt
  const float omega_hat = s.omega_hat + alpha * (omega_raw - s.omega_hat);  // LPF
  // position loop: w_ref = sat(Kp_p e + Ki_p int_pos + k_ff w_ff)
  const float e = q_ref - q_meas;
  const float w_unsat = g.kp_pos * e + g.ki_pos * s.int_pos + g.k_ff * omega_ff;
  const float w_ref = clip(w_unsat, -g.omega_max, g.omega_max);
  const bool pos_sat = (w_unsat != w_ref) && (sign(e) == sign(w_unsat));
  const float int_pos = pos_sat ? s.int_pos : s.int_pos + e * dt;
  // velocity loop: V = sat(Kp_v ev + Ki_v int_vel + k_emf N k_e w_ref)
  const float ev = w_ref - omega_hat;
  const float v_unsat = g.kp_vel * ev + g.ki_vel * s.int_vel +
                        g.k_emf * gear_ratio * back_emf * w_ref;
  const float v = clip(v_unsat, -g.v_max, g.v_max);
  const bool vel_sat = (v_unsat != v) && (sign(ev) == sign(v_unsat));
  const float int_vel = vel_sat ? s.int_vel : s.int_vel + ev * dt;
  s = PiState{q_meas, omega_hat, int_pos, int_vel};
  if (saturated) *saturated = v_unsat != v;
  return v;
}

// ---------------------------------------------------------------- stabilised

float stab_beta(float dob_hz, float dt) {
  return -expm1f(kMinusTwoPi * dob_hz * dt);  // beta = -expm1(-2 pi f_dob dt)  (C5)
}

void stab_init(StabState& s, float w0, float r0, float rd0) {
  s = StabState{0.0f, 0.0f, 0.0f, w0, 0.0f, r0 + 0.0f, rd0 + 0.0f};
}

float stab_observer(const StabGains& g, const StabState& s, float beta, float w_meas,
                    float dt) {
  const float d_raw = g.inertia_n * (w_meas - s.w_prev) / dt - s.tau_prev;  // (C5)
  return s.d_hat + beta * (d_raw - s.d_hat);
}

float stab_governor_accel(const StabGains& g, const StabState& s, float q_r, float qd_r,
                          float qdd_r) {
  const float wf = kTwoPi * g.ref_hz;  // (C0)
  return clip(wf * wf * (q_r - s.ref) + 2.0f * wf * (qd_r - s.ref_rate) + qdd_r,
              -g.accel_max, g.accel_max);
}

float stab_track(const StabGains& g, StabState& s, float q_meas, float dt) {
  const float e = s.ref - q_meas;  // (C1) e = r - q
  const float w_unsat = g.k_ff * s.ref_rate + g.kp_pos * e + g.ki_pos * s.int_pos;
  const float w_cmd = clip(w_unsat, -g.omega_max, g.omega_max);
  const bool pos_sat = (w_unsat != w_cmd) && (sign(e) == sign(w_unsat));
  s.int_pos = pos_sat ? s.int_pos : s.int_pos + e * dt;
  return w_cmd;
}

// (C3) on the governed reference rate rd (a feed-forward, outside the loop)
float stab_feedforward(const StabGains& g, float rd, float tau_grav) {
  return g.k_grav * tau_grav +
         g.k_fric * (g.coulomb_n * tanhf(rd / g.fric_width) + g.viscous_n * rd);  // (C3)
}

float stab_step(const StabGains& g, StabState& s, float beta, float q_meas, float w_meas,
                float q_r, float qd_r, float qdd_r, float tau_grav, float dt, const Motor& m,
                bool* saturated) {
  const float N = m.gear_ratio, R = m.resistance, kt = m.torque_constant, ke = m.back_emf;
  // (C5) the observer first: last period's command, this period's rate
  const float d_hat = stab_observer(g, s, beta, w_meas, dt);
  // (C0) reference governor: this period's reference r, rd; the state for the next
  const float a_f = stab_governor_accel(g, s, q_r, qd_r, qdd_r);
  const float r = s.ref, rd = s.ref_rate;
  const float rate_next = clip(rd + a_f * dt, -g.omega_max, g.omega_max);
  const float ref_next = r + 0.5f * (rd + rate_next) * dt;
  // (C1) track loop
  const float w_cmd = stab_track(g, s, q_meas, dt);
  // (C2) rate loop
  const float ew = w_cmd - w_meas;
  const float a_cmd = g.kp_rate * ew + g.ki_rate * s.int_rate + g.k_acc * a_f;
  // (C3) torque
  const float tau_ff = stab_feedforward(g, rd, tau_grav);
  const float tau_cmd = g.inertia_n * a_cmd + tau_ff - d_hat;
  // (C4) voltage
  const float v_emf = N * ke * w_meas;
  const float v_unsat = R * tau_cmd / (N * kt) + v_emf;
  const float v = clip(v_unsat, -g.v_max, g.v_max);
  const bool sat = v_unsat != v;
  const bool rate_sat = sat && (sign(ew) == sign(v_unsat - v_emf));
  const float int_rate = rate_sat ? s.int_rate : s.int_rate + ew * dt;
  const float tau_app = N * kt * (v - v_emf) / R - tau_ff;  // applied beyond feed-forward
  s = StabState{s.int_pos, int_rate, d_hat, w_meas, tau_app, ref_next, rate_next};
  if (saturated) *saturated = sat;
  return v;
}

// ---------------------------------------------------------------- extrapolation

void extrapolate(float q_sp, float qd_sp, float age_s, float extrapolate_s, float* q_ref,
                 float* ff) {
  if (age_s > extrapolate_s) {          // past the horizon: held, no feed-forward
    *q_ref = q_sp + qd_sp * extrapolate_s;
    *ff = 0.0f;
  } else {                              // q + q̇ age, feed-forward q̇; a setpoint for a
    *q_ref = q_sp + qd_sp * age_s;      // time just ahead (age < 0) is followed back to it
    *ff = qd_sp;
  }
}

}  // namespace gjx
