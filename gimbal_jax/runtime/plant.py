"""NumPy twin of the gimbal plant (``gimbal_jax.model.plant``), no JAX.

Same drive-train equations and the same sub-step scheme as the JAX plant
(see that module's docstring), so the two agree to round-off on the same
inputs; the rigid-body terms are derived independently:

* M(q) in Jacobian form: M = Σ_i m_i J_v,iᵀ J_v,i + J_ω,iᵀ (R_i I_i R_iᵀ) J_ω,i
  with J_v,i[:, j] = a_j × (p_ci − P_j), J_ω,i[:, j] = a_j for j ≤ i
  (a_j joint j's axis, P_j its origin, p_ci link i's COM; base frame);
* h(q, q̇, t) by the recursive Newton–Euler algorithm with q̈ = 0, base
  angular rate ω_b and acceleration ω̇_b, and gravity as a fictitious upward
  acceleration of the base (Luh, Walker & Paul 1980) — no derivatives of M;
* for the multirate groups (``rigid_every`` > 1) ∂M/∂q and ∂G/∂q analytically
  from how each joint turns the distal geometry (:func:`linearisation`), where
  the JAX plant uses forward-mode autodiff of its closed form.

The plant constants are a dict of float64 arrays: ``plant_model_to_numpy`` of a
JAX ``PlantModel``, or :func:`params_from_config` (NumPy only).  Randomness
(encoder noise) through a NumPy ``Generator``.
"""
from __future__ import annotations

import math
from typing import Mapping, NamedTuple

import numpy as np

from ..components import sensors as _sensors
from ..components.plant_arrays import plant_arrays_from_config
from ..components.backlash import contact_midpoint, contact_torque
from .kinematics import chain_arrays_from_config, forward

__all__ = ["PlantState", "StepInfo", "base_rate", "bias_torque", "encoder_reading",
           "init", "inverse_dynamics", "mass_matrix", "params_from_config", "plant_energy",
           "rollout", "step", "step_info"]

Params = Mapping[str, np.ndarray]


class PlantState(NamedTuple):
    """q, qd, theta, omega, current: (n,); t: float s; base_rotation: (3, 3);
    q_lo, theta_lo (n,), t_lo: low parts of the compensated sums, as the JAX plant."""

    q: np.ndarray
    qd: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    current: np.ndarray
    t: float
    base_rotation: np.ndarray
    q_lo: np.ndarray
    theta_lo: np.ndarray
    t_lo: float


class StepInfo(NamedTuple):
    """Same fields and units as ``gimbal_jax.model.plant.StepInfo``."""

    tau_drive: np.ndarray
    work_abs_J: np.ndarray
    work_pos_J: np.ndarray
    elec_energy_J: np.ndarray
    elec_energy_pos_J: np.ndarray
    current_mean: np.ndarray
    current_sq_mean: np.ndarray
    voltage: np.ndarray
    voltage_saturated: np.ndarray
    current_limited: np.ndarray


# --------------------------------------------------------------------------- build

def params_from_config(config) -> dict:
    """The plant constants (float64 dict, keys as ``plant_model_to_numpy``) from a
    validated top-level ``Config``, without JAX: the chain's arrays and the shared
    config → arrays builder (components/plant_arrays.py)."""
    p = chain_arrays_from_config(config.gimbal)
    p.update(plant_arrays_from_config(config))
    return p


def init(p: Params, q0=None, qd0=None) -> PlantState:
    """Rest state (or q0, qd0) with the motors aligned: θ = N q, ω = N q̇, i = 0."""
    n = p["origins"].shape[0]
    q = np.zeros(n) if q0 is None else np.asarray(q0, dtype=np.float64).copy()
    qd = np.zeros(n) if qd0 is None else np.asarray(qd0, dtype=np.float64).copy()
    return PlantState(q, qd, p["gear_ratio"] * q, p["gear_ratio"] * qd, np.zeros(n), 0.0,
                      np.eye(3), np.zeros(n), np.zeros(n), 0.0)


# --------------------------------------------------------------------------- rigid body

def _cross(a, b) -> np.ndarray:
    """a × b for 3-vectors (np.cross costs ~20x more on tiny arrays)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def _link_geometry(p: Params, q: np.ndarray):
    """Joint origins P (n,3), rotations R (n,3,3), world axes a (n,3), COMs pc (n,3),
    COM offsets r = R c (n,3), inertias about the COM in base axes (n,3,3)."""
    pose = forward(p, q)
    P, R = pose.joint_positions, pose.joint_rotations
    a = np.einsum("nij,nj->ni", R, p["axes"])  # R_i axis_i = R_{i-1} axis_i
    r = np.einsum("nij,nj->ni", R, p["com"])
    I_w = R @ p["inertia"] @ np.swapaxes(R, 1, 2)
    return P, R, a, P + r, r, I_w


def _jacobians(P, a, pc):
    """Per-link COM Jacobians J_v (n, 3, n) and J_ω (n, 3, n), base frame."""
    n = P.shape[0]
    Jv = np.zeros((n, 3, n))
    Jw = np.zeros((n, 3, n))
    for i in range(n):
        for j in range(i + 1):
            Jv[i, :, j] = _cross(a[j], pc[i] - P[j])
            Jw[i, :, j] = a[j]
    return Jv, Jw


def mass_matrix(p: Params, q: np.ndarray) -> np.ndarray:
    """M(q) (n, n): Σ m J_vᵀ J_v + J_ωᵀ (R I Rᵀ) J_ω."""
    P, _, a, pc, _, I_w = _link_geometry(p, q)
    Jv, Jw = _jacobians(P, a, pc)
    return (np.einsum("i,iaj,iak->jk", p["mass"], Jv, Jv)
            + np.einsum("iaj,iab,ibk->jk", Jw, I_w, Jw))


def _rnea(p: Params, geom, qd, qdd, omega_base, omega_base_dot, gravity_base):
    """Recursive Newton–Euler inverse dynamics, base coordinates, inertial rates."""
    P, _, a, _, r, I_w = geom
    n = P.shape[0]
    m = p["mass"]
    w, wd = np.asarray(omega_base, float), np.asarray(omega_base_dot, float)
    acc = -np.asarray(gravity_base, float)  # base origin: gravity as upward acceleration
    prev = np.zeros(3)
    F = np.empty((n, 3))
    Nm = np.empty((n, 3))
    for i in range(n):
        d = P[i] - prev  # fixed in the parent link: a_P = a + ω̇×d + ω×(ω×d)
        acc = acc + _cross(wd, d) + _cross(w, _cross(w, d))
        wd = wd + a[i] * qdd[i] + _cross(w, a[i] * qd[i])  # parent rate before adding
        w = w + a[i] * qd[i]
        a_c = acc + _cross(wd, r[i]) + _cross(w, _cross(w, r[i]))
        F[i] = m[i] * a_c                               # Newton
        Nm[i] = I_w[i] @ wd + _cross(w, I_w[i] @ w)   # Euler, about the COM
        prev = P[i]
    tau = np.empty(n)
    f = np.zeros(3)
    nm = np.zeros(3)
    for i in range(n - 1, -1, -1):
        arm = (P[i + 1] - P[i]) if i + 1 < n else np.zeros(3)
        nm = Nm[i] + _cross(r[i], F[i]) + nm + _cross(arm, f)  # moment about P_i
        f = F[i] + f
        tau[i] = a[i] @ nm
    return tau


def inverse_dynamics(p: Params, q, qd, qdd, omega_base, omega_base_dot, gravity_base):
    """τ = M(q) q̈ + h(q, q̇, t) (n,) N m, by recursive Newton–Euler."""
    geom = _link_geometry(p, np.asarray(q, float))
    return _rnea(p, geom, np.asarray(qd, float), np.asarray(qdd, float), omega_base,
                 omega_base_dot, gravity_base)


def bias_torque(p: Params, q, qd, omega_base, omega_base_dot, gravity_base) -> np.ndarray:
    """h(q, q̇, t) (n,) N m: inverse dynamics with q̈ = 0."""
    return inverse_dynamics(p, q, qd, np.zeros_like(np.asarray(q, float)), omega_base,
                            omega_base_dot, gravity_base)


def _rigid_body_terms(p, q, qd, wb, wbd, g_base):
    geom = _link_geometry(p, q)
    P, _, a, pc, _, I_w = geom
    Jv, Jw = _jacobians(P, a, pc)
    M = (np.einsum("i,iaj,iak->jk", p["mass"], Jv, Jv)
         + np.einsum("iaj,iab,ibk->jk", Jw, I_w, Jw))
    return M, _rnea(p, geom, qd, np.zeros_like(q), wb, wbd, g_base)


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _mass_derivatives(p: Params, geom):
    """∂M/∂q_k (n, n, n) [i, j, k] and ∂G/∂q (n, n), G = −Σ m J_vᵀ g the gravity
    torque per unit g — analytically, from how joint k turns the distal geometry:
    ∂a_j = a_k × a_j (j > k), ∂P_j = a_k × (P_j − P_k) (j > k),
    ∂p_ci = a_k × (p_ci − P_k) (i ≥ k), ∂(R I Rᵀ)_i = [a_k]× I_w − I_w [a_k]× (i ≥ k)."""
    P, _, a, pc, _, I_w = geom
    n = P.shape[0]
    Jv, Jw = _jacobians(P, a, pc)
    dM = np.zeros((n, n, n))
    dJv_all = np.zeros((n, n, 3, n))  # [k, i, :, j] = ∂Jv_i[:, j]/∂q_k
    for k in range(n):
        da = np.array([_cross(a[k], a[j]) if j > k else np.zeros(3) for j in range(n)])
        dP = np.array([_cross(a[k], P[j] - P[k]) if j > k else np.zeros(3) for j in range(n)])
        dpc = np.array([_cross(a[k], pc[i] - P[k]) if i >= k else np.zeros(3) for i in range(n)])
        S = _skew(a[k])
        for i in range(n):
            dJv = np.zeros((3, n))
            dJw = np.zeros((3, n))
            for j in range(i + 1):
                dJv[:, j] = _cross(da[j], pc[i] - P[j]) + _cross(a[j], dpc[i] - dP[j])
                dJw[:, j] = da[j]
            dJv_all[k, i] = dJv
            dI = S @ I_w[i] - I_w[i] @ S if i >= k else np.zeros((3, 3))
            m = p["mass"][i]
            dM[:, :, k] += m * (dJv.T @ Jv[i] + Jv[i].T @ dJv) \
                + dJw.T @ I_w[i] @ Jw[i] + Jw[i].T @ dI @ Jw[i] + Jw[i].T @ I_w[i] @ dJw
    return dM, dJv_all


def linearisation(p: Params, q, qd, wb, wbd, g_base) -> dict:
    """Rigid-body terms at (q, q̇) for a group of sub-steps, as the JAX plant's
    ``dynamics.rigid_linearisation`` (M, h by Jacobian form and RNEA; ∂M/∂q and
    ∂G/∂q analytic; the q̇–ω_b gyroscopic matrix from ∂h/∂q̇ of RNEA, which is
    linear in q̇ for those terms, by exact differences of RNEA at unit q̇)."""
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    n = q.shape[0]
    geom = _link_geometry(p, q)
    P, _, a, pc, _, I_w = geom
    Jv, Jw = _jacobians(P, a, pc)
    M = (np.einsum("i,iaj,iak->jk", p["mass"], Jv, Jv)
         + np.einsum("iaj,iab,ibk->jk", Jw, I_w, Jw))
    h = _rnea(p, geom, qd, np.zeros(n), wb, wbd, g_base)
    dM, dJv = _mass_derivatives(p, geom)
    # G_j = −Σ_i m_i gᵀ Jv_i[:, j]  ⇒  K_jk = −Σ_i m_i gᵀ ∂Jv_i[:, j]/∂q_k
    K = -np.einsum("i,a,kiaj->jk", p["mass"], np.asarray(g_base, float), dJv)
    E = dM - 0.5 * np.transpose(dM, (2, 0, 1))
    # Cross terms bilinear in q̇ and ω_b: h(q̇) − h(0) − c(q̇) is linear in q̇ (the
    # ω_b-independent part of it vanishes), so its columns are RNEA differences.
    zero = np.zeros(n)
    h0 = _rnea(p, geom, zero, zero, wb, wbd, g_base)
    B = np.empty((n, n))
    for k in range(n):
        e = np.eye(n)[k]
        B[:, k] = _rnea(p, geom, e, zero, wb, wbd, g_base) - h0 - np.einsum("ijk,j,k->i", E, e, e)
    return dict(q0=q, qd0=qd, mass=M, dmass=dM, bias=h, coriolis_coef=E, stiffness=K,
                gyroscopic=B)


def linearised_terms(lin: dict, q, qd):
    """(M, h) at (q, q̇) to first order about ``lin`` (as ``dynamics.linearised_terms``)."""
    d = q - lin["q0"]
    E = lin["coriolis_coef"]
    c = lambda v: np.einsum("ijk,j,k->i", E, v, v)
    M = lin["mass"] + lin["dmass"] @ d
    h = lin["bias"] + (c(qd) - c(lin["qd0"])) + lin["gyroscopic"] @ (qd - lin["qd0"]) \
        + lin["stiffness"] @ d
    return M, h


# --------------------------------------------------------------------------- drive train

def _sign(x, width, smooth):
    return np.tanh(x / width) if smooth else np.sign(x)


def _friction_level(v, coulomb, stribeck, v_s):
    return coulomb + stribeck * np.exp(-np.square(v / v_s))


def _friction_damping(v, viscous, coulomb, stribeck, v_s, smooth, width):
    """Secant damping τ_f(v)/v: viscous, plus level·tanh(v/w)/v in smooth mode."""
    if not smooth:
        return viscous + 0.0 * v
    x = v / width
    small = np.abs(x) < 1e-3
    t_over_x = np.where(small, 1.0 - x * x / 3.0, np.tanh(np.where(small, 1.0, x))
                        / np.where(small, 1.0, x))
    return viscous + _friction_level(v, coulomb, stribeck, v_s) * t_over_x / width


def _coulomb_step(v_trial, level, h, mobility, coupling, smooth):
    """Implicit Coulomb friction (hard mode): stick at 0 where |v*| ≤ μ h τ_F."""
    if smooth:
        return v_trial
    stick = np.abs(v_trial) <= mobility * h * level
    impulse = np.where(stick, -v_trial / mobility, -np.sign(v_trial) * h * level)
    return np.where(stick, 0.0, v_trial + coupling @ impulse)


def _backlash_pen(delta, width):
    half = 0.5 * width
    return delta - np.clip(delta, -half, half)


def _two_sum(hi, lo, inc):
    """Compensated hi + lo + inc → (hi', lo') (TwoSum, Knuth), as the JAX plant."""
    b = lo + inc
    s = hi + b
    bb = s - hi
    return s, (hi - (s - bb)) + (b - bb)


def _so3_exp(phi):
    th2 = float(phi @ phi)
    k = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if th2 < 1e-12:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    return np.eye(3) + a * k + b * (k @ k)


def base_rate(p: Params, t: float):
    """(ω_b, ω̇_b) (3,) rad/s, rad/s^2: ω_b = A sin(2π f t)."""
    w = 2.0 * np.pi * p["base_frequency"]
    return p["base_amplitude"] * np.sin(w * t), p["base_amplitude"] * w * np.cos(w * t)


# --------------------------------------------------------------------------- step

def _substep(p: Params, s: PlantState, voltage, tau_dist, h, k, rigid=None):
    q, qd, th, om, i = s.q, s.qd, s.theta, s.omega, s.current
    N = p["gear_ratio"]
    smooth = bool(p["friction_smooth"] > 0.5)
    width = float(p["friction_width"])
    wb, wbd = base_rate(p, s.t + (s.t_lo + (k + 0.5) * h))  # sub-step midpoint
    g_base = s.base_rotation.T @ p["gravity"]

    # Armature, exact RL step: i(h) = i_ss + (i − i_ss) e^{−hR/L}, i_ss = (V − k_e ω)/R.
    R_, L_ = p["resistance"], p["inductance"]
    a = h * R_ / L_
    i_ss = (voltage - p["back_emf"] * om) / R_
    frac = np.where(a > 1e-6, -np.expm1(-a) / np.where(a > 1e-6, a, 1.0), 1.0 - 0.5 * a)
    i_new = i_ss + (i - i_ss) * np.exp(-a)
    i_mean = i_ss + (i - i_ss) * frac
    lim = p["current_limit"]
    limited = np.abs(i_new) > lim
    i_new = np.clip(i_new, -lim, lim)
    i_mean = np.clip(i_mean, -lim, lim)
    v_term = np.where(limited, R_ * i_new + p["back_emf"] * om, voltage)

    # Load, free of the contact: (M + h D) q̇* = M q̇ + h (τ_d − h_bias − D q̇).
    M, bias = _rigid_body_terms(p, q, qd, wb, wbd, g_base) if rigid is None else rigid
    D = _friction_damping(qd, p["viscous"], p["coulomb"], p["stribeck"],
                          p["stribeck_velocity"], smooth, width)
    A = np.linalg.inv(M + h * np.diag(D))
    v_free = qd + A @ (h * (tau_dist - bias - D * qd))

    # Rotor, free of the contact; the gear-loss part of η^(−s) = a + b·sgn(τ_c ω) is a
    # Coulomb level b|τ_c|/N on the motor (drivetrain.gear_loss_split), its smooth
    # secant at the start-of-step contact torque.
    eta = p["efficiency"]
    a_rev, b_loss = 0.5 * (eta + 1.0 / eta), 0.5 * (1.0 / eta - eta)
    delta = th / N - q
    tau_c0 = contact_torque(delta, om / N - qd, p["backlash_width"], p["backlash_stiffness"],
                            p["backlash_damping"], np)
    Dm = _friction_damping(om, 0.0, p["motor_coulomb"] + b_loss * np.abs(tau_c0) / N, 0.0,
                           1.0, smooth, width * N)
    Jh = p["rotor_inertia"] + h * Dm
    w_free = om + h * (p["torque_constant"] * i_mean - Dm * om) / Jh

    # Backlash contact, implicit midpoint (components/backlash.py), shared with JAX.
    mobility = a_rev / (Jh * N * N) + np.diagonal(A)
    s_free = h * (0.5 * (om + w_free) / N - v_free)
    tau_c = contact_midpoint(delta, s_free, mobility, p["backlash_width"],
                             p["backlash_stiffness"], p["backlash_damping"], h, np)

    level = _friction_level(qd, p["coulomb"], p["stribeck"], p["stribeck_velocity"])
    kick = A @ (h * tau_c)          # Δq̇ of the contact impulse
    qd_new = _coulomb_step(v_free + kick, level, h, np.diagonal(A), A, smooth)
    level_m = p["motor_coulomb"] + b_loss * np.abs(tau_c) / N
    w_star = w_free - h * a_rev * tau_c / (N * Jh)
    om_new = _coulomb_step(w_star, level_m, h, 1.0 / Jh, np.diag(1.0 / Jh), smooth)

    # Positions: load symplectic Euler with the contact's kick at its midpoint, rotor
    # trapezoidal (components/backlash.py (B1)).
    q_new, q_lo = _two_sum(q, s.q_lo, h * (qd_new - 0.5 * kick))
    th_new, th_lo = _two_sum(th, s.theta_lo, 0.5 * h * (om + om_new))
    new = s._replace(q=q_new, qd=qd_new, theta=th_new, omega=om_new, current=i_new,
                     base_rotation=s.base_rotation @ _so3_exp(h * wb), q_lo=q_lo,
                     theta_lo=th_lo)
    p_mech = tau_c * qd_new
    p_elec = v_term * i_mean
    return new, (tau_c, np.abs(p_mech) * h, np.maximum(p_mech, 0.0) * h, p_elec * h,
                 np.maximum(p_elec, 0.0) * h, i_mean, i_mean * i_mean, limited)


def step_info(p: Params, state: PlantState, voltage, disturbance_torque, dt):
    """Advance one control period dt (s): voltage (n,) V commanded, disturbance_torque
    (n,) N m on the load axes.  Returns (state, :class:`StepInfo`)."""
    voltage = np.asarray(voltage, dtype=np.float64)
    v_sat = np.clip(voltage, -p["supply_voltage"], p["supply_voltage"])
    tau_d = np.asarray(disturbance_torque, dtype=np.float64)
    k = int(p["substeps"])
    h = float(dt) / k
    r = min(int(p.get("rigid_every", 1)), k)  # as the JAX plant
    if k % r:
        raise ValueError(f"rigid_every ({p['rigid_every']}) must divide substeps ({k})")
    acc = []
    rigid = lin = None
    for j in range(k):
        if r > 1 and j % r == 0:  # multirate: linearised rigid terms (as the JAX plant)
            wb, wbd = base_rate(p, state.t + (state.t_lo + (j + 0.5 * r) * h))
            g_base = state.base_rotation.T @ p["gravity"]
            lin = linearisation(p, state.q, state.qd, wb, wbd, g_base)
        if r > 1:
            rigid = linearised_terms(lin, state.q, state.qd)
        state, d = _substep(p, state, v_sat, tau_d, h, float(j), rigid)
        acc.append(d)
    t_hi, t_lo = _two_sum(state.t, state.t_lo, float(dt))  # compensated t ← t + dt
    state = state._replace(t=t_hi, t_lo=t_lo)
    tau_c, w_abs, w_pos, e_el, e_pos, i_mean, i_sq, limited = (np.array(x) for x in zip(*acc))
    info = StepInfo(tau_c.mean(0), w_abs.sum(0), w_pos.sum(0), e_el.sum(0), e_pos.sum(0),
                    i_mean.mean(0), i_sq.mean(0), v_sat, np.abs(voltage) > p["supply_voltage"],
                    limited.any(0))
    return state, info


def step(p: Params, state: PlantState, voltage, disturbance_torque, dt) -> PlantState:
    """Advance one control period; see :func:`step_info`."""
    return step_info(p, state, voltage, disturbance_torque, dt)[0]


def rollout(p: Params, state: PlantState, voltages, disturbances, dt):
    """Open loop over (T, n) inputs: returns (final state, list of states after each step)."""
    states = []
    for u, d in zip(np.asarray(voltages, float), np.asarray(disturbances, float)):
        state = step(p, state, u, d, dt)
        states.append(state)
    return state, states


# --------------------------------------------------------------------------- energy, encoders

def plant_energy(p: Params, s: PlantState) -> float:
    """Mechanical energy (J): links' T + V (inertial frame), rotors, backlash springs."""
    wb, _ = base_rate(p, s.t + s.t_lo)
    g_base = s.base_rotation.T @ p["gravity"]
    P, _, a, pc, _, I_w = _link_geometry(p, s.q)
    Jv, Jw = _jacobians(P, a, pc)
    v = np.einsum("iaj,j->ia", Jv, s.qd) + np.cross(wb, pc)
    w = np.einsum("iaj,j->ia", Jw, s.qd) + wb
    t_links = 0.5 * np.sum(p["mass"] * np.sum(v * v, axis=1)) \
        + 0.5 * np.einsum("ia,iab,ib->", w, I_w, w)
    v_links = -np.sum(p["mass"] * (pc @ g_base))
    pen = _backlash_pen(s.theta / p["gear_ratio"] - s.q, p["backlash_width"])
    spring = 0.5 * np.sum(p["backlash_stiffness"] * pen * pen)
    return float(t_links + v_links + 0.5 * np.sum(p["rotor_inertia"] * s.omega ** 2) + spring)


def encoder_reading(p: Params, s: PlantState, rng: np.random.Generator | None = None):
    """(counts (n,), inferred load angle (n,) rad, mid-count reconstruction as the
    simulator: components/sensors.py); noise only with ``rng``."""
    on_motor = p["encoder_on_motor"] > 0.5
    shaft = np.where(on_motor, s.theta, s.q)
    normals = None if rng is None else rng.standard_normal(shaft.shape)
    counts = _sensors.encoder_counts(shaft, p["encoder_counts_per_rev"],
                                     p["encoder_noise_counts"], normals, np)
    angle = _sensors.counts_to_angle(counts, p["encoder_counts_per_rev"],
                                     np.where(on_motor, p["gear_ratio"], 1.0), np)
    return counts.astype(np.int64), angle
