"""NumPy twin of the closed loop (``gimbal_jax.sim.loop``) — the sim benchmark's baseline.

The same controller, trajectories, disturbances (with the same counter-based
hash for S2) and a NumPy closed-form IK drive the NumPy plant twin
(``runtime.plant``) in a plain Python loop, one case at a time.  No JAX.
Supports the analytic IK (the bench's "analytic" baseline); other solvers
are the JAX loop's business.
"""
from __future__ import annotations

import math

import numpy as np

from . import plant as P
from .kinematics import pointing_error

# ---------------------------------------------------------------- hash RNG (solvers/rng.py)
_M1, _M2, _GOLD = np.uint32(0x7FEB352D), np.uint32(0x846CA68B), np.uint32(0x9E3779B9)


def _mix(x):
    x = x ^ (x >> np.uint32(16))
    x = x * _M1
    x = x ^ (x >> np.uint32(15))
    x = x * _M2
    return x ^ (x >> np.uint32(16))


def hash_uniform(seed: int, stream: int, n: int) -> np.ndarray:
    with np.errstate(over="ignore"):
        counter = np.arange(n, dtype=np.uint32)
        s = np.uint32(seed) + _GOLD * (np.uint32(stream & 0xFFFFFFFF) + np.uint32(1))
        x = _mix(counter ^ _mix(s))
    return (x >> np.uint32(8)).astype(np.float64) * 2.0 ** -24


# ---------------------------------------------------------------- scenario & trajectory

def disturbance(scenario: int, t: float, step: int, seed: int, n: int) -> np.ndarray:
    """Paper Table 2 (sim/disturbances.py)."""
    if scenario == 3:
        return np.full(n, 0.10 if 2.0 <= t < 2.1 else 0.0)
    if not 1.0 <= t < 5.0:
        return np.zeros(n)
    if scenario == 1:
        return np.full(n, 0.05 * math.sin(2 * math.pi * 0.5 * t))
    if scenario == 2:
        return 0.08 * (2.0 * hash_uniform(seed, step, n) - 1.0)
    return np.zeros(n)


def _triangle(t, rate, amp):
    period = 4.0 * amp / rate
    phase = (t / period + 0.25) % 1.0
    return -amp * (4.0 * abs(phase - 0.5) - 1.0)


def target_point(trajectory: int, t: float, distance: float = 10.0) -> np.ndarray:
    """sim/trajectories.py, NumPy."""
    w_s, w_c = 2 * math.pi * 0.25, 2 * math.pi * 0.2
    a, e = [(30.0 * math.sin(w_s * t), 10.0),
            (20.0 * math.cos(w_c * t), 10.0 + 20.0 * math.sin(w_c * t)),
            (10.0 if t >= 0.5 else 0.0, 5.0),
            (_triangle(t, 20.0, 60.0), 5.0), (_triangle(t, 45.0, 60.0), 5.0)][trajectory]
    a, e = math.radians(a), math.radians(e)
    return distance * np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])


# ---------------------------------------------------------------- closed-form IK (two-axis)

def analytic_ik(chain, target, q_prev) -> np.ndarray:
    """The closed form of solvers/analytic.py for the reachable, in-limits case
    (branch nearest q_prev among ±2π copies); enough for tracking baselines."""
    a1, a2 = chain["axes"][0], chain["axes"][1]
    o2, c, l = chain["origins"][1], chain["cam_origin"], chain["cam_los"]
    r = target - chain["origins"][0]
    cos12 = a1 @ a2
    A = r @ a2 - cos12 * (a1 @ r)
    B = r @ np.cross(a1, a2)
    K = (o2 + c) @ a2 - cos12 * (a1 @ r)
    rho = math.hypot(A, B)
    phi = math.atan2(B, A)
    half = math.atan2(math.sqrt(max((rho - K) * (rho + K), 0.0)), K)
    m = np.cross(a2, l)
    c_m = c @ m
    lo, hi = chain["limits"][:, 0], chain["limits"][:, 1]
    best, best_cost = None, math.inf
    for q1 in (phi + half, phi - half):
        R = _rot(a1, -q1)
        u = R @ r - o2
        u_l, u_m = u @ l, u @ m
        w = math.sqrt(max(u_l * u_l + u_m * u_m - c_m * c_m, 0.0))
        q2 = math.atan2(u_m, u_l) - math.atan2(c_m, w)
        for k1 in (-1, 0, 1):
            for k2 in (-1, 0, 1):
                q = np.array([_wrap(q1) + 2 * math.pi * k1, _wrap(q2) + 2 * math.pi * k2])
                inside = np.all(q >= lo) and np.all(q <= hi)
                cost = (0.0 if inside else 1e6) + np.abs(q - q_prev).sum()
                if cost < best_cost:
                    best, best_cost = q, cost
    return np.clip(best, lo, hi)


def _wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


def _rot(axis, angle):
    from .kinematics import rotation
    return rotation(axis, angle)


# ---------------------------------------------------------------- controller (sim/controller.py)

def controller_step(g, s, q_meas, q_ref, omega_ff, dt, gear_ratio, back_emf):
    alpha = 1.0 - np.exp(-2.0 * np.pi * g["vel_filter_hz"] * dt)
    omega_hat = s["omega_hat"] + alpha * ((q_meas - s["q_prev"]) / dt - s["omega_hat"])
    e = q_ref - q_meas
    w_unsat = g["kp_pos"] * e + g["ki_pos"] * s["int_pos"] + g["k_ff"] * omega_ff
    w_ref = np.clip(w_unsat, -g["omega_max"], g["omega_max"])
    pos_sat = (w_unsat != w_ref) & (np.sign(e) == np.sign(w_unsat))
    int_pos = np.where(pos_sat, s["int_pos"], s["int_pos"] + e * dt)
    ev = w_ref - omega_hat
    v_unsat = (g["kp_vel"] * ev + g["ki_vel"] * s["int_vel"]
               + g["k_emf"] * gear_ratio * back_emf * w_ref)
    v = np.clip(v_unsat, -g["v_max"], g["v_max"])
    vel_sat = (v_unsat != v) & (np.sign(ev) == np.sign(v_unsat))
    int_vel = np.where(vel_sat, s["int_vel"], s["int_vel"] + ev * dt)
    return v, {"q_prev": q_meas, "omega_hat": omega_hat, "int_pos": int_pos, "int_vel": int_vel}


def simulate(params: dict, gains: dict, *, scenario: int, trajectory: int, seed: int,
             n_steps: int, dt: float = 1e-3, ik_every: int = 20) -> dict:
    """One closed-loop run with the analytic IK held over each IK period (no
    prediction, no delay).  params: NumPy plant params (runtime.plant);
    gains: dict of (n,) arrays.  Returns mean LOS error (deg) and the error trace (rad)."""
    chain = {k: params[k] for k in ("origins", "axes", "limits", "cam_origin", "cam_los")}
    n = chain["axes"].shape[0]
    q = analytic_ik(chain, target_point(trajectory, 0.0), np.zeros(n))
    st = P.init(params, q)
    _, q_meas = P.encoder_reading(params, st)
    cs = {"q_prev": q_meas, "omega_hat": np.zeros(n), "int_pos": np.zeros(n),
          "int_vel": np.zeros(n)}
    q_ref = q
    errs = np.empty(n_steps)
    for s in range(n_steps):
        t = s * dt
        if s % ik_every == 0:
            tgt = st.base_rotation.T @ target_point(trajectory, t)
            q_ref = analytic_ik(chain, tgt, q_ref)
        _, q_meas = P.encoder_reading(params, st)
        v, cs = controller_step(gains, cs, q_meas, q_ref, np.zeros(n), dt,
                                params["gear_ratio"], params["back_emf"])
        st, _ = P.step_info(params, st, v, disturbance(scenario, t, s, seed, n), dt)
        errs[s] = pointing_error(chain, st.q, st.base_rotation.T @ target_point(trajectory, t + dt))
    return {"los_error_deg": float(np.degrees(errs.mean())), "errors_rad": errs}
