"""The stabilised controller: a payload-gyro rate loop inside a load-angle track loop,
once for NumPy and ``jax.numpy`` (Hilkert, "Inertially stabilized platform
technology", IEEE Control Systems Magazine 28(1), 2008: the rate loop on an
inertial rate sensor on the payload, the track loop outside it, fed the
commanded line-of-sight rate).

Per joint, every control period Δt, on what the sensors give:
  q̂   the load angle from the encoder (rad), w the joint rate the payload gyro
  gives (rad/s: the loop removes the base-rate part and the projection, see
  sim/loop.py), and the reference (q_r, q̇_r, q̈_r) of the setpoint predictor.

  reference    a_f = sat_amax(ω_f² (q_r − r) + 2 ω_f (q̇_r − ṙ) + q̈_r),
               ṙ⁺ = sat_ωmax(ṙ + a_f Δt),  r ← r + (ṙ + ṙ⁺) Δt / 2,  ṙ ← ṙ⁺           (C0)
  track loop   e = r − q̂,  q̇_c = sat_ωmax(k_ff ṙ + Kp_p e + Ki_p ∫e dt)              (C1)
  rate loop    e_w = q̇_c − w,  a_c = Kp_w e_w + Ki_w ∫e_w dt + k_acc a_f              (C2)
  torque       τ_c = J_n a_c + τ_ff − d̂,
               τ_ff = k_grav τ_g(q̂) + k_fric (F_c tanh(ṙ / w_f) + b_n ṙ)             (C3)
  voltage      V = sat_Vmax( R τ_c / (N k_t) + k_emf N k_e w )                    (C4)
  observer     d̂ ← d̂ + β (J_n (w − w₋)/Δt − τ₋ − d̂),  β = 1 − exp(−2π f_dob Δt)   (C5)
               τ₋ = N k_t (V₋ − N k_e w₋)/R − τ_ff,₋ : last period's applied torque
               beyond the feed-forward (what the nominal model J_n q̈ = τ expects),
               so d̂ estimates what the feed-forward missed; f_dob = 0 switches it off.

(C0) is a reference governor outside the feedback loop: a critically damped
second-order filter of the predictor's setpoint whose acceleration is limited to
a_max (default: a quarter of the stall torque over the nominal inertia) and its
rate to ω_max (default: 80 % of the gyro's full scale — a rate loop whose sensor
clips is blind, and a constant-acceleration setpoint extrapolated past a target's
instant reversal asks for several times the target's rate).  While the
setpoint is feasible it follows it (a_f = q̈_r when r = q_r, ṙ = q̇_r); a target
that reverses instantly (the triangle waves) is followed along a feasible path
instead of driving the voltage into its limit — a saturated PD law on a double
integrator, globally stable, and no nonlinearity inside the loop (a limit on the
loop's own rate command would be, and makes high-gain loops limit-cycle).
Gains are in bandwidth form (Kp_w in 1/s, Ki_w in 1/s² …): with J_n the true
inertia, the rate loop's crossover is ≈ Kp_w.  Anti-windup by conditional
integration as in components/controller.py (an integrator holds while its
output is saturated in the direction that would grow it).  The computation
delay (the voltage applied a whole number of periods later) is the loop's
delay line, not this function's.  τ_g(q̂) (the torque that holds the payload
against gravity) is computed by the caller from its plant model.

The friction feed-forward of (C3) reads the governed reference rate ṙ, not the rate
command q̇_c: it is a feed-forward, outside the feedback loop.  On q̇_c (which carries
Kp_p e) its tanh was a relay inside the track loop (slope F_c/w_f = 7 N m s/rad on the
stabilised design, F_c 7 mN m over w_f 1e-3 rad/s: 20x the rate loop's J_n Kp_w of
0.33): measured by sine sweep (analysis/margins.py, the tuned gains, 1 V probe, every
unmodelled term on) the margins are 10.9/9.9 dB and 51/63° (azimuth/elevation) with the
feed-forward on ṙ, 7.3/6.1 dB and 40/44° with it on q̇_c (5.6/4.1 dB and 36/39° at a
0.3 V probe: a describing function, moving with the probe; issue 28 item 5).
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

from .xp import resolve

__all__ = ["StabGains", "StabState", "STAB_GAIN_FIELDS", "TUNABLE", "stab_init", "stab_step"]


class StabGains(NamedTuple):
    """Gains and the controller's own plant model, each (n,) per joint.

    kp_pos 1/s, ki_pos 1/s², k_ff –            track loop (C1)
    kp_rate 1/s, ki_rate 1/s², k_acc –         rate loop (C2)
    dob_hz Hz (0: no observer)                 (C5)
    k_grav –, k_fric –                         feed-forward switches/scales (C3)
    inertia_n kg m², coulomb_n N m, viscous_n N m s/rad, fric_width rad/s:
        the nominal load-side inertia and friction the controller assumes (C3)
    ref_hz Hz, accel_max rad/s²                reference governor (C0)
    omega_max rad/s, v_max V                   limits (C1), (C4)
    """

    kp_pos: Any
    ki_pos: Any
    k_ff: Any
    kp_rate: Any
    ki_rate: Any
    k_acc: Any
    dob_hz: Any
    k_grav: Any
    k_fric: Any
    inertia_n: Any
    coulomb_n: Any
    viscous_n: Any
    fric_width: Any
    ref_hz: Any
    accel_max: Any
    omega_max: Any
    v_max: Any


STAB_GAIN_FIELDS = StabGains._fields
#: the gains ``gimbal-jax tune`` adjusts (log-parametrised, positive)
TUNABLE = ("kp_pos", "ki_pos", "kp_rate", "ki_rate", "dob_hz")


class StabState(NamedTuple):
    int_pos: Any    #: (n,) rad·s
    int_rate: Any   #: (n,) rad
    d_hat: Any      #: (n,) N m, disturbance estimate
    w_prev: Any     #: (n,) rad/s, last period's gyro joint rate
    tau_prev: Any   #: (n,) N m, last period's applied torque beyond the feed-forward
    ref: Any        #: (n,) rad, the governed reference r (C0)
    ref_rate: Any   #: (n,) rad/s, ṙ


def stab_init(w0, r0, rd0, xp=None) -> StabState:
    """Integrators and observer zero; w0 (n,) the first gyro joint rate; the reference
    governor on the setpoint r0 (n,) rad moving at rd0 (n,) rad/s."""
    xp = resolve(xp, w0, r0, rd0)
    z = xp.zeros_like(w0)
    return StabState(int_pos=z, int_rate=z, d_hat=z, w_prev=w0, tau_prev=z, ref=r0 + z,
                     ref_rate=rd0 + z)


def stab_step(g: StabGains, s: StabState, q_meas, w_meas, q_r, qd_r, qdd_r, tau_grav, dt,
              gear_ratio, resistance, torque_constant, back_emf, xp=None):
    """One control period, eqs. (C1)–(C5).  Returns (voltage (n,) V, state, saturated (n,) bool).

    q_meas, w_meas: (n,) rad, rad/s; q_r, qd_r, qdd_r: (n,) reference; tau_grav (n,) N m
    the holding torque τ_g(q̂) (zeros when unknown); dt s; motor constants (n,) SI.
    """
    xp = resolve(xp, q_meas, w_meas, s)
    N, R, kt, ke = gear_ratio, resistance, torque_constant, back_emf
    # (C5) the observer first: it uses last period's command and this period's rate
    beta = -xp.expm1(-2.0 * math.pi * g.dob_hz * dt)
    d_raw = g.inertia_n * (w_meas - s.w_prev) / dt - s.tau_prev
    d_hat = s.d_hat + beta * (d_raw - s.d_hat)

    # (C0) reference governor: this period's reference, then its state for the next
    wf = 2.0 * math.pi * g.ref_hz
    a_f = xp.clip(wf * wf * (q_r - s.ref) + 2.0 * wf * (qd_r - s.ref_rate) + qdd_r,
                  -g.accel_max, g.accel_max)
    r, rd = s.ref, s.ref_rate
    rate_next = xp.clip(rd + a_f * dt, -g.omega_max, g.omega_max)
    ref_next = r + 0.5 * (rd + rate_next) * dt

    # (C1) track loop
    e = r - q_meas
    w_unsat = g.k_ff * rd + g.kp_pos * e + g.ki_pos * s.int_pos
    w_cmd = xp.clip(w_unsat, -g.omega_max, g.omega_max)
    pos_sat = (w_unsat != w_cmd) & (xp.sign(e) == xp.sign(w_unsat))
    int_pos = xp.where(pos_sat, s.int_pos, s.int_pos + e * dt)

    # (C2)–(C4) rate loop, torque, voltage
    ew = w_cmd - w_meas
    a_cmd = g.kp_rate * ew + g.ki_rate * s.int_rate + g.k_acc * a_f
    tau_ff = g.k_grav * tau_grav + g.k_fric * (                       # (C3), on ṙ
        g.coulomb_n * xp.tanh(rd / g.fric_width) + g.viscous_n * rd)
    tau_cmd = g.inertia_n * a_cmd + tau_ff - d_hat
    v_emf = N * ke * w_meas
    v_unsat = R * tau_cmd / (N * kt) + v_emf
    v = xp.clip(v_unsat, -g.v_max, g.v_max)
    sat = v_unsat != v
    rate_sat = sat & (xp.sign(ew) == xp.sign(v_unsat - v_emf))
    int_rate = xp.where(rate_sat, s.int_rate, s.int_rate + ew * dt)
    tau_app = N * kt * (v - v_emf) / R - tau_ff
    return v, StabState(int_pos, int_rate, d_hat, w_meas, tau_app, ref_next, rate_next), sat
