"""Loop margins measured by sine sweeps through the nonlinear simulator.

The loop is broken at one joint's motor voltage: the applied voltage is the
controller's plus a small sine, v_a = v_c + A sin(2π f t) (``SimSpec.probe_joint``,
``Case.probe``).  After ``PROBE_SETTLE_S`` the simulator accumulates the lock-in sums of
v_c and v_a at f (sim/loop.py); their complex amplitudes V_c, V_a give the loop transfer
at the plant input,

    L(j2πf) = −V_c / V_a                                                      (M1)

(everything the loop closes around the motor voltage: the computation delay, the drive,
the rigid and flexible plant, the sensors and both loops of the controller).  Each
frequency of each joint is one case of one batch.  From L on the frequency grid:
the gain-crossover frequency (|L| = 1, interpolated in log f), the phase margin
180° + ∠L there, the first phase-crossover frequency above it (∠L = −180°) and the gain
margin −20 log10 |L| there, and the delay margin PM / (360° f_c) — the extra delay the loop
takes before it goes unstable.  A fixed target (``step`` after its step) and no
disturbance: only the probe excites the loop.

The probe's amplitude, PROBE_V = 1 V (30 mN m on the stabilised design's motor, R 10 Ω,
k_t 0.3), is set against the load's Coulomb friction (bearings 4 mN m, the motor's drag
3 mN m, the cable's 1 mN m hysteresis): friction is the one term of the loop that no
linear model holds, and the sweep reads its describing function, which grows as the
probe shrinks.  Measured on the stabilised design (tuned gains, every unmodelled term
on): at 0.3 V (9 mN m, friction-sized) the load sticks through part of each cycle and
the elevation loop showed no gain crossover at all; at 1 V the gain margins are 10.9/9.9
dB (azimuth/elevation; linear model 10.8/9.8 dB) and the phase margins 51/63° (linear
model 43/43°: read high by the friction's damping, which the linear model leaves out);
with friction off the sweep and the linear model agree to 0.2 dB and, where the cable's
hysteresis is off too, a few degrees (tests/test_margins.py).  No run saturates at 1 V.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["FREQUENCIES_HZ", "PROBE_V", "measure_margins", "margins_from_response", "phasors"]

FREQUENCIES_HZ = tuple(np.round(np.geomspace(10.0, 1500.0, 22), 2).tolist())
PROBE_V = 1.0
DURATION_S = 2.5


def phasors(probe_dft):
    """The two probed signals' complex amplitudes (∝ cos − j sin) at the probe's frequency
    from the simulator's lock-in sums ``RunMetrics.probe_dft`` (..., 4): (a, b), each
    (...,) complex (the voltage probe: V_c, V_a; the reference probe: D, Q)."""
    s = np.asarray(probe_dft, np.float64)
    return s[..., 0] - 1j * s[..., 1], s[..., 2] - 1j * s[..., 3]


def margins_from_response(freq, L) -> dict:
    """Gain/phase crossover, margins and delay margin from L (complex) on freq (Hz)."""
    f, L = np.asarray(freq, float), np.asarray(L, complex)
    mag_db = 20 * np.log10(np.abs(L))
    phase = np.degrees(np.unwrap(np.angle(L)))
    # unwrap relative to a start in (−360, 0]
    phase = phase - 360.0 * np.ceil(phase[0] / 360.0)
    out = {"gain_crossover_hz": math.nan, "phase_margin_deg": math.nan,
           "phase_crossover_hz": math.nan, "gain_margin_db": math.nan,
           "delay_margin_s": math.nan}
    lf = np.log(f)
    for i in range(len(f) - 1):
        if mag_db[i] >= 0.0 > mag_db[i + 1] and math.isnan(out["gain_crossover_hz"]):
            a = mag_db[i] / (mag_db[i] - mag_db[i + 1])
            fc = math.exp(lf[i] + a * (lf[i + 1] - lf[i]))
            pm = 180.0 + phase[i] + a * (phase[i + 1] - phase[i])
            out.update(gain_crossover_hz=fc, phase_margin_deg=pm,
                       delay_margin_s=pm / (360.0 * fc))
        above = not math.isnan(out["gain_crossover_hz"])   # the crossing above f_c
        if above and phase[i] > -180.0 >= phase[i + 1] and math.isnan(out["phase_crossover_hz"]):
            a = (phase[i] + 180.0) / (phase[i] - phase[i + 1])
            out.update(phase_crossover_hz=math.exp(lf[i] + a * (lf[i + 1] - lf[i])),
                       gain_margin_db=-(mag_db[i] + a * (mag_db[i + 1] - mag_db[i])))
    return out


def measure_margins(cfg, freqs=FREQUENCIES_HZ, probe_v: float = PROBE_V, seed: int = 0,
                    solver: str = "hybrid", chunk_size=None, gains=None,
                    duration_s: float = DURATION_S, joints=None) -> dict:
    """{joint name: {"freq_hz", "L_re", "L_im", margins…}} of a config's closed loop (M1);
    ``gains`` (the controller's, e.g. StabGains) replaces the config's.  freqs Hz,
    probe_v V, duration_s s per run (the lock-in sums start at 0.5 s); joints: the joint
    indices to probe (default all)."""
    import jax

    from ..model.plant import plant_model_from_config
    from ..sim import SimSpec, make_cases, run_batch
    from ..sim.controller import controller_from_config
    from ..sim.loop import sim_controller_keywords
    from ..solvers import get_solver

    dt = 1.0 / cfg.hardware.control_rate_hz
    plant = plant_model_from_config(cfg)
    ctl = controller_from_config(cfg, plant, dt)
    if gains is not None:
        gains = jax.tree.map(lambda x: np.asarray(x, np.asarray(plant.gravity).dtype), gains)
    else:
        gains = ctl.gains
    out = {}
    for j, joint in enumerate(cfg.gimbal.joints):
        if joints is not None and j not in joints:
            continue
        spec = SimSpec(solver=solver, duration_s=duration_s, dt=dt,
                       ik_every=round(cfg.hardware.control_rate_hz / 50.0), probe_joint=j,
                       **sim_controller_keywords(cfg.controller, dt))
        cases = make_cases(plant, get_solver(solver).default_params(), scenarios=("none",),
                           trajectories=("step",), seeds=(seed,), gains=gains,
                           predictor=ctl.predictor_params)
        idx = np.zeros(len(freqs), int)
        cases = jax.tree.map(lambda x: np.asarray(x)[idx], cases)
        probe = np.stack([np.full(len(freqs), probe_v), np.asarray(freqs, float)], axis=1)
        cases = cases._replace(probe=probe.astype(np.asarray(cases.distance).dtype))
        m = run_batch(spec, cases, chunk_size=chunk_size)
        vc, va = phasors(m.probe_dft)                      # (freqs,) each
        L = -vc / va                                       # (M1)
        res = margins_from_response(freqs, L)
        res.update(freq_hz=list(freqs), L_re=L.real.tolist(), L_im=L.imag.tolist(),
                   saturated_runs=int(np.sum(np.asarray(m.saturated_steps) > 0)))
        out[joint.name] = res
    return out
