"""One sub-step of the drive trains against the rigid load, in named stages, once for
the JAX plant (model/plant.py) and both paths of the NumPy twin (twin/plant.py).

    motor_current → friction → free motion (rotor, load) → contact (with the rotor's
        stick/slip) → the load's stick/slip → integrate

(steps 2–6 of model/plant.py's module docstring; :func:`drive_substep` runs them).
The rigid body enters through its terms for the sub-step, passed in by the caller:
M(q) and h(q, q̇, t) (exact, or continued to first order over a group of sub-steps)
and the inverse routine for the small matrix M + h D.  The base attitude and the
period's bookkeeping stay with the callers.

Most stages are elementwise over the joints, like the laws they call
(components/drivetrain.py, components/backlash.py): they take *records* (NamedTuples
of per-joint values) and return one.  A *joint layout* decides how they run:
:class:`JointArrays` calls a stage once with records of (…, n) arrays (the JAX plant),
:class:`JointFloats` once per joint with records of Python floats (the twin, on
:data:`FLOAT_XP`: a NumPy call on a 2-vector costs ~1 µs, a float operation ~30 ns).
The coupled stages (the n×n inverse, the impulses through it, the coupled Coulomb
step) work on component lists (``components``/``join``).  In the JAX plant every
operation keeps the shape it had when the sub-step was written there (an (n,) vector
or a component): a per-component rewrite of the vector parts, the same operations on
the same values, moved the motor speed by an ulp inside the sub-step scan (not in a
lone jitted sub-step; presumably XLA simplifies products of known scalar and vector
constants differently); this way the results stay bit for bit.

Static switches are decided once per period (:func:`drive_params`): the friction mode
is True/False when known (the twin; JAX with the model compiled in) and the terms it
switches off are skipped, or the traced 0/1 flag (both terms kept, ``where``).
JAX-free.
"""
from __future__ import annotations

import builtins
import math
from operator import attrgetter, mul
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

from .backlash import contact_midpoint, contact_torque
from .drivetrain import (coulomb_step, coulomb_step_components, friction_damping,
                         friction_level, gear_loss_split, rl_coefficients, rl_step)
from .xp import static_flag

__all__ = ["FLOAT_XP", "Contact", "DriveParams", "DriveState", "FreeMotion", "JointArrays",
           "JointFloats", "SubstepDiagnostics", "contact", "drive_params", "drive_substep",
           "free_motion", "friction", "integrate", "load_free", "load_stick_slip",
           "motor_current", "rotor_free", "rotor_stick_slip", "two_sum"]


# --------------------------------------------------------------------------- floats

def _sign(x: float) -> float:
    """np.sign for a float (±0.0 and NaN kept)."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else x)


class _FloatNamespace:
    """The array functions the drive-train and contact laws use, for Python floats: a
    NumPy call on a 2-vector costs ~1 µs, a float operation ~30 ns, and the twin runs
    the sub-steps per joint (the 1 kHz virtual gimbal, the sim benchmark's baseline).
    ``where`` takes both values already computed, as the array form does."""

    where = staticmethod(lambda cond, a, b: a if cond else b)
    maximum = staticmethod(builtins.max)
    minimum = staticmethod(builtins.min)
    clip = staticmethod(lambda x, lo, hi: builtins.min(builtins.max(x, lo), hi))
    abs = staticmethod(builtins.abs)
    sign = staticmethod(_sign)
    square = staticmethod(lambda x: x * x)
    zeros_like = staticmethod(lambda x: 0.0)
    exp = staticmethod(math.exp)
    expm1 = staticmethod(math.expm1)
    tanh = staticmethod(math.tanh)


FLOAT_XP = _FloatNamespace()


def two_sum(hi, lo, inc):
    """Compensated hi + lo + inc → (hi', lo') with hi' + lo' exact (TwoSum, Knuth,
    *TAOCP* vol. 2 §4.2.2): the running sums q, θ, t of the plant (model/plant.py
    ``PlantState``)."""
    b = lo + inc
    s = hi + b
    bb = s - hi
    return s, (hi - (s - bb)) + (b - bb)


# --------------------------------------------------------------------------- joint layouts

class JointArrays:
    """Records of (…, n) arrays of namespace ``xp`` (the JAX plant): an elementwise stage
    runs once on all joints; ``components`` gives ``v[..., j]`` of a field."""

    def __init__(self, xp, n: int):
        self.xp, self.n = xp, n

    @staticmethod
    def map(stage: Callable, *records):
        return stage(*records)

    def components(self, records, field: Callable) -> list:
        v = field(records)
        return [v[..., j] for j in range(self.n)]

    def split(self, v) -> list:
        return [v[..., j] for j in range(self.n)]

    def join(self, components: list):
        return self.xp.stack(components, axis=-1)

    @staticmethod
    def common(d):
        """The record holding the joint-independent fields (h, smooth, width, xp)."""
        return d

    def params(self, per_joint: list, smooth, width, h) -> "DriveParams":
        """One record of the (n,) arrays; the friction mode True/False when known at
        trace time, else the traced flag."""
        known = static_flag(smooth)
        return DriveParams(*per_joint, smooth if known is None else known, width, h, self.n,
                           self.xp)


def _floats(a, n: int) -> list:
    """(n,) float64 values of ``a`` as Python floats (a scalar broadcast)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.shape == (n,):
        return a.tolist()
    return np.broadcast_to(np.asarray(a, np.float64), (n,)).tolist()


class JointFloats:
    """Lists of n records of Python floats, one per joint (the twin): an elementwise
    stage runs per joint (on :data:`FLOAT_XP`); ``components`` lists a field."""

    xp = FLOAT_XP

    def __init__(self, n: int):
        self.n = n

    @staticmethod
    def map(stage: Callable, *records) -> list:
        return list(map(stage, *records))

    @staticmethod
    def components(records: list, field: Callable) -> list:
        return list(map(field, records))

    @staticmethod
    def split(v: list) -> list:
        return v

    @staticmethod
    def join(components: list) -> list:
        return components

    @staticmethod
    def common(d: list):
        return d[0]

    def params(self, per_joint: list, smooth, width, h) -> list:
        """n records of floats, one per joint."""
        n = self.n
        common = (float(smooth) > 0.5, float(width), float(h), n, FLOAT_XP)
        return [DriveParams(*vals, *common) for vals in zip(*(_floats(a, n) for a in per_joint))]


# --------------------------------------------------------------------------- data

# Per-joint (n,) constants the sub-step reads (PlantModel fields, twin dict keys).
_JOINT = ("resistance", "back_emf", "current_limit", "torque_constant", "rotor_inertia",
          "motor_coulomb", "gear_ratio", "backlash_width", "backlash_stiffness",
          "backlash_damping", "viscous", "coulomb", "stribeck", "stribeck_velocity")


class DriveParams(NamedTuple):
    """The drive-train constants of one control period for one joint (floats) or all
    (arrays): resistance (Ω), back_emf (V s/rad), current_limit (A), torque_constant
    (N m/A), rotor_inertia (kg m², motor shaft), motor_coulomb (N m, motor shaft),
    gear_ratio N, backlash_width (rad total, load), backlash_stiffness (N m/rad),
    backlash_damping (N m s/rad), viscous (N m s/rad), coulomb, stribeck (N m),
    stribeck_velocity (rad/s): as ``PlantModel``."""

    resistance: Any
    back_emf: Any
    current_limit: Any
    torque_constant: Any
    rotor_inertia: Any
    motor_coulomb: Any
    gear_ratio: Any
    backlash_width: Any
    backlash_stiffness: Any
    backlash_damping: Any
    viscous: Any
    coulomb: Any
    stribeck: Any
    stribeck_velocity: Any
    decay: Any        # e^{−hR/L} (drivetrain.rl_coefficients)
    frac: Any         # (1 − e^{−a})/a, the sub-step mean of the decaying part
    a_rev: Any        # gear-loss split η^(−s) = a + b·s (drivetrain.gear_loss_split)
    b_loss: Any
    inv_ratio: Any    # 1/N
    smooth: Any       # friction mode: True (tanh) / False (sign) when known, else the 0/1 flag
    width: Any        # tanh width, rad/s at the load
    h: Any            # the sub-step, s
    n_joints: int     # n
    xp: Any           # the namespace of the values (the layout's)


def drive_params(src: Mapping, h, joints):
    """:class:`DriveParams` for sub-steps of h (s) from ``src``: name → (n,) array
    (``vars(PlantModel)``, or the twin's dict).  The per-period constants are computed
    on the (n,) arrays (their namespace), then put in the form of ``joints``: one
    record of arrays, or a list of n records of floats."""
    decay, frac = rl_coefficients(src["resistance"], src["inductance"], h)
    a_rev, b_loss = gear_loss_split(src["efficiency"])
    per_joint = [src[k] for k in _JOINT] + [decay, frac, a_rev, b_loss, 1.0 / src["gear_ratio"]]
    return joints.params(per_joint, src["friction_smooth"], src["friction_width"], h)


class DriveState(NamedTuple):
    """The drive's part of ``PlantState`` for one joint (floats) or all (arrays): q, qd
    (rad, rad/s load), theta, omega (rad, rad/s motor shaft), current (A), q_lo,
    theta_lo (the low parts of the compensated sums, :func:`two_sum`)."""

    q: Any
    qd: Any
    theta: Any
    omega: Any
    current: Any
    q_lo: Any
    theta_lo: Any


class SubstepDiagnostics(NamedTuple):
    """One sub-step, per joint (the callers sum them into ``StepInfo``)."""

    tau_drive: Any    # τ̄ N m, mean contact torque on the load
    work_abs: Any     # J, |τ̄ q̇⁺| h
    work_pos: Any     # J, max(τ̄ q̇⁺, 0) h
    elec: Any         # J, V ī h at the terminals
    elec_pos: Any     # J, max(V ī, 0) h
    current: Any      # ī A
    current_sq: Any   # ī² A²
    limited: Any      # bool, the current limit acted


# --------------------------------------------------------------------------- stages
# Elementwise stages take records (one joint, or all) and plain per-joint values; the
# coupled ones take ``joints`` and work on component lists (a field of the records:
# ``joints.components(records, _field)``).

_load, _qd, _impulse, _level = (attrgetter(f) for f in ("load", "qd", "impulse", "level"))

def motor_current(d: DriveParams, x: DriveState, voltage):
    """Armature (model/plant.py step 2): the exact step of L di/dt = V − R i − k_e ω,
    ω frozen (drivetrain.rl_step), then the driver's limit |i| ≤ i_max; while it
    limits, the terminal voltage is the one that holds i there, R i + k_e ω.
    voltage: V after the driver's saturation.
    Returns (i(h) A, ī A, V_term V, limited bool)."""
    xp, om, R, ke, lim = d.xp, x.omega, d.resistance, d.back_emf, d.current_limit
    i_new, i_mean = rl_step(x.current, voltage - ke * om, R, d.decay, d.frac)
    limited = xp.abs(i_new) > lim
    i_new = xp.clip(i_new, -lim, lim)
    return (i_new, xp.clip(i_mean, -lim, lim), xp.where(limited, R * i_new + ke * om, voltage),
            limited)


def friction(d: DriveParams, x: DriveState):
    """Friction at the start-of-step speeds (model/plant.py steps 3 and 5): the load's
    secant damping D (viscous + smooth Coulomb/Stribeck part); the motor's D_m (smooth
    Coulomb part, level τ_m0 + b|τ_c|/N with the gear loss, drivetrain.gear_loss_split,
    at the start-of-step contact torque τ_c(δ, δ̇), backlash.contact_torque); the load's
    Coulomb level τ_C + τ_S e^{−(q̇/v_S)²} for the set-valued step of hard mode
    (:func:`load_stick_slip`).
    Returns (D, D_m N m s/rad, the wind-up δ = θ/N − q rad, level N m)."""
    xp, qd, om, inv_n = d.xp, x.qd, x.omega, d.inv_ratio
    D = friction_damping(qd, d.viscous, d.coulomb, d.stribeck, d.stribeck_velocity, d.smooth,
                         d.width, xp)
    delta = x.theta * inv_n - x.q
    if d.smooth is False:   # known hard mode: no secant on the motor, τ_c unused
        tau_c0 = 0.0
    else:
        tau_c0 = contact_torque(delta, om * inv_n - qd, d.backlash_width, d.backlash_stiffness,
                                d.backlash_damping, xp)
    Dm = friction_damping(om, 0.0, d.motor_coulomb + d.b_loss * xp.abs(tau_c0) * inv_n, 0.0,
                          1.0, d.smooth, d.width * d.gear_ratio, xp)
    return D, Dm, delta, friction_level(qd, d.coulomb, d.stribeck, d.stribeck_velocity, xp)


def rotor_free(d: DriveParams, x: DriveState, tau_d, i_mean, D, Dm):
    """Free of the contact (model/plant.py step 3): the rotor J_m ω̇ = k_t ī − D_m ω,
    semi-implicit, and the load's impulse h (τ_d − D q̇) of :func:`load_free`.
    Returns (1/(J_m + h D_m), ω* rad/s, impulse N m s)."""
    om, h = x.omega, d.h
    inv_jh = 1.0 / (d.rotor_inertia + h * Dm)
    return inv_jh, om + h * (d.torque_constant * i_mean - Dm * om) * inv_jh, h * (tau_d - D * x.qd)


class FreeMotion(NamedTuple):
    """The start of the sub-step (:func:`motor_current`, :func:`friction`,
    :func:`rotor_free`)."""

    current: Any    # i(h) A, within the driver's limit
    mean: Any       # ī A, mean over the sub-step (limited)
    v_term: Any     # V at the terminals
    limited: Any    # bool, |i(h)| beyond the limit
    load: Any       # D N m s/rad, load secant damping
    motor: Any      # D_m N m s/rad, motor secant damping (0 in hard mode)
    delta: Any      # δ rad, wind-up at the start
    level: Any      # N m, the load's Coulomb level
    inv_jh: Any     # 1/(J_m + h D_m)
    w_free: Any     # ω* rad/s, motor speed without the contact
    impulse: Any    # h (τ_d − D q̇) N m s


def free_motion(d: DriveParams, x: DriveState, voltage, tau_d) -> FreeMotion:
    """:func:`motor_current`, :func:`friction`, :func:`rotor_free`: → :class:`FreeMotion`."""
    arm = motor_current(d, x, voltage)
    fr = friction(d, x)
    return FreeMotion._make(arm + fr + rotor_free(d, x, tau_d, arm[1], fr[0], fr[1]))


def load_free(d: DriveParams, x, fm, M: list, bias: list, inv: Callable, joints):
    """The load free of the contact, coupled (model/plant.py step 3): semi-implicit
    Euler (M + h D) q̇* = M q̇ + h (τ_d − h_bias − D q̇).  M: rows of components
    (N m s²/rad), bias h(q, q̇, t) (N m) components, inv the inverse of an n×n matrix
    of components; d the joint-independent record.  Returns (A = (M + h D)⁻¹ rows of
    components, q̇* per joint rad/s)."""
    n, h = d.n_joints, d.h
    Dc, qd = joints.components(fm, _load), joints.components(x, _qd)
    A = inv([[M[a][b] + (h * Dc[a] if a == b else 0.0) for b in range(n)] for a in range(n)])
    rhs = joints.components(fm, _impulse)
    rhs = [rhs[a] - h * bias[a] for a in range(n)]
    return A, joints.join([qd[a] + sum(map(mul, A[a], rhs)) for a in range(n)])


def rotor_stick_slip(d: DriveParams, fm: FreeMotion, tau):
    """ω⁺ (model/plant.py step 5): the contact's reaction −a h τ̄/N, then the implicit
    Coulomb step (drivetrain.coulomb_step, hard mode) at the level τ_m0 + b|τ̄|/N: the
    gear efficiency's switch η^(−s) as load-dependent friction."""
    inv_n, ij, h = d.inv_ratio, fm.inv_jh, d.h
    level_m = d.motor_coulomb + d.b_loss * d.xp.abs(tau) * inv_n
    w_star = fm.w_free - h * d.a_rev * tau * inv_n * ij
    return coulomb_step(w_star, level_m, h, ij, d.smooth, d.xp)


class Contact(NamedTuple):
    torque: Any     # τ̄ N m, mean contact torque on the load over the sub-step
    impulse: Any    # h τ̄ N m s
    motor: Any      # ω⁺ rad/s: after the contact's reaction and the rotor's Coulomb step


def contact(d: DriveParams, x: DriveState, fm: FreeMotion, v_free, a_diag) -> Contact:
    """Backlash contact, implicit midpoint (backlash.contact_midpoint, (B1)–(B3)): the
    relative mobility μ = a/(N² (J_m + h D_m)) + A_jj (a_diag), the free path
    s = h ((ω + ω*)/(2N) − q̇*) (v_free q̇*); then the rotor's share
    (:func:`rotor_stick_slip`)."""
    inv_n, h = d.inv_ratio, d.h
    mobility = d.a_rev * fm.inv_jh * inv_n * inv_n + a_diag
    s_free = h * (0.5 * (x.omega + fm.w_free) * inv_n - v_free)
    tau = contact_midpoint(fm.delta, s_free, mobility, d.backlash_width, d.backlash_stiffness,
                           d.backlash_damping, h, d.xp)
    return Contact(tau, h * tau, rotor_stick_slip(d, fm, tau))


def load_stick_slip(d: DriveParams, fm, A: list, v_free, con, joints):
    """The load after the contact impulses h τ̄ (all joints through A) and the implicit
    Coulomb impulses (model/plant.py steps 4–5; drivetrain.coulomb_step_components,
    hard mode, at the start-of-step level), coupled; d the joint-independent record.
    Returns (q̇⁺ per joint rad/s, the contact's kick Δq̇_c per joint rad/s)."""
    n = d.n_joints
    imp = joints.components(con, _impulse)
    kick = [sum(map(mul, A[a], imp)) for a in range(n)]
    vc = joints.split(v_free)
    v_star = [vc[a] + kick[a] for a in range(n)]
    if d.smooth is True:   # smooth friction: all in the secant damping, no impulse
        return joints.join(v_star), joints.join(kick)
    qd_new = coulomb_step_components(v_star, joints.components(fm, _level), d.h, A, d.smooth,
                                     d.xp)
    return joints.join(qd_new), joints.join(kick)


def integrate(d: DriveParams, x: DriveState, fm: FreeMotion, con: Contact, qd_new, kick):
    """Positions (model/plant.py step 6): load q⁺ = q + h (q̇⁺ − Δq̇_c/2) (symplectic
    Euler, the contact's kick at its midpoint), rotor θ⁺ = θ + h (ω + ω⁺)/2
    (trapezoidal): the contact's path of the midpoint rule, backlash (B1); as
    compensated sums (:func:`two_sum`).  → (:class:`DriveState`,
    :class:`SubstepDiagnostics`)."""
    xp, h, om_new, i_mean = d.xp, d.h, con.motor, fm.mean
    q, q_lo = two_sum(x.q, x.q_lo, h * (qd_new - 0.5 * kick))
    th, th_lo = two_sum(x.theta, x.theta_lo, 0.5 * h * (x.omega + om_new))
    p_mech = con.torque * qd_new
    p_elec = fm.v_term * i_mean
    return (DriveState(q, qd_new, th, om_new, fm.current, q_lo, th_lo),
            SubstepDiagnostics(con.torque, xp.abs(p_mech) * h, xp.maximum(p_mech, 0.0) * h,
                               p_elec * h, xp.maximum(p_elec, 0.0) * h, i_mean, i_mean * i_mean,
                               fm.limited))


def drive_substep(d, x, voltage, tau_d, M: list, bias: list, inv: Callable, joints):
    """One sub-step of length h: motor current → friction → free motion (rotor, load) →
    contact (and the rotor's stick/slip) → the load's stick/slip → integrate.

    d, x: :class:`DriveParams` and :class:`DriveState` in the layout's form (a record
    of arrays, or a list of per-joint records); voltage (V, saturated) and tau_d (N m,
    load side) per joint, held; M, bias the rigid-body terms of this sub-step and inv
    the inverse (:func:`load_free`); joints the layout (:class:`JointArrays`,
    :class:`JointFloats`).  Returns (state, :class:`SubstepDiagnostics`) in the same
    form (floats: a list of (state, diagnostics) per joint)."""
    c = joints.common(d)
    fm = joints.map(free_motion, d, x, voltage, tau_d)
    A, v_free = load_free(c, x, fm, M, bias, inv, joints)
    con = joints.map(contact, d, x, fm, v_free, joints.join([A[a][a] for a in range(c.n_joints)]))
    qd_new, kick = load_stick_slip(c, fm, A, v_free, con, joints)
    return joints.map(integrate, d, x, fm, con, qd_new, kick)
