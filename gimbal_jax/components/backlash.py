"""Backlash contact of a gear stage, solved implicitly (implicit midpoint), once for
NumPy, ``jax.numpy`` and Python floats (``xp`` = drive_substep.FLOAT_XP).

The gear output (rotor angle θ/N seen at the load) and the load q are joined by a
unilateral compliant contact across a free play of total width b: with the
wind-up δ = θ/N − q and e = b/2,

    τ_c(δ, δ̇) = max(0, k (δ − e) + c δ̇)   for δ > e       (upper flank)
              = min(0, k (δ + e) + c δ̇)   for δ < −e      (lower flank)
              = 0                           in the gap |δ| ≤ e,

bilateral k δ + c δ̇ when b = 0 (no free play).  A tooth pushes, never pulls.

Why implicit.  The contact mode of the reflected rotor, ω_c = √(k μ) with μ the
relative mobility, sits near 100 Hz with the data-sheet rotor and at several kHz
for a light rotor or a stiff mesh.  The old explicit penalty spring (force from
the start-of-step state, symplectic Euler) took each impact a sub-step late and
its energy exchange moved with the step size; the figures did not converge.

Scheme (one sub-step of length h, per joint).  The contact impulse P = h τ̄
changes the rotor's speed (seen at the load) by −μ_r P and the load's by +μ_l P
(μ_r = a/(N² J_m'), μ_l = (M + hD)⁻¹_jj, the mobilities per unit impulse).  The
plant advances the rotor angle with the mean of its old and new speeds
(trapezoidal) and the load with its new speed less half the contact's kick
(symplectic Euler for the rigid-body forces, which keeps that scheme
energy-consistent, the kick at its midpoint), so the relative path over the
sub-step is that of the midpoint rule, linear in τ̄:

    s = δ⁺ − δ = s_free − β τ̄,   β = h² (μ_r + μ_l)/2 = h² μ / 2            (B1)
    s_free = h ((ω + ω*)/(2N) − q̇*)   (ω*, q̇* the speeds without the contact)
    τ̄ = τ_c(δ + s/2, s/h)        (force at the midpoint of the path)          (B2)

For a linear spring–damper this is the implicit midpoint rule: A-stable, second
order, no numerical dissipation of the spring's energy whatever h·ω_c (the
explicit scheme needs h·ω_c < 2).  τ_c is piecewise linear and the right-hand side
of (B1)–(B2) is monotone in s, so the root is found in closed form by its region:

  * free:    τ_c(δ + s_free/2, s_free/h) = 0 (in the gap, or separating faster
             than the damper can pull) → s = s_free, τ̄ = 0;
  * flank:   τ̄ = (k (δ ∓ e) + κ s_free) / (1 + κ β),  κ = k/2 + c/h          (B3)
             valid while the midpoint δ + s/2 stays beyond the flank;
  * grazing: otherwise the midpoint stops on the flank, s = 2(±e − δ),
             τ̄ = (s_free − s)/β (the damper's jump at first touch).

Ref.: implicit midpoint rule for stiff mechanical contact, e.g. Hairer, Lubich &
Wanner, *Geometric Numerical Integration* (2006), §VI.3, and Acary & Brogliato,
*Numerical Methods for Nonsmooth Dynamical Systems* (2008), ch. 10 (compliant
contact within event-capturing schemes).
"""
from __future__ import annotations

from .xp import namespace

__all__ = ["contact_torque", "contact_midpoint"]


def contact_torque(delta, delta_dot, width, stiffness, damping, xp=None):
    """τ_c(δ, δ̇) (N m) on the load, the unilateral law of the module docstring.

    delta (n,) rad, delta_dot (n,) rad/s (load side), width (n,) rad total free
    play, stiffness N m/rad, damping N m s/rad.
    """
    xp = xp or namespace(delta, delta_dot, width)
    half = 0.5 * width
    up = stiffness * (delta - half) + damping * delta_dot
    lo = stiffness * (delta + half) + damping * delta_dot
    tau = xp.where(delta > half, xp.maximum(up, 0.0),
                   xp.where(delta < -half, xp.minimum(lo, 0.0), 0.0))
    bilateral = stiffness * delta + damping * delta_dot
    return xp.where(width > 0, tau, bilateral)


def contact_midpoint(delta, s_free, mobility, width, stiffness, damping, h, xp=None):
    """Mean contact torque τ̄ (N m) over one sub-step, implicit midpoint (B1)–(B3).

    delta (n,) rad wind-up at the start of the sub-step; s_free (n,) rad the
    relative path the sub-step would take without the contact; mobility (n,)
    rad/s per N m s, μ = μ_r + μ_l = 2β/h² of (B1); width, stiffness, damping as
    :func:`contact_torque`; h (s) the sub-step.  The contact impulse is h·τ̄; the
    wind-up after the step is δ + s_free − β τ̄, β = h²μ/2.
    """
    xp = xp or namespace(delta, s_free, mobility, width)
    beta = 0.5 * h * h * mobility
    kappa = 0.5 * stiffness + damping / h
    half = 0.5 * width
    # Which flank the free path pushes against (the law at its midpoint): +1, −1 or 0.
    mid = delta + 0.5 * s_free
    v = s_free / h
    up = (mid > half) & (stiffness * (mid - half) + damping * v > 0)
    lo = (mid < -half) & (stiffness * (mid + half) + damping * v < 0)
    side = xp.where(up, 1.0, xp.where(lo, -1.0, 0.0))
    edge = side * half
    # Flank solution (B3); with no free play (edge 0) the bilateral solution.
    tau = (stiffness * (delta - edge) + kappa * s_free) / (1.0 + kappa * beta)
    # Grazing: the midpoint would not stay beyond the flank — it stops on it.
    beyond = side * (delta + 0.5 * (s_free - beta * tau) - edge) >= 0
    graze = (s_free - 2.0 * (edge - delta)) / beta
    one_sided = xp.where(side != 0, xp.where(beyond, tau, graze), 0.0)
    return xp.where(width > 0, one_sided, tau)
