"""Drive train of one joint (DC motor, gearhead, backlash, friction): the shared
implementation, components/drivetrain.py, which takes its array namespace from its
inputs (``jax.numpy`` here); see there for the equations."""
from __future__ import annotations

from ..components.drivetrain import (backlash_deadzone, backlash_energy,  # noqa: F401
                                     coulomb_step, coulomb_step_components, friction_damping,
                                     friction_level, friction_torque, gear_loss_split,
                                     rl_coefficients, rl_step, smooth_sign)

__all__ = ["backlash_deadzone", "backlash_energy", "coulomb_step", "coulomb_step_components",
           "friction_damping", "friction_level", "friction_torque", "gear_loss_split",
           "rl_coefficients", "rl_step", "smooth_sign"]
