"""Command-line interface (``gimbal-jax``)."""
