// The two controllers and the setpoint extrapolation, per joint, in float32 (as the M7's FPU
// runs them). One function per law, the equations as in the shared NumPy/JAX code:
//   cascaded PI   gimbal_jax/components/controller.py (controller_step)
//   stabilised    gimbal_jax/components/stabilised.py (stab_step, eqs. C0-C5)
//   extrapolation gimbal_jax/hil/device.py (Firmware.tick)
// The order of every floating-point operation is the Python's, so that a build without
// contraction (-ffp-contract=off) matches NumPy float32 to the last bit except where expf,
// expm1f or tanhf round differently (tests/test_firmware.py measures it).
#pragma once
#include <stdint.h>

namespace gjx {

// ---------------------------------------------------------------- cascaded PI
struct PiGains {  // protocol.GAIN_SETS[CONTROLLER_CASCADED_PI] order; units: controller.Gains
  float kp_pos, ki_pos, kp_vel, ki_vel, k_ff, k_emf, vel_filter_hz, omega_max, v_max;
};
struct PiState { float q_prev, omega_hat, int_pos, int_vel; };

// alpha = 1 - exp(-2 pi f_v dt): the velocity filter's coefficient (a function of the gains
// and the period only; computed when gains are applied).
float pi_alpha(float vel_filter_hz, float dt);
// controller_init: q_prev = q0, the filter and both integrators zero.
void pi_init(PiState& s, float q0);
// controller_step, one joint:
//   omega_hat = LPF((q - q_prev)/dt);  w_ref = sat(Kp_p e + Ki_p int_e + k_ff w_ff),
//   V = sat(Kp_v (w_ref - omega_hat) + Ki_v int_ev + k_emf N k_e w_ref), conditional
//   integration (an integrator holds while its output is saturated its way).
// Returns V; *saturated = (V was clipped).
float pi_step(const PiGains& g, PiState& s, float alpha, float q_meas, float q_ref,
              float omega_ff, float dt, float gear_ratio, float back_emf, bool* saturated);

// ---------------------------------------------------------------- stabilised
struct StabGains {  // protocol.GAIN_SETS[CONTROLLER_STABILISED] order; units: StabGains
  float kp_pos, ki_pos, k_ff, kp_rate, ki_rate, k_acc, dob_hz, k_grav, k_fric, inertia_n,
      coulomb_n, viscous_n, fric_width, ref_hz, accel_max, omega_max, v_max;
};
struct StabState { float int_pos, int_rate, d_hat, w_prev, tau_prev, ref, ref_rate; };
struct Motor { float gear_ratio, resistance, torque_constant, back_emf; };

// beta = 1 - exp(-2 pi f_dob dt) = -expm1(-2 pi f_dob dt)   (C5)
float stab_beta(float dob_hz, float dt);
// stab_init: integrators and observer zero, w_prev = w0, the governor at (r0, rd0).
void stab_init(StabState& s, float w0, float r0, float rd0);
// (C5) d_hat <- d_hat + beta (J_n (w - w_prev)/dt - tau_prev - d_hat)
float stab_observer(const StabGains& g, const StabState& s, float beta, float w_meas, float dt);
// (C0) a_f = sat_amax(wf^2 (q_r - r) + 2 wf (qd_r - rd) + qdd_r)
float stab_governor_accel(const StabGains& g, const StabState& s, float q_r, float qd_r,
                          float qdd_r);
// (C1) q̇_c = sat_wmax(k_ff rd + Kp_p e + Ki_p int_e), e = r - q; updates int_pos.
float stab_track(const StabGains& g, StabState& s, float q_meas, float dt);
// (C3) tau_ff = k_grav tau_g + k_fric (F_c tanh(rd / w_f) + b_n rd), rd the governed reference rate
float stab_feedforward(const StabGains& g, float rd, float tau_grav);
// stab_step, one joint, (C0)-(C5) in the Python's order. Returns V; *saturated.
float stab_step(const StabGains& g, StabState& s, float beta, float q_meas, float w_meas,
                float q_r, float qd_r, float qdd_r, float tau_grav, float dt, const Motor& m,
                bool* saturated);

// ---------------------------------------------------------------- setpoint extrapolation
// device.py tick: a setpoint (q, q̇) valid at t_sp is followed as q + q̇ (t - t_sp), with q̇
// as the rate feed-forward, for ages up to extrapolate_s; older: held at q + q̇ extrapolate_s
// with no feed-forward; a setpoint ahead of the clock (age < 0) by the same formula, back
// to its time.
void extrapolate(float q_sp, float qd_sp, float age_s, float extrapolate_s, float* q_ref,
                 float* ff);

}  // namespace gjx
