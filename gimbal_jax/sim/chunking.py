"""Cases per compiled call of the batch runner: a measured rule on CPU, device memory on GPU.

On CPU the chunk is the rule measured on the 2-core machine (``sim.batch.DEFAULT_CHUNK``,
moved off multiples of 512).  On an accelerator (GPU, TPU) the chunk follows device
memory: the bytes one case needs in one compiled call are measured from XLA's
memory analysis of the program at a small probe batch (arguments + outputs +
temporaries, per device, divided by the probe's lanes), and a call gets as many
lanes per device as fit in :data:`MEMORY_FRACTION` of the smallest device's
``memory_stats()['bytes_limit']``.  Where either figure is unavailable the
estimate falls back to the case's input and output bytes times
:data:`ESTIMATE_FACTOR`, and to :data:`FALLBACK_LANES` lanes per device.

The chunk only decides how a batch is cut into calls: each lane depends only on
its own case, so results do not depend on it (``sim.batch``).
"""
from __future__ import annotations

import math

from .. import limits

#: share of a device's memory one call's buffers may take (the rest: XLA's own pool,
#: the next chunk's inputs in flight, fragmentation)
MEMORY_FRACTION = 0.5
#: bytes per case ≈ this × (input + output bytes per case) when XLA's analysis is missing
ESTIMATE_FACTOR = 4.0
#: lanes per device per call when the device reports no memory limit
FALLBACK_LANES = 4096
#: lanes per device of the probe program whose memory is measured
PROBE_LANES = 64


def on_cpu(devices) -> bool:
    """True when every device is a host CPU device (the measured CPU rule applies)."""
    return all(getattr(d, "platform", "cpu") == "cpu" for d in devices)


def device_bytes_limit(devices) -> int | None:
    """The smallest ``memory_stats()['bytes_limit']`` of ``devices`` (None where a device
    reports none, as host CPU devices do)."""
    limits_ = []
    for d in devices:
        try:
            stats = d.memory_stats()
        except Exception:   # backends without memory statistics
            stats = None
        if not stats or not stats.get("bytes_limit"):
            return None
        limits_.append(int(stats["bytes_limit"]))
    return min(limits_) if limits_ else None


def chunk_for_memory(bytes_limit: int | None, bytes_per_case: float, n_devices: int, *,
                     fraction: float = MEMORY_FRACTION, cap: int = limits.MAX_CHUNK) -> int:
    """Cases per call: the lanes per device that fit in ``fraction × bytes_limit`` at
    ``bytes_per_case``, times the device count; at least 2 lanes per device (the batch
    runner's floor), at most ``cap`` cases (a multiple of ``n_devices``).

    ``bytes_limit`` None (no figure): :data:`FALLBACK_LANES` lanes per device."""
    if n_devices < 1:
        raise ValueError(f"n_devices {n_devices}: expected at least 1")
    if bytes_limit is None:
        lanes = FALLBACK_LANES
    else:
        if not bytes_per_case > 0 or not math.isfinite(bytes_per_case):
            raise ValueError(f"bytes_per_case {bytes_per_case}: expected a positive number")
        lanes = int(fraction * bytes_limit // bytes_per_case)
    lanes = min(max(2, lanes), max(2, cap // n_devices))
    return lanes * n_devices


def measured_bytes_per_case(fn, varying, sharding, n_devices: int,
                            probe_lanes: int = PROBE_LANES) -> float:
    """Bytes one case takes on a device in one call of ``fn`` (the batch runner's
    ``jit(shard_map(vmap(...)))``), from XLA's memory analysis of ``fn`` compiled for
    ``probe_lanes`` lanes per device; ``varying`` are the per-case input arrays (leading
    axis: cases).  Falls back to :func:`estimated_bytes_per_case`."""
    import jax

    n = probe_lanes * n_devices
    args = [jax.ShapeDtypeStruct((n,) + tuple(x.shape[1:]), x.dtype, sharding=sharding)
            for x in varying]
    try:
        stats = fn.lower(args).compile().memory_analysis()
    except Exception:   # a backend without the analysis
        stats = None
    if stats is not None:
        total = (stats.argument_size_in_bytes + stats.output_size_in_bytes
                 + stats.temp_size_in_bytes - stats.alias_size_in_bytes)
        if total > 0:
            return total / probe_lanes
    return estimated_bytes_per_case(fn, varying, args)


def estimated_bytes_per_case(fn, varying, probe_args=None) -> float:
    """:data:`ESTIMATE_FACTOR` × (input + output bytes of one case), from shapes only."""
    import jax
    import numpy as np

    in_bytes = sum(int(np.prod(x.shape[1:], dtype=np.int64)) * np.dtype(x.dtype).itemsize
                   for x in varying)
    out_bytes = 0
    if probe_args is not None:
        try:
            out = jax.eval_shape(fn, probe_args)
            n = probe_args[0].shape[0] if probe_args else 1
            out_bytes = sum(int(np.prod(o.shape, dtype=np.int64)) * np.dtype(o.dtype).itemsize
                            for o in jax.tree.leaves(out)) / max(n, 1)
        except Exception:
            out_bytes = 0
    return ESTIMATE_FACTOR * max(in_bytes + out_bytes, 1)
