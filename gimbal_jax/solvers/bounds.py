"""Joint-limit (box) handling rules for population methods: the one copy is
:mod:`gimbal_jax.components.bounds` (NumPy and ``jax.numpy`` alike), re-exported here."""
from __future__ import annotations

from ..components.bounds import BOUND_RULES, apply_bounds, check_bound_rule

__all__ = ["BOUND_RULES", "apply_bounds", "check_bound_rule"]
