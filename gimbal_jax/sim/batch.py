"""The batch runner: cases as a pytree with a leading axis, one jitted vmapped scan.

``run_batch(spec, cases)`` splits the batch into fixed-size chunks (the last one
padded by repeating its final case, so every chunk has the same shape and
compiles once), shards each chunk's batch axis across all JAX devices
(``jax.sharding``: a 1-D mesh over ``jax.devices()``), and concatenates the
results.  Each lane depends only on its own case (its randomness on its own
seed), so results are identical whatever the chunk size or device count.

Same code on a GPU: install ``jax[cuda12]``; ``jax.devices()`` lists the GPUs
and the mesh spans them.  On several hosts: call ``jax.distributed.initialize()``
first on every host; ``jax.devices()`` then lists all hosts' devices — give each
host the same ``cases`` (the runner shards them; each host computes its shard).
"""
from __future__ import annotations

from typing import Iterable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .controller import Gains, default_gains
from .disturbances import SCENARIOS, scenario_index
from .loop import Case, RunMetrics, SimSpec, simulate
from .trajectories import DEFAULT_DISTANCE_M, TRAJECTORIES, trajectory_index

_COMPILED: dict = {}


def _compiled(spec: SimSpec):
    fn = _COMPILED.get(spec)
    if fn is None:
        fn = _COMPILED[spec] = jax.jit(jax.vmap(lambda c: simulate(spec, c)))
    return fn


def batch_size(cases: Case) -> int:
    return int(jax.tree.leaves(cases)[0].shape[0])


def _take(cases, idx):
    return jax.tree.map(lambda x: x[idx], cases)


def run_batch(spec: SimSpec, cases: Case, chunk_size: int = 512,
              devices: list | None = None, progress=None) -> RunMetrics:
    """Simulate every case; returns :class:`RunMetrics` with a leading batch axis (NumPy).

    chunk_size: cases per compiled call (rounded up to a multiple of the device
    count); devices: default ``jax.devices()``; progress(done, total) after each chunk.
    """
    total = batch_size(cases)
    devices = list(devices or jax.devices())
    nd = len(devices)
    chunk = max(nd, -(-min(chunk_size, total) // nd) * nd)
    mesh = Mesh(np.asarray(devices), ("batch",))
    shard = NamedSharding(mesh, PartitionSpec("batch"))
    fn = _compiled(spec)
    outs = []
    for start in range(0, total, chunk):
        idx = np.arange(start, start + chunk)
        idx = np.minimum(idx, total - 1)             # pad by repeating the last case
        part = jax.device_put(_take(cases, idx), shard)
        res = jax.tree.map(np.asarray, fn(part))
        keep = min(chunk, total - start)
        outs.append(jax.tree.map(lambda x: x[:keep], res))
        if progress is not None:
            progress(start + keep, total)
    return jax.tree.map(lambda *xs: np.concatenate(xs, axis=0), *outs)


def stack_cases(cases: Iterable[Case]) -> Case:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *list(cases))


def make_cases(plant, solver_params, *, scenarios=("S1",), trajectories=("circular",),
               seeds=(0,), gains: Gains | None = None, distance=DEFAULT_DISTANCE_M,
               disturbance_scale=1.0, base_amplitude_deg_s=(2.0, 2.0, 0.0),
               base_frequency_hz=(1.0, 1.5, 0.0)) -> Case:
    """The full grid scenarios × trajectories × seeds as one batched :class:`Case`.

    ``plant`` is a PlantModel shared by every case (copied per lane); the
    ``base`` scenario switches on its base-rate profile with the given
    amplitude (deg/s, per base axis) and frequency.  Order: scenario-major,
    then trajectory, then seed.
    """
    dtype = plant.gravity.dtype
    n = plant.n_joints
    gains = default_gains(n, dtype) if gains is None else gains
    moving = plant.replace(base_amplitude=np.radians(base_amplitude_deg_s),
                           base_frequency=np.asarray(base_frequency_hz))
    out = []
    for sc in scenarios:
        si = scenario_index(sc)
        pl = moving if sc == "base" else plant
        for tr in trajectories:
            ti = trajectory_index(tr)
            for seed in seeds:
                out.append(Case(scenario=jnp.int32(si), trajectory=jnp.int32(ti),
                                seed=jnp.uint32(int(seed) & 0xFFFFFFFF),
                                solver_params=solver_params, gains=gains, plant=pl,
                                distance=jnp.asarray(distance, dtype),
                                disturbance_scale=jnp.asarray(disturbance_scale, dtype)))
    return stack_cases(out)


__all__ = ["Case", "RunMetrics", "SCENARIOS", "SimSpec", "TRAJECTORIES", "batch_size",
           "make_cases", "run_batch", "simulate", "stack_cases"]
