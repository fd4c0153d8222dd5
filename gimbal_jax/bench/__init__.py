"""Benchmarks behind ``gimbal-jax bench …`` (reports in reports/benchmarks/)."""
