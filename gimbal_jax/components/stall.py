"""DE's stall rule (early stopping), once for NumPy and ``jax.numpy``; the C++ twin is
``firmware/core/gjx_de.hpp`` ``stall_update``.

DE stops at its tolerance or its budget; with the stall rule on
(``stall_generations`` k ≥ 1) it also stops once the error its stopping rule watches
(the best member's pointing error, rad) has gone k generations without improving on
the reference error by more than ``stall_tol`` (rad): the patience / minimum-delta
rule of early stopping.  The reference starts at the initial population's error and
moves to the error of the last generation that improved on it by more than
``stall_tol``::

    improved = error < ref − stall_tol
    ref      = error if improved else ref
    count    = 0     if improved else count + 1       (generations without one)
    stop when count ≥ k

A target out of reach (the optimum on a joint limit, where the FABRIK seed already
sits) or on the first joint's axis stops k generations after the population stopped
improving instead of running the whole budget.  k = 0 turns the rule off: the solvers
then build the loop they built before it existed (the paper's configurations).
Called by ``solvers/common.iterate`` (traced under jit/vmap: elementwise, no branch on
values) and ``runtime/protocol.iterate`` (Python floats).
"""
from __future__ import annotations

from typing import Any

from .xp import resolve

__all__ = ["check_stall", "stall_argument", "stall_update"]


def check_stall(generations: int, tol: float) -> None:
    """ValueError unless k = ``generations`` is an int ≥ 0 and ``tol`` (rad) ≥ 0."""
    if isinstance(generations, bool) or not isinstance(generations, int) or generations < 0:
        raise ValueError(f"stall_generations must be an integer >= 0 (0: off), "
                         f"got {generations!r}")
    if not tol >= 0.0:
        raise ValueError(f"stall_tol must be >= 0 rad, got {tol!r}")


def stall_argument(generations: int, tol: float) -> tuple | None:
    """The loops' ``stall`` argument: None when the rule is off (k = 0), else
    (k, stall_tol rad); the values checked (:func:`check_stall`)."""
    check_stall(generations, tol)
    return (generations, float(tol)) if generations else None


def stall_update(ref, count, error, tol, xp: Any = None):
    """(ref, count) after a generation whose watched error is ``error`` (rad); ``ref``
    the reference error (rad), ``count`` the generations since it last improved by more
    than ``tol`` (rad).  Scalars or arrays of one shape; a NaN error never improves."""
    xp = resolve(xp, ref, error)
    improved = error < ref - tol
    return xp.where(improved, error, ref), xp.where(improved, 0, count + 1)
