"""gimbal_jax: inverse kinematics, dynamics and closed-loop simulation of gimbals in JAX.

This top-level module imports nothing heavy (no JAX), so that
``gimbal_jax.runtime`` can run on a machine with only NumPy.
"""
__version__ = "0.1.0"


class GimbalJaxError(Exception):
    """The root of every error gimbal_jax raises for its user to act on: a file, key, flag
    or value that is wrong, a port that will not open, a device that faults.  The
    ``gimbal-jax`` command line catches this one class and prints the message on one line
    (exit status ``exit_code``, 2); library callers catch it, or the standard base a
    subclass also has (``ConfigError`` is a ValueError, ``UnknownSolver`` a KeyError, …).
    Defined here, in the package root that imports nothing, so the NumPy-only runtime
    (``runtime/``, ``hil/``, ``twin/``) raises it without importing anything else."""

    exit_code = 2
