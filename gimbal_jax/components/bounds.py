"""Joint-limit (box) rules for DE's trial vectors, once for NumPy and ``jax.numpy``.

A trial component outside its limits [lo, hi] is brought back by a named rule
(the names: :data:`gimbal_jax.names.BOUND_RULES`):

* ``reinit``   — re-drawn uniformly inside its limits, lo + u (hi − lo) (measured:
  removed every trapped target for DE at no extra cost, ``gimbal-jax bench ik``);
* ``reflect``  — mirrored back across the violated bound, periodically with period
  2 (hi − lo), so a far excursion lands inside too;
* ``midpoint`` — half-way between the parent and the violated bound (bounce-back:
  Price, Storn & Lampinen 2005, *Differential Evolution — A Practical Approach*);
* ``clip``     — clamped onto the bound.

Called by the JAX solver (``solvers/de.py``, traced under jit/vmap) and by the NumPy
runtime (``runtime/de.py``), on the same uniforms, so a generation agrees between them.
The rule is a static string (one branch at trace time); nothing branches on values.
"""
from __future__ import annotations

from typing import Any

from ..names import BOUND_RULES
from .xp import resolve

__all__ = ["BOUND_RULES", "apply_bounds", "check_bound_rule", "outside", "reinit_values"]


def check_bound_rule(rule: str) -> None:
    """ValueError naming the choices unless ``rule`` is one of :data:`BOUND_RULES`."""
    if rule not in BOUND_RULES:
        raise ValueError(f"unknown bound rule {rule!r}; expected one of {BOUND_RULES}")


def outside(x, lo, hi):
    """Mask of the components of x outside [lo, hi] (broadcast), bool like x."""
    return (x < lo) | (x > hi)


def reinit_values(lo, hi, u):
    """The ``reinit`` rule's fresh values lo + u (hi − lo), rad, uniform in the limits
    for uniforms u in [0, 1) (any shape broadcastable with lo, hi)."""
    return lo + u * (hi - lo)


def apply_bounds(rule: str, x, parent, lo, hi, u, xp: Any = None, fresh=None):
    """Bring trial vectors x inside [lo, hi] by ``rule``.

    x: (n, P) rad, joint-major trial vectors (any shape broadcastable with the rest);
    parent: like x, the members the trials were bred from (``midpoint``);
    lo, hi: rad, the limits, broadcastable to x ((n, 1); (n, P) saves NumPy the
    broadcast on small arrays);
    u: uniforms in [0, 1) shaped like x (``reinit``; unused, may be None, otherwise);
    fresh: ``reinit_values(lo, hi, u)`` when the caller has computed them (the NumPy
    runtime does, for a whole budget of generations in one call); else computed here.
    Returns an array like x, every component in [lo, hi].
    """
    xp = resolve(xp, x, parent, lo, hi, u)
    if rule == "clip":
        return xp.clip(x, lo, hi)
    if rule == "reinit":
        return xp.where(outside(x, lo, hi), reinit_values(lo, hi, u) if fresh is None
                        else fresh, x)
    if rule == "reflect":
        width = hi - lo
        y = xp.mod(x - lo, 2.0 * width)                # fold onto one period [0, 2w)
        y = xp.where(y > width, 2.0 * width - y, y)    # the second half mirrors back
        return xp.clip(lo + y, lo, hi)
    if rule == "midpoint":
        x = xp.where(x < lo, 0.5 * (parent + lo), x)
        x = xp.where(x > hi, 0.5 * (parent + hi), x)
        return xp.clip(x, lo, hi)
    check_bound_rule(rule)
    raise AssertionError(rule)  # a name in BOUND_RULES without a branch here
