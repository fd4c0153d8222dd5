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
from gimbal_jax.twin import plant as twin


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


@pytest.mark.slow
def test_default_plant_tracks_exact_without_backlash():
    """The default plant (rigid terms linearised once per period) follows the exact
    one (re-evaluated every sub-step) closely wherever the dynamics are smooth: no
    backlash, closed loop with S1 and base motion, 1 s, float64.  Measured ≤ 6.3e-5
    deg over 8 s; with the backlash rattle, round-off-sized differences grow chaotically
    (reports/benchmarks/sim.md: fidelity)."""
    if not jax.config.jax_enable_x64:
        pytest.skip("needs float64")
    from gimbal_jax.sim import SimSpec, make_cases, run_batch
    from gimbal_jax.solvers import get_solver
    base = plant_model_from_config(load_config(CONFIGS / "two_axis.yaml"), dtype=jnp.float64)
    base = base.replace(backlash_width=jnp.zeros(2))
    spec = SimSpec(solver="analytic", duration_s=1.0)
    out = []
    for r in (1, 10):
        c = make_cases(dataclasses.replace(base, rigid_every=r),
                       get_solver("analytic").default_params(), scenarios=("S1", "base"),
                       trajectories=("circular",), seeds=(0,))
        out.append(run_batch(spec, c).los_error_deg)
    assert np.max(np.abs(out[0] - out[1])) < 1e-4, out
