"""Drive train of one joint: DC motor, gearhead, backlash, friction (elementwise), once
for NumPy and ``jax.numpy`` (the namespace from ``xp`` or the inputs).

Every function acts elementwise on (n,) per-joint arrays.  Conventions:
θ motor shaft angle (rad at the motor), ω = θ̇; q load (joint) angle; N gear
ratio (motor turns per load turn); δ = θ/N − q the gear-output-to-load
wind-up, δ̇ = ω/N − q̇.

    L di/dt = V − R i − k_e ω          (armature circuit)
    τ_m = k_t i                         (motor torque)
    J_m θ̈ = τ_m − τ_gear − τ_fm(ω)     (rotor; J_m seen at the motor shaft,
                                         i.e. N² J_m reflected to the load)
    τ_c = backlash contact torque on the load (components/backlash.py, implicit
    midpoint), τ_gear = τ_c/N · η^(−s)
    s = sign(τ_c · ω): +1 motor drives (it must supply τ_c/(N η), so the
    load sees N η τ_m), −1 load back-drives (the motor receives η τ_c/N);
    either way the gear dissipates, never creates, energy (see
    :func:`gear_loss_split` for how the switch is integrated).
"""
from __future__ import annotations

from .xp import is_zero, namespace, resolve, static_flag

__all__ = ["smooth_sign", "rl_coefficients", "rl_step", "backlash_deadzone", "backlash_energy",
           "gear_loss_split", "friction_level", "friction_torque", "friction_damping",
           "coulomb_step", "coulomb_step_components", "parasitic_torque"]


def _known_flag(x):
    """:func:`~.xp.static_flag`, answered at once for a Python number or bool: the NumPy
    twin calls these laws per joint and sub-step on floats (drive_substep.FLOAT_XP),
    where the array round trip would cost more than the law."""
    if x is True or x is False:
        return x
    if isinstance(x, (int, float)):
        return bool(x > 0.5)
    return static_flag(x)


def _known_zero(x) -> bool:
    """:func:`~.xp.is_zero`, answered at once for a Python number (as :func:`_known_flag`)."""
    if type(x) is float:
        return x == 0.0
    if isinstance(x, (bool, int, float)):
        return bool(x == 0)
    return is_zero(x)


def smooth_sign(x, width, smooth, xp=None):
    """sgn(x), or tanh(x/width) where ``smooth`` is true (1.0)."""
    xp = resolve(xp, x, width)
    return xp.where(smooth > 0.5, xp.tanh(x / width), xp.sign(x))


def _tanh_over_x(x, xp=None):
    """tanh(x)/x, 1 at x = 0 (series below |x| < 1e-3), safe for gradients."""
    xp = xp or namespace(x)
    small = xp.abs(x) < 1e-3
    xs = xp.where(small, 1.0, x)
    return xp.where(small, 1.0 - x * x / 3.0, xp.tanh(xs) / xs)


def rl_coefficients(resistance, inductance, h, xp=None):
    """(e^{−a}, (1 − e^{−a})/a), a = hR/L: the constants of :func:`rl_step` for a
    sub-step h (s); series 1 − a/2 below a = 1e-6."""
    xp = resolve(xp, h, resistance, inductance)
    a = h * resistance / inductance
    frac = xp.where(a > 1e-6, -xp.expm1(-a) / xp.where(a > 1e-6, a, 1.0), 1.0 - 0.5 * a)
    return xp.exp(-a), frac


def rl_step(i, v_drive, resistance, decay, frac):
    """Exact step of L di/dt = v_drive − R i, v_drive held, with (decay, frac) from
    :func:`rl_coefficients`:  i(h) = i_ss + (i − i_ss)·e^{−a}, i_ss = v_drive/R;
    mean over the step ī = i_ss + (i − i_ss)(1 − e^{−a})/a.  Unconditionally
    stable however small L/R (≈ 32 µs for the 2232U012S) is against h.
    Returns (i(h), ī) in A."""
    i_ss = v_drive / resistance
    return i_ss + (i - i_ss) * decay, i_ss + (i - i_ss) * frac


def backlash_deadzone(delta, width, xp=None):
    """Penetration beyond the free play: δ − clip(δ, −b/2, b/2) (rad, load side)."""
    xp = resolve(xp, delta, width)
    half = 0.5 * width
    return delta - xp.clip(delta, -half, half)


def backlash_energy(delta, width, stiffness, xp=None):
    """Elastic energy of the contact (J): ½ k (δ ∓ b/2)² in contact, 0 in the gap."""
    xp = resolve(xp, delta, width)
    pen = backlash_deadzone(delta, width, xp)
    return 0.5 * stiffness * pen * pen


def gear_loss_split(efficiency):
    """(a, b) with η^(−s) = a + b·s: a = (η + 1/η)/2, b = (1/η − η)/2 ≥ 0.

    So τ_gear = τ_c/N·η^(−s) = a·τ_c/N + b·|τ_c|/N·sgn(ω): a reversible part
    and a Coulomb-like part of level b|τ_c|/N on the motor shaft, which the
    sub-step treats implicitly like friction (stiction at ω = 0 when the motor
    torque lies between the back-driven and the driving value, the Filippov
    solution, instead of chattering between η and 1/η).  Total gear loss
    (a − 1)τ_cω/N + b|τ_cω|/N ≥ 0 since a − 1 ≤ b.
    """
    return 0.5 * (efficiency + 1.0 / efficiency), 0.5 * (1.0 / efficiency - efficiency)


def friction_level(v, coulomb, stribeck, stribeck_velocity, xp=None):
    """|Coulomb + Stribeck| friction level (N m) at speed v: τ_C + τ_S e^{−(v/v_S)²}."""
    xp = xp or namespace(v, coulomb, stribeck)
    if _known_zero(stribeck):  # known-zero Stribeck term (static.py): same values, no exp
        return coulomb + xp.zeros_like(v)
    return coulomb + stribeck * xp.exp(-xp.square(v / stribeck_velocity))


def friction_torque(v, viscous, coulomb, stribeck, stribeck_velocity, smooth, width,
                    xp=None):
    """τ_f(v) = b v + [τ_C + τ_S e^{−(v/v_S)²}]·sgn(v) (N m), opposing v."""
    xp = resolve(xp, v, viscous, coulomb)
    return viscous * v + friction_level(v, coulomb, stribeck, stribeck_velocity, xp) * \
        smooth_sign(v, width, smooth, xp)


def friction_damping(v, viscous, coulomb, stribeck, stribeck_velocity, smooth, width,
                     xp=None):
    """Secant damping d = τ_f(v)/v ≥ 0 (N m s/rad) for a semi-implicit friction step.

    Viscous part always; in smooth mode also the tanh Coulomb/Stribeck part
    (bounded by level/width, so the step (M + h·D) v⁺ = … stays stable).  In
    hard mode the Coulomb/Stribeck part is handled by :func:`coulomb_step` (set-valued).
    A known mode (a Python bool, or a flag known at trace time) selects its term alone.
    """
    xp = xp or namespace(v, viscous, coulomb, width)
    mode = _known_flag(smooth)
    if mode is False:
        return viscous + xp.zeros_like(v)
    level = friction_level(v, coulomb, stribeck, stribeck_velocity, xp)
    smooth_part = level * _tanh_over_x(v / width, xp) / width
    if mode is True:
        return viscous + smooth_part
    return viscous + xp.where(smooth > 0.5, smooth_part, 0.0)


def coulomb_step(v_trial, level, h, mobility, smooth, xp=None):
    """Implicit (set-valued) Coulomb friction, hard mode, independent joints: the
    velocity after it.

    Backward Euler of m v̇ = F − τ_F sgn(v): with v* the velocity without it and
    μ = ``mobility`` (v change per unit impulse), a joint whose friction impulse
    h τ_F can stop it, |v*| ≤ μ h τ_F, sticks at exactly 0 (stiction, no chatter
    through zero); the others get the impulse −sgn(v*) h τ_F.  In smooth mode, v*
    unchanged.  Coupled joints: :func:`coulomb_step_components`.
    """
    xp = xp or namespace(v_trial, level, mobility)
    mode = _known_flag(smooth)
    if mode is True:
        return v_trial
    stick = xp.abs(v_trial) <= mobility * h * level
    impulse = xp.where(stick, -v_trial / mobility, -xp.sign(v_trial) * h * level)
    v = xp.where(stick, 0.0, v_trial + mobility * impulse)
    return v if mode is False else xp.where(smooth > 0.5, v_trial, v)


def coulomb_step_components(v_trial: list, level: list, h, coupling: list, smooth,
                            xp=None) -> list:
    """:func:`coulomb_step` for n coupled joints given as component lists (v_trial[i],
    level[i] arrays): ``coupling[i][j]`` maps impulses to velocity changes (the
    inverse of the (damped) inertia; the mobility μ is its diagonal); its
    off-diagonal part is applied once (one Jacobi sweep)."""
    xp = xp or namespace(*v_trial, *level)
    n = len(v_trial)
    mode = _known_flag(smooth)
    if mode is True:
        return list(v_trial)
    mob = [coupling[i][i] for i in range(n)]
    stick = [xp.abs(v_trial[i]) <= mob[i] * h * level[i] for i in range(n)]
    imp = [xp.where(stick[i], -v_trial[i] / mob[i], -xp.sign(v_trial[i]) * h * level[i])
           for i in range(n)]
    out = []
    for i in range(n):
        v = v_trial[i] + sum(coupling[i][j] * imp[j] for j in range(n))
        v = xp.where(stick[i], 0.0, v)
        out.append(v if mode is False else xp.where(smooth > 0.5, v_trial[i], v))
    return out


def parasitic_torque(q, theta, cable_stiffness, cogging_amplitude, cogging_periods,
                     gear_ratio, xp=None):
    """(n,) N m on the load side from the cable harness's spring, −k_c q (about the
    power-on pose), and the motor's cogging, −N A sin(p θ) (A at the motor shaft, p cycles
    per motor turn, felt at the load through the gear ratio N); terms known to be 0 at
    trace time are skipped (the config leaves them out)."""
    xp = resolve(xp, q, theta)
    tau = xp.zeros_like(q)
    if not is_zero(cable_stiffness):
        tau = tau - cable_stiffness * q
    if not is_zero(cogging_amplitude):
        tau = tau - gear_ratio * cogging_amplitude * xp.sin(cogging_periods * theta)
    return tau
