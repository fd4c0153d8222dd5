"""Offline analyses of the plant and controller (NumPy only, no JAX)."""
from .stability import (closed_loop, discretise, expm, joint_plant, load_inertia_at, loop_modes,
                        margins, summary)

__all__ = ["closed_loop", "discretise", "expm", "joint_plant", "load_inertia_at", "loop_modes",
           "margins", "summary"]
