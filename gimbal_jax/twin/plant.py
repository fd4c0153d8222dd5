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

The drive train is not written here: each sub-step is components/drive_substep.py
(motor current → friction → free motion → contact → stick/slip → integrate, the JAX
plant's own sequence and laws) on Python floats per joint.  Two paths differ only in
the rigid-body terms they hand it: :func:`step_info_general` (NumPy on (n,) arrays,
any n, the reference; (M + h D)⁻¹ by ``np.linalg.inv``) and, for two joints,
:func:`step_info_two_axis` (M, h and their linearisation on Python floats, a 2×2
inverse rounded as LAPACK's, for the 1 kHz virtual gimbal); they agree to round-off
(tests/test_plant_twin_fast.py).  :func:`step_info` picks by n.
"""
from __future__ import annotations

import math
from typing import Mapping, NamedTuple

import numpy as np

from ..components import base_motion as _base_motion
from ..components import drivetrain as DT
from ..components import sensors as _sensors
from ..components.drive_substep import (DriveState, JointFloats, drive_params, drive_substep,
                                        two_sum)
from ..components.plant_arrays import plant_arrays_from_config
from ..runtime.kinematics import _mm9, _mv9, _rot9, chain_arrays_from_config, forward

__all__ = ["PlantState", "StepInfo", "base_rate", "bias_torque", "encoder_reading",
           "init", "inverse_dynamics", "mass_matrix", "params_from_config", "plant_energy",
           "rollout", "step", "step_info", "step_info_general", "step_info_two_axis"]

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


# --------------------------------------------------------------------------- base motion

def _so3_exp(phi):
    """exp([φ]×) (3, 3), Rodrigues, as the JAX plant's."""
    th2 = float(phi @ phi)
    k = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if th2 < 1e-12:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    return np.eye(3) + a * k + b * (k @ k)


def base_rate(p: Params, t: float):
    """(ω_b, ω̇_b) (3,) rad/s, rad/s^2 in base axes, (B1) of components/base_motion.py."""
    return _base_motion.rate(p["base_amplitude"], p["base_frequency"],
                             p.get("base_phase", 0.0 * p["base_amplitude"]), t, np)


def base_gravity(p: Params, Rb, t: float) -> tuple:
    """g_eff 3-tuple m/s², base axes: R_bᵀ g − a_b(t) (as model/plant.base_gravity)."""
    g = Rb.T @ p["gravity"]
    amp = p.get("base_accel_amplitude")
    if amp is not None and np.any(amp):
        g = g - _base_motion.accel(amp, p["base_accel_frequency"], p["base_accel_phase"],
                                   t, np)
    return tuple(g.tolist())


# --------------------------------------------------------------------------- step

def step_info(p: Params, state: PlantState, voltage, disturbance_torque, dt):
    """Advance one control period dt (s): voltage (n,) V commanded, disturbance_torque
    (n,) N m on the load axes.  Returns (state, :class:`StepInfo`).

    Two joints take the scalar fast path (:func:`step_info_two_axis`, the rigid-body
    terms on Python floats, equal to round-off); any other n the NumPy path
    (:func:`step_info_general`)."""
    if np.shape(p["origins"])[0] == 2:
        return step_info_two_axis(p, state, voltage, disturbance_torque, dt)
    return step_info_general(p, state, voltage, disturbance_torque, dt)


def step_info_general(p: Params, state: PlantState, voltage, disturbance_torque, dt):
    """:func:`step_info` for any n, the rigid-body terms in NumPy on (n,) arrays
    (:class:`_NumpyRigid`): the reference of the fast path."""
    return _period(p, state, voltage, disturbance_torque, dt, _NumpyRigid(p))


def step_info_two_axis(p: Params, state: PlantState, voltage, disturbance_torque, dt):
    """:func:`step_info` for n = 2, the rigid-body terms on Python floats
    (:class:`_FastPlant`, a closed-form 2×2 inverse)."""
    rigid = _FastPlant(p)
    if rigid.n != 2:
        raise ValueError("step_info_two_axis: two joints only")
    return _period(p, state, voltage, disturbance_torque, dt, rigid)


class _NumpyRigid:
    """The general path's rigid-body side (any n), NumPy: M(q) in Jacobian form, h by
    RNEA, their linearisation (:func:`linearisation`), (M + h D)⁻¹ by
    ``np.linalg.inv``; handed to the drive sub-step as component lists."""

    def __init__(self, p: Params):
        self.p = p
        self.base_still = not np.any(p["base_amplitude"])   # ω_b ≡ 0: R_b stays

    def base_rate(self, t: float):
        return base_rate(self.p, t)

    def rigid_terms(self, q, qd, wb, wbd, g_base):
        M, h = _rigid_body_terms(self.p, np.array(q), np.array(qd), wb, wbd, g_base)
        return M.tolist(), h.tolist()

    def linearisation(self, q, qd, wb, wbd, g_base) -> dict:
        return linearisation(self.p, q, qd, wb, wbd, g_base)

    @staticmethod
    def linearised_terms(lin: dict, q, qd):
        M, h = linearised_terms(lin, np.array(q), np.array(qd))
        return M.tolist(), h.tolist()

    @staticmethod
    def inv(A: list) -> list:
        return np.linalg.inv(np.array(A)).tolist()


def _period(p: Params, state: PlantState, voltage, disturbance_torque, dt, rigid):
    """One control period of either path, as the JAX plant's ``plant_step_info``:
    ``substeps`` drive sub-steps (components/drive_substep.py on floats) with the
    rigid-body terms, base rate and (M + h D)⁻¹ of ``rigid`` (exact each sub-step, or
    linearised once per group of ``rigid_every``), the base attitude after each."""
    voltage = np.asarray(voltage, dtype=np.float64)
    v_sat = np.clip(voltage, -p["supply_voltage"], p["supply_voltage"])
    n_sub = int(p["substeps"])
    h = float(dt) / n_sub
    r = min(int(p.get("rigid_every", 1)), n_sub)  # as the JAX plant
    if n_sub % r:
        raise ValueError(f"rigid_every ({p['rigid_every']}) must divide substeps ({n_sub})")
    n = v_sat.shape[0]
    joints = JointFloats(n)
    d = drive_params(p, h, joints)   # per joint
    f = lambda a: np.asarray(a, dtype=np.float64).tolist()
    x = [DriveState(*s) for s in zip(f(state.q), f(state.qd), f(state.theta), f(state.omega),
                                     f(state.current), f(state.q_lo), f(state.theta_lo))]
    u, tau_d = v_sat.tolist(), f(disturbance_torque)
    Rb = np.asarray(state.base_rotation, dtype=np.float64)
    t0, t_lo0 = state.t, state.t_lo
    g_base = base_gravity(p, Rb, t0 + t_lo0)
    accelerating = np.any(p.get("base_accel_amplitude", 0.0))
    diags = []
    lin = None
    for k in range(n_sub):
        wb, wbd = rigid.base_rate(t0 + (t_lo0 + (k + 0.5) * h))  # sub-step midpoint
        if accelerating:   # the base's linear acceleration at the midpoint, as the JAX plant
            g_base = base_gravity(p, Rb, t0 + (t_lo0 + (k + 0.5) * h))
        q, qd = [s.q for s in x], [s.qd for s in x]
        if r > 1:   # multirate: linearised rigid terms (as the JAX plant)
            if k % r == 0:
                wl, wld = rigid.base_rate(t0 + (t_lo0 + (k + 0.5 * r) * h))
                g_lin = (base_gravity(p, Rb, t0 + (t_lo0 + (k + 0.5 * r) * h))
                         if accelerating else g_base)   # the group's midpoint, as JAX
                lin = rigid.linearisation(q, qd, wl, wld, g_lin)
            M, bias = rigid.linearised_terms(lin, q, qd)
        else:
            M, bias = rigid.rigid_terms(q, qd, wb, wbd, g_base)
        x, diag = zip(*drive_substep(d, x, u, tau_d, M, bias, rigid.inv, joints))
        diags.append(diag)
        if not rigid.base_still:   # base attitude R_b ← R_b exp(h ω_b), in NumPy (its
            Rb = Rb @ _so3_exp(h * np.array(wb))   # rounding accumulates over a run)
            g_base = tuple((Rb.T @ p["gravity"]).tolist())

    t_hi, t_lo = two_sum(state.t, state.t_lo, float(dt))  # compensated t ← t + dt
    q, qd, th, om, cur, q_lo, th_lo = np.array(x).T.copy()   # n records → (n,) fields
    new = state._replace(q=q, qd=qd, theta=th, omega=om, current=cur, t=t_hi,
                         base_rotation=np.array(Rb), q_lo=q_lo, theta_lo=th_lo, t_lo=t_lo)
    # Σ over the sub-steps of each joint's SubstepDiagnostics (in order, as the JAX carry)
    tot = np.array([[sum(c) for c in zip(*joint)] for joint in zip(*diags)]).T
    tau, w_abs, w_pos, e_el, e_pos, i_mean, i_sq, n_limited = tot
    info = StepInfo(tau / n_sub, w_abs, w_pos, e_el, e_pos, i_mean / n_sub, i_sq / n_sub,
                    v_sat, np.abs(voltage) > p["supply_voltage"], n_limited > 0)
    return new, info


# --------------------------------------------------------------------------- fast path (n = 2)
#
# The rigid-body side of the general path (:func:`linearisation`,
# :func:`linearised_terms`, :func:`_rnea`, :func:`_mass_derivatives`) on Python
# floats: a NumPy call on a 2-vector costs ~1 µs, a float operation ~30 ns, and the
# virtual gimbal (hil/device.py) runs a period of 10 sub-steps at 1 kHz.  3-vectors
# are tuples, 3×3 matrices row-major 9-tuples (kinematics._mm9, _mv9), per-joint
# quantities lists.  Only the 2×2 solve ties it to n = 2.  The drive sub-step is the
# general path's (components/drive_substep.py); the 2×2 inverse is rounded as
# np.linalg.inv (:func:`_inv2`) and a moving base's attitude kept in NumPy, because a
# rattling backlash amplifies an ulp per sub-step to ~1e-12 over a few hundred
# periods.  Equal to the general path up to round-off otherwise (summation order and
# FMA of the rigid-body matrix products, libm vs NumPy sin/cos of the base rate):
# tests/test_plant_twin_fast.py checks ≤ 1e-12.

_Z3 = (0.0, 0.0, 0.0)


def _add3(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub3(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scale3(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def _dot3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross3(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


class _FastPlant:
    """The rigid-body constants of ``p`` as floats, and the rigid-body side of
    :func:`step_info_two_axis` (the interface of :class:`_NumpyRigid`).

    Built per call (a few µs), so that edits of ``p`` between periods hold."""

    def __init__(self, p: Params):
        f = lambda key: p[key].tolist()
        self.n = n = p["origins"].shape[0]
        self.origins = [tuple(o) for o in f("origins")]
        self.axes = [tuple(a) for a in f("axes")]
        self.com = [tuple(c) for c in f("com")]
        self.inertia = [tuple(I) for I in np.reshape(p["inertia"], (n, 9)).tolist()]
        self.mass = f("mass")
        self.p = p
        self.base_still = not np.any(p["base_amplitude"])   # ω_b ≡ 0: exp(h ω_b) = I

    @staticmethod
    def inv(A: list) -> list:
        """(M + h D)⁻¹ of a 2×2 list of rows, :func:`_inv2`."""
        a00, a01, a10, a11 = _inv2(A[0][0], A[0][1], A[1][0], A[1][1])
        return [[a00, a01], [a10, a11]]

    def base_rate(self, t: float):
        """(ω_b, ω̇_b) 3-tuples at t, as :func:`base_rate`."""
        if self.base_still:
            return _Z3, _Z3
        wb, wbd = base_rate(self.p, t)
        return tuple(wb.tolist()), tuple(wbd.tolist())

    # ---- rigid body (loops over the links; any n)
    def geometry(self, q):
        """(P, a, pc, r, I_w) per link as :func:`_link_geometry` (forward kinematics
        T = Π Trans(o_i) Rot(axis_i, q_i))."""
        P, A, PC, Rc, IW = [], [], [], [], []
        R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        pos = _Z3
        for i in range(self.n):
            pos = _add3(pos, _mv9(R, self.origins[i]))
            R = _mm9(R, _rot9(self.axes[i], math.cos(q[i]), math.sin(q[i])))
            r = _mv9(R, self.com[i])
            P.append(pos)
            A.append(_mv9(R, self.axes[i]))
            PC.append(_add3(pos, r))
            Rc.append(r)
            IW.append(_mm9(_mm9(R, self.inertia[i]), (R[0], R[3], R[6], R[1], R[4], R[7],
                                                      R[2], R[5], R[8])))
        return P, A, PC, Rc, IW

    def jacobians(self, geom):
        """Jv[i][j] = a_j × (p_ci − P_j) (3-tuples, j ≤ i); J_ω,i[:, j] = a_j."""
        P, A, PC, _, _ = geom
        return [[_cross3(A[j], _sub3(PC[i], P[j])) for j in range(i + 1)]
                for i in range(self.n)]

    def mass_matrix(self, geom, Jv, IWa):
        """M (list of rows): Σ_i m_i J_v,iᵀ J_v,i + J_ω,iᵀ I_w,i J_ω,i, IWa[i][k] = I_w,i a_k."""
        n, A, m = self.n, geom[1], self.mass
        Mv = [[0.0] * n for _ in range(n)]
        Mw = [[0.0] * n for _ in range(n)]
        for i in range(n):
            for j in range(i + 1):
                for k in range(i + 1):
                    Mv[j][k] += m[i] * _dot3(Jv[i][j], Jv[i][k])
                    Mw[j][k] += _dot3(A[j], IWa[i][k])
        return [[Mv[j][k] + Mw[j][k] for k in range(n)] for j in range(n)]

    def rnea(self, geom, qd, wb, wbd, g_base):
        """h(q, q̇, t) (list) by :func:`_rnea` with q̈ = 0."""
        P, A, _, Rc, IW = geom
        n, m = self.n, self.mass
        w, wd = wb, wbd
        acc = (-g_base[0], -g_base[1], -g_base[2])  # gravity as upward base acceleration
        prev = _Z3
        F, Nm = [], []
        for i in range(n):
            d = _sub3(P[i], prev)
            acc = _add3(_add3(acc, _cross3(wd, d)), _cross3(w, _cross3(w, d)))
            aq = _scale3(A[i], qd[i])
            wd = _add3(wd, _cross3(w, aq))
            w = _add3(w, aq)
            r = Rc[i]
            a_c = _add3(_add3(acc, _cross3(wd, r)), _cross3(w, _cross3(w, r)))
            F.append(_scale3(a_c, m[i]))
            Nm.append(_add3(_mv9(IW[i], wd), _cross3(w, _mv9(IW[i], w))))
            prev = P[i]
        tau = [0.0] * n
        f = nm = _Z3
        for i in range(n - 1, -1, -1):
            arm = _sub3(P[i + 1], P[i]) if i + 1 < n else _Z3
            nm = _add3(_add3(_add3(Nm[i], _cross3(Rc[i], F[i])), nm), _cross3(arm, f))
            f = _add3(F[i], f)
            tau[i] = _dot3(A[i], nm)
        return tau

    def rigid_terms(self, q, qd, wb, wbd, g_base):
        """(M, h) at (q, q̇), as :func:`_rigid_body_terms`."""
        geom = self.geometry(q)
        IWa = [[_mv9(Iw, a) for a in geom[1]] for Iw in geom[4]]
        return self.mass_matrix(geom, self.jacobians(geom), IWa), \
            self.rnea(geom, qd, wb, wbd, g_base)

    def linearisation(self, q, qd, wb, wbd, g_base) -> dict:
        """:func:`linearisation` (same keys, nested lists; plus ``c0`` = c(q̇₀))."""
        n, m = self.n, self.mass
        geom = self.geometry(q)
        P, A, PC, _, IW = geom
        Jv = self.jacobians(geom)
        IWa = [[_mv9(Iw, a) for a in A] for Iw in IW]
        M = self.mass_matrix(geom, Jv, IWa)
        h = self.rnea(geom, qd, wb, wbd, g_base)
        # ∂M/∂q_k (dM[i][j][k]) and ∂Jv/∂q_k as _mass_derivatives; links i < k do not
        # move with q_k (all their terms vanish), so the loop starts at i = k.
        dM = [[[0.0] * n for _ in range(n)] for _ in range(n)]
        K = [[0.0] * n for _ in range(n)]
        for k in range(n):
            ak, Pk = A[k], P[k]
            da = [_cross3(ak, A[j]) if j > k else _Z3 for j in range(n)]
            dP = [_cross3(ak, _sub3(P[j], Pk)) if j > k else _Z3 for j in range(n)]
            S = (0.0, -ak[2], ak[1], ak[2], 0.0, -ak[0], -ak[1], ak[0], 0.0)
            for i in range(k, n):
                dpc = _cross3(ak, _sub3(PC[i], Pk))
                dJv = [_add3(_cross3(da[j], _sub3(PC[i], P[j])),
                             _cross3(A[j], _sub3(dpc, dP[j]))) for j in range(i + 1)]
                SI, IS = _mm9(S, IW[i]), _mm9(IW[i], S)
                dI = tuple(SI[e] - IS[e] for e in range(9))
                Jvi, mi, Iwa = Jv[i], m[i], IWa[i]
                Iwda = [_mv9(IW[i], da[l]) for l in range(i + 1)]
                for j in range(i + 1):
                    for l in range(i + 1):
                        dM[j][l][k] += (mi * (_dot3(dJv[j], Jvi[l]) + _dot3(Jvi[j], dJv[l]))
                                        + _dot3(da[j], Iwa[l]) + _dot3(A[j], _mv9(dI, A[l]))
                                        + _dot3(A[j], Iwda[l]))
                    # G_j = −Σ_i m_i gᵀ Jv_i[:, j]  ⇒  K_jk = −Σ_i m_i gᵀ ∂Jv_i[:, j]/∂q_k
                    K[j][k] -= mi * _dot3(g_base, dJv[j])
        E = [[[dM[i][j][k] - 0.5 * dM[j][k][i] for k in range(n)] for j in range(n)]
             for i in range(n)]
        # q̇–ω_b cross terms: B[:, k] = h(e_k) − h(0) − E[:, k, k] (RNEA, q̈ = 0)
        zero = [0.0] * n
        h0 = self.rnea(geom, zero, wb, wbd, g_base)
        B = [[0.0] * n for _ in range(n)]
        for k in range(n):
            hk = self.rnea(geom, [1.0 if j == k else 0.0 for j in range(n)], wb, wbd, g_base)
            for i in range(n):
                B[i][k] = hk[i] - h0[i] - E[i][k][k]
        qd = list(qd)
        return dict(q0=list(q), qd0=qd, mass=M, dmass=dM, bias=h, coriolis_coef=E,
                    stiffness=K, gyroscopic=B, c0=_coriolis(E, qd))

    @staticmethod
    def linearised_terms(lin: dict, q, qd):
        """(M, h) to first order about ``lin``: :func:`_linearised_terms_fast`."""
        return _linearised_terms_fast(lin, q, qd)


def _coriolis(E, v):
    """c(v)_i = Σ_jk E_ijk v_j v_k (two joints written out)."""
    v0, v1 = v
    return [((E[i][0][0] * v0 * v0 + E[i][0][1] * v0 * v1) + E[i][1][0] * v1 * v0)
            + E[i][1][1] * v1 * v1 for i in (0, 1)]


def _linearised_terms_fast(lin, q, qd):
    """(M, h) to first order about ``lin`` (:meth:`_FastPlant.linearisation`), as
    :func:`linearised_terms`: M = M₀ + ∂M/∂q d, h = h₀ + (c(q̇) − c(q̇₀))
    + B (q̇ − q̇₀) + K d, d = q − q₀ (two joints written out)."""
    (q00, q01), (v00, v01) = lin["q0"], lin["qd0"]
    d0, d1 = q[0] - q00, q[1] - q01
    e0, e1 = qd[0] - v00, qd[1] - v01
    M0, dM, B, K, h0 = lin["mass"], lin["dmass"], lin["gyroscopic"], lin["stiffness"], lin["bias"]
    M = [[M0[i][j] + (dM[i][j][0] * d0 + dM[i][j][1] * d1) for j in (0, 1)] for i in (0, 1)]
    c, c0 = _coriolis(lin["coriolis_coef"], qd), lin["c0"]
    h = [((h0[i] + (c[i] - c0[i])) + (B[i][0] * e0 + B[i][1] * e1)) + (K[i][0] * d0 + K[i][1] * d1)
         for i in (0, 1)]
    return M, h


def _fma(a: float, b: float, c: float) -> float:
    """a·b + c rounded once (fused multiply-add): the exact product as p + e (Dekker's
    TwoProduct, Veltkamp split), then the correctly rounded sum ``math.fsum``."""
    p = a * b
    t = 134217729.0 * a   # 2^27 + 1
    ah = t - (t - a)
    al = a - ah
    t = 134217729.0 * b
    bh = t - (t - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return math.fsum((p, e, c))


def _inv2(a00: float, a01: float, a10: float, a11: float):
    """(A00, A01, A10, A11) of the inverse of [[a00, a01], [a10, a11]], computed as
    ``np.linalg.inv`` does: LAPACK gesv of A X = I, i.e. LU with partial pivoting
    (reciprocal pivots, as OpenBLAS's getf2) and the two triangular solves (reciprocal
    diagonal, fused multiply-add update, as its trsm kernels).  Same rounding, so the
    closed loop follows the general path to ~1e-14, where the textbook adj(A)/det(A)
    differs by an ulp per sub-step and the backlash rattle grows that to ~1e-12 over
    300 periods.  (Bit for bit with the Haswell/AVX-512 OpenBLAS kernels this was
    checked on; elsewhere the usual ulp-level agreement.)"""
    swap = abs(a10) > abs(a00)       # partial pivoting: row 1 first
    if swap:
        a00, a01, a10, a11 = a10, a11, a00, a01
    r0 = 1.0 / a00                   # L = [[1, 0], [l, 1]], U = [[a00, a01], [0, u11]]
    l = a10 * r0
    u11 = a11 - l * a01
    r1 = 1.0 / u11
    x1 = -l * r1                     # right-hand side (1, 0): L y = (1, −l), U x = y
    x0 = _fma(-a01, x1, 1.0) * r0
    z1 = r1                          # right-hand side (0, 1): y = (0, 1)
    z0 = (-a01 * z1) * r0
    if swap:                         # P I: the columns of I swapped
        return z0, x0, z1, x1
    return x0, z0, x1, z1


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
    spring = np.sum(DT.backlash_energy(s.theta / p["gear_ratio"] - s.q, p["backlash_width"],
                                       p["backlash_stiffness"], np))
    return float(t_links + v_links + 0.5 * np.sum(p["rotor_inertia"] * s.omega ** 2) + spring)


def encoder_reading(p: Params, s: PlantState, rng: np.random.Generator | None = None):
    """(counts (n,), inferred load angle (n,) rad, mid-count reconstruction as the
    simulator: components/sensors.py); noise only with ``rng``."""
    on_motor = p["encoder_on_motor"] > 0.5
    shaft = np.where(on_motor, s.theta, s.q)
    ecc = p.get("encoder_eccentricity")
    if ecc is not None and np.any(ecc):   # once-per-turn nonlinearity, as the simulator
        shaft = _sensors.eccentric_shaft(shaft, ecc, np)
    normals = None if rng is None else rng.standard_normal(shaft.shape)
    counts = _sensors.encoder_counts(shaft, p["encoder_counts_per_rev"],
                                     p["encoder_noise_counts"], normals, np)
    angle = _sensors.counts_to_angle(counts, p["encoder_counts_per_rev"],
                                     np.where(on_motor, p["gear_ratio"], 1.0), np)
    return counts.astype(np.int64), angle
