"""Experiments: sweep specifications, result stores, statistics and reports.

Modules are imported explicitly (``from gimbal_jax.experiments import stats``);
this package file imports nothing, so importing one module never pulls in JAX
or matplotlib through another.
"""
