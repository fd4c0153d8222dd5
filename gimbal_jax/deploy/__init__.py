"""Deployment: export a tuned solver (JAX side) into a NumPy-only runtime artifact."""
