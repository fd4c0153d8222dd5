"""The batch runner: cases as a pytree with a leading axis, one jitted vmapped scan.

``run_batch(spec, cases)`` splits the batch into fixed-size chunks (the last one
padded by repeating its final case, so every chunk has the same shape and
compiles once), shards each chunk's batch axis across all JAX devices
(``jax.sharding``: a 1-D mesh over ``jax.devices()``, with ``jax.shard_map`` so
each device runs the single-device program on its lanes), and concatenates the
results.  Each lane depends only on its own case (its randomness on its own
seed), so results are identical whatever the chunk size or device count.

Same code on a GPU: install ``jax[cuda12]``; ``jax.devices()`` lists the GPUs
and the mesh spans them; without a ``chunk_size`` a call takes as many cases as
fit in device memory (``sim/chunking.py``), while the CPU's measured 504-case
rule applies on CPU only.  Under ``jax.distributed`` (several processes or hosts)
``jax.devices()`` lists every process's devices, and results must be read back on
one host: give each process its own cases and ``devices=jax.local_devices()``, as
the distributed sweep does (``experiments/distributed.py``).
"""
from __future__ import annotations

from typing import Iterable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..compiled import cached
from ..components import base_motion
from ..components.plant_arrays import BASE_FIELDS
from ..components.predictor import default_predictor_params
from .controller import Gains, default_gains
from .disturbances import SCENARIOS, scenario_index
from .loop import Case, RunMetrics, SimSpec, simulate
from .trajectories import DEFAULT_DISTANCE_M, TRAJECTORIES, trajectory_index

def shared_leaves(cases: Case) -> tuple[tuple[bool, ...], tuple]:
    """Which leaves of a batched case pytree hold the same value in every case.

    Returns (mask per leaf, the shared values as NumPy arrays — None where the
    leaf varies).  NaNs compare equal.  Used by :func:`run_batch` to bake the
    shared values into the compiled program as constants.
    """
    mask, values = [], []
    for x in jax.tree.leaves(cases):
        a = np.asarray(x)
        first = a[:1]
        same = bool(np.array_equal(a, np.broadcast_to(first, a.shape),
                                   equal_nan=a.dtype.kind in "fc"))
        mask.append(same)
        values.append(a[0].copy() if same else None)
    return tuple(mask), tuple(values)


def _compiled(spec: SimSpec, treedef, mask, values, mesh: Mesh):
    """jit(vmap(simulate)) over the varying leaves, with the shared ones as constants.

    Specialising on the shared values lets XLA fold them (zero axes entries, a
    disabled base motion or Stribeck term, unit gains …): measured ~3× faster on
    the 2-core CPU than passing every plant constant as a per-case array.
    """
    key = ("run_batch", spec, treedef, mask, mesh,
           tuple(None if v is None else (v.dtype.str, v.shape, v.tobytes()) for v in values))
    return cached(key, lambda: _build(spec, treedef, values, mesh))


def _lane_fn(spec: SimSpec, treedef, values):
    def one(varying):
        it = iter(varying)
        # shared values stay NumPy: concrete at trace time (model/static.py)
        leaves = [next(it) if v is None else v for v in values]
        return simulate(spec, jax.tree.unflatten(treedef, leaves))
    return one


def lane_function(spec: SimSpec, cases: Case, shared=None):
    """(f, varying): the one-case function :func:`run_batch` vmaps, and its inputs.

    ``f(lane)`` is ``simulate(spec, case)`` with the leaves equal in every case compiled
    in as constants (:func:`shared_leaves`, or ``shared``); ``varying`` is the list of
    the other leaves, each (B, ...), so ``f([x[i] for x in varying])`` runs case i alone
    (unbatched) exactly as specialised in the batch — for debugging one case, or
    checking vmap against a loop."""
    leaves, treedef = jax.tree.flatten(cases)
    mask, values = shared if shared is not None else shared_leaves(cases)
    return (_lane_fn(spec, treedef, values),
            [np.asarray(x) for x, m in zip(leaves, mask) if not m])


def _build(spec: SimSpec, treedef, values, mesh: Mesh):
    one = _lane_fn(spec, treedef, values)

    # shard_map: every device runs exactly the single-device program on its block of
    # lanes (automatic SPMD partitioning of the vmapped program changed float32
    # round-off between 1 and 4 devices; this keeps results bit-identical).
    spec_b = PartitionSpec("batch")
    return jax.jit(jax.shard_map(jax.vmap(one), mesh=mesh, in_specs=spec_b,
                                 out_specs=spec_b, check_vma=False))


def batch_size(cases: Case) -> int:
    return int(jax.tree.leaves(cases)[0].shape[0])


#: Measured on the 2-core CPU (analytic IK, steps/s): chunks of 256–1008 cases run at
#: ~4e4 steps/s, while multiples of 512 (512, 1024, 1536) run up to 6× slower (cache-set
#: aliasing of the (chunk, …) arrays) and chunks over ~1000 lose cache locality.
DEFAULT_CHUNK = 504


def _nudge(chunk: int) -> int:
    """Move a chunk size off multiples of 512 (1024 → 1008), see DEFAULT_CHUNK."""
    return chunk - chunk // 64 if chunk >= 512 and chunk % 512 == 0 else chunk


def _prepare(spec: SimSpec, cases: Case, devices, shared):
    """(devices, batch sharding, per-case varying arrays, compiled program) of a batch."""
    devices = list(devices or jax.devices())
    mesh = Mesh(np.asarray(devices), ("batch",))
    shard = NamedSharding(mesh, PartitionSpec("batch"))
    leaves, treedef = jax.tree.flatten(cases)
    mask, values = shared if shared is not None else shared_leaves(cases)
    if len(mask) != len(leaves):
        raise ValueError("shared: mask does not match the cases' leaves")
    if not any(not m for m in mask):   # everything shared: keep the first leaf per case
        mask = (False,) + tuple(mask[1:])
        values = (None,) + tuple(values[1:])
    varying = [np.asarray(x) for x, m in zip(leaves, mask) if not m]
    return devices, shard, varying, _compiled(spec, treedef, mask, values, mesh)


def _auto_chunk(spec, devices, shard, varying, fn) -> int:
    """Cases per call when none is asked for (sim/chunking.py): DEFAULT_CHUNK on CPU;
    on an accelerator, from device memory and the measured bytes per case."""
    from . import chunking

    if chunking.on_cpu(devices):
        return DEFAULT_CHUNK
    key = (spec, len(devices), tuple((x.shape[1:], x.dtype.str) for x in varying))
    per_case = _BYTES_PER_CASE.get(key)
    if per_case is None:
        per_case = _BYTES_PER_CASE[key] = chunking.measured_bytes_per_case(
            fn, varying, shard, len(devices))
    return chunking.chunk_for_memory(chunking.device_bytes_limit(devices), per_case,
                                     len(devices))


_BYTES_PER_CASE: dict = {}


def auto_chunk(spec: SimSpec, cases: Case, devices: list | None = None, shared=None) -> int:
    """The cases per compiled call :func:`run_batch` uses without ``chunk_size``:
    ``DEFAULT_CHUNK`` on CPU, from device memory on GPU (``sim/chunking.py``)."""
    return _auto_chunk(spec, *_prepare(spec, cases, devices, shared))


def run_batch(spec: SimSpec, cases: Case, chunk_size: int | None = None,
              devices: list | None = None, progress=None, shared=None) -> RunMetrics:
    """Simulate every case; returns :class:`RunMetrics` with a leading batch axis (NumPy).

    chunk_size: cases per compiled call (rounded up to a multiple of the device
    count); default :func:`auto_chunk` (504 on CPU, from device memory on GPU);
    devices: default ``jax.devices()``; progress(done, total) after each chunk.
    Leaves equal in every case (the plant, the gains … of a seed/scenario grid)
    are compiled in as constants (:func:`shared_leaves`); ``shared`` passes that
    decision made over a larger set (a whole sweep group), so results never
    depend on how the set was split into calls.
    """
    from .chunking import on_cpu

    total = batch_size(cases)
    devices, shard, varying, fn = _prepare(spec, cases, devices, shared)
    nd = len(devices)
    if chunk_size is None:
        chunk_size = _auto_chunk(spec, devices, shard, varying, fn)
    want = min(chunk_size, total)
    if on_cpu(devices):   # the CPU cache-aliasing rule (DEFAULT_CHUNK) is CPU-only
        want = _nudge(want)
    # ≥ 2 lanes per device: XLA compiles a one-lane batch differently (measured
    # last-bit float32 differences), which would break chunk-size independence.
    chunk = max(2 * nd, -(-want // nd) * nd)
    outs = []
    for start in range(0, total, chunk):
        idx = np.arange(start, start + chunk)
        idx = np.minimum(idx, total - 1)             # pad by repeating the last case
        part = jax.device_put([x[idx] for x in varying], shard)
        res = jax.tree.map(np.asarray, fn(part))
        keep = min(chunk, total - start)
        outs.append(jax.tree.map(lambda x: x[:keep], res))
        if progress is not None:
            progress(start + keep, total)
    return jax.tree.map(lambda *xs: np.concatenate(xs, axis=0), *outs)


def stack_cases(cases: Iterable[Case]) -> Case:
    return jax.tree.map(lambda *xs: jnp.stack(xs), *list(cases))


#: the ``base`` scenario's platform motion (deg/s per base axis, Hz)
BASE_AMPLITUDE_DEG_S = (2.0, 2.0, 0.0)
BASE_FREQUENCY_HZ = (1.0, 1.5, 0.0)


def broadcast_cases(plant, solver_params, scenario, trajectory, seed, *, gains=None,
                    predictor=None, distance=DEFAULT_DISTANCE_M, disturbance_scale=1.0,
                    base_amplitude_deg_s=BASE_AMPLITUDE_DEG_S,
                    base_frequency_hz=BASE_FREQUENCY_HZ) -> Case:
    """A batched :class:`Case` from per-case index arrays (N,), built with NumPy
    broadcasting (no per-case pytrees): scenario/trajectory indices, seeds.
    Every other leaf is the shared value repeated; ``base`` scenario rows get the
    plant's base-rate profile switched on.  gains: the controller's (default: the
    cascaded PI's :func:`default_gains`); predictor: :class:`PredictorParams`
    (default :func:`default_predictor_params`)."""
    dtype = plant.gravity.dtype
    n_j = plant.n_joints
    gains = default_gains(n_j, dtype) if gains is None else gains
    if predictor is None:
        predictor = jax.tree.map(lambda x: jnp.full((n_j,), x, dtype),
                                 default_predictor_params())
    sc = np.asarray(scenario, np.int32)
    n = sc.shape[0]
    base = Case(scenario=jnp.int32(0), trajectory=jnp.int32(0), seed=jnp.uint32(0),
                solver_params=solver_params, gains=gains, predictor=predictor, plant=plant,
                distance=jnp.asarray(distance, dtype),
                disturbance_scale=jnp.asarray(disturbance_scale, dtype))
    out = jax.tree.map(lambda x: np.broadcast_to(np.asarray(x), (n,) + np.shape(x)).copy(), base)
    out = out._replace(scenario=sc, trajectory=np.asarray(trajectory, np.int32),
                       seed=(np.asarray(seed, np.int64) & 0xFFFFFFFF).astype(np.uint32))
    is_base = sc == scenario_index("base")
    if is_base.any():   # the ``base`` scenario's sinusoid replaces the plant's base motion
        import dataclasses
        k = np.shape(out.plant.base_amplitude)[-1]
        sin = base_motion.sinusoid(np.radians(base_amplitude_deg_s), base_frequency_hz, k)
        fields = {}
        for name, field in BASE_FIELDS.items():
            arr = np.asarray(getattr(out.plant, field)).copy()
            arr[is_base] = getattr(sin, name)
            fields[field] = arr
        out = out._replace(plant=dataclasses.replace(out.plant, **fields))
    return out


def make_cases(plant, solver_params, *, scenarios=("S1",), trajectories=("circular",),
               seeds=(0,), gains: Gains | None = None, predictor=None,
               distance=DEFAULT_DISTANCE_M,
               disturbance_scale=1.0, base_amplitude_deg_s=BASE_AMPLITUDE_DEG_S,
               base_frequency_hz=BASE_FREQUENCY_HZ) -> Case:
    """The full grid scenarios × trajectories × seeds as one batched :class:`Case`.

    ``plant`` is a PlantModel shared by every case; the ``base`` scenario switches
    on its base-rate profile (amplitude deg/s per base axis, frequency Hz).
    Order: scenario-major, then trajectory, then seed.
    """
    seeds = list(seeds)
    grid = [(scenario_index(sc), trajectory_index(tr), sd)
            for sc in scenarios for tr in trajectories for sd in seeds]
    sc, tr, sd = (np.array(col) for col in zip(*grid))
    return broadcast_cases(plant, solver_params, sc, tr, sd, gains=gains, predictor=predictor,
                           distance=distance,
                           disturbance_scale=disturbance_scale,
                           base_amplitude_deg_s=base_amplitude_deg_s,
                           base_frequency_hz=base_frequency_hz)


__all__ = ["Case", "RunMetrics", "SCENARIOS", "SimSpec", "TRAJECTORIES", "auto_chunk",
           "batch_size", "broadcast_cases", "lane_function", "make_cases", "run_batch",
           "shared_leaves", "simulate", "stack_cases"]
