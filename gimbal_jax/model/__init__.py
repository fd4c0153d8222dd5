"""Pure JAX models: kinematic chain, forward kinematics, (later) dynamics."""
from .chain import Chain, chain_from_config, chain_to_numpy
from .geometry import (Pose, angle_between, camera_ray, clamp_to_limits, forward,
                       limit_margin, los_jacobian, pointing_error, pointing_error_soa, roll_error, rotation,
                       within_limits)

__all__ = ["Chain", "Pose", "angle_between", "camera_ray", "chain_from_config",
           "chain_to_numpy", "clamp_to_limits", "forward", "limit_margin", "los_jacobian",
           "pointing_error", "pointing_error_soa", "roll_error", "rotation", "within_limits"]
