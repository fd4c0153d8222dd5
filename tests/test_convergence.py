"""The convergence contract (issue 11): the default and the harsh plant move by at most
1 % (mean, max LOS error, electrical energy) when the sub-step is made 16× finer."""
from __future__ import annotations

import jax.numpy as jnp
import pytest

from conftest import CONFIGS
from gimbal_jax.config import load_config
from gimbal_jax.model.plant import plant_model_from_config
from gimbal_jax.sim.convergence import contract, convergence_rows


@pytest.mark.slow
def test_default_and_harsh_plant_converge():
    plant = plant_model_from_config(load_config(CONFIGS / "two_axis.yaml"), dtype=jnp.float32)
    base = plant.substeps
    # the cases of bench sim's table (2.4 s: into the disturbance window and S3's step)
    rows = convergence_rows(plant, (base, 16 * base), chunk=12)   # both variants, one chunk
    checks = contract(rows, base)
    assert [c[0] for c in checks] == ["default", "harsh"]
    for variant, _, d, ok in checks:
        assert ok, (variant, d)
