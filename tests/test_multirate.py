"""The multirate plant option (rigid-body terms every ``rigid_every`` sub-steps):
validated in config, the same scheme in the JAX plant and its NumPy twin."""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import CONFIGS, assert_one_line_error
from gimbal_jax.config import load_config
from gimbal_jax.model.plant import (plant_init, plant_model_from_config, plant_model_to_numpy,
                                    plant_rollout)
from gimbal_jax.runtime import plant as twin


def test_rigid_every_must_divide_substeps(tmp_path, run_cli):
    text = (CONFIGS / "two_axis.yaml").read_text().replace("  substeps: 10", "  substeps: 10\n  rigid_every: 3")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    rc, out, err = run_cli(["solve", "--config", bad])
    assert_one_line_error(rc, err, "plant.rigid_every", "divisor")


def test_multirate_jax_equals_numpy_twin():
    m = dataclasses.replace(plant_model_from_config(load_config(CONFIGS / "two_axis.yaml"),
                                                    dtype=jnp.float64), rigid_every=5)
    rng = np.random.default_rng(0)
    volts = rng.uniform(-6, 6, (30, 2))
    dist = rng.uniform(-0.05, 0.05, (30, 2))
    s0 = plant_init(m, [0.1, 0.2], [0.5, -0.3])
    final, _, _ = jax.jit(plant_rollout)(m, s0, jnp.asarray(volts), jnp.asarray(dist),
                                         jnp.asarray(1e-3))
    p = plant_model_to_numpy(m)
    assert p["rigid_every"] == 5
    s = twin.init(p, np.array([0.1, 0.2]), np.array([0.5, -0.3]))
    for k in range(30):
        s = twin.step(p, s, volts[k], dist[k], 1e-3)
    np.testing.assert_allclose(np.asarray(final.q), s.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(final.omega), s.omega, rtol=1e-9, atol=1e-8)
