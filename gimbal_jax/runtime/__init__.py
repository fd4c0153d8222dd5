"""NumPy-only runtime: runs without JAX (exported solvers, the plant's NumPy twin,
serial link, virtual device).  Nothing in this package may import ``jax``,
directly or through ``gimbal_jax.model`` / ``gimbal_jax.solvers``."""
