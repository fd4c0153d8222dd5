"""gimbal_jax: inverse kinematics, dynamics and closed-loop simulation of gimbals in JAX.

This top-level module imports nothing heavy (no JAX), so that
``gimbal_jax.runtime`` can run on a machine with only NumPy.
"""
__version__ = "0.1.0"
