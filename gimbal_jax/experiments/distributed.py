"""Sweeps on ``jax.distributed``: one process per host (or per GPU), each running its share.

A sweep's chunks are independent (each lane depends only on its own case), so the
processes need no collective computation: every process expands the same spec into
the same chunk list, process 0 prepares the store (manifest, clean-up of stale or
corrupt chunk files) and publishes the list of chunks still missing through JAX's
distributed key-value store, every process computes a deterministic, contiguous
share of that list on its *local* devices and writes finished chunks atomically
into the shared ``--out`` folder, and, after a barrier, process 0 merges the store
into ``results.json`` exactly as a one-process run does (same chunk files, same
merge code: bit-identical results).

If a process dies, JAX's coordination service stops the others (heartbeat
timeout); finished chunk files stay, and the same command, with the same or fewer
processes, computes only what is missing.

The store folder must be shared by all processes (a network file system across
hosts).  Only JAX's coordination service is used (key-value store and barriers),
which works on every backend, CPU included, without cross-process collectives.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass

from .store import StoreError

#: how long a process waits for process 0's plan (it validates every chunk file first)
PLAN_TIMEOUT_S = 3600
#: how long a finished process waits for the slowest one (a dead process ends the wait
#: sooner: the coordination service reports it after its heartbeat timeout)
DONE_TIMEOUT_S = 7 * 24 * 3600
#: how long the others wait for process 0's merge into results.json
MERGE_TIMEOUT_S = 3600


class DistributedError(StoreError):
    """A process of a distributed sweep could not go on (the others failed or timed out)."""


@dataclass(frozen=True)
class Processes:
    """This process's place among the sweep's processes; ``count == 1`` is a plain run."""

    index: int = 0
    count: int = 1
    client: object = None   # jax's DistributedRuntimeClient (None in a one-process run)

    def publish(self, key: str, value: str) -> None:
        if self.client is not None:
            self.client.key_value_set(f"gimbal_jax/{key}", value)

    def fetch(self, key: str, timeout_s: float, what: str) -> str:
        try:
            return self.client.blocking_key_value_get(f"gimbal_jax/{key}",
                                                      int(timeout_s * 1000))
        except Exception as e:   # jax raises its own runtime error type
            raise DistributedError(f"process {self.index}/{self.count}: no {what} from process "
                                   f"0 within {timeout_s:g} s ({_first_line(e)})") from None

    def barrier(self, name: str, timeout_s: float, what: str) -> None:
        if self.client is None:
            return
        try:
            self.client.wait_at_barrier(f"gimbal_jax/{name}", int(timeout_s * 1000))
        except Exception as e:
            raise DistributedError(f"process {self.index}/{self.count}: {what} failed "
                                   f"({_first_line(e)}); rerun the same command to resume: "
                                   f"finished chunks are kept") from None


SINGLE = Processes()


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0][:300] if text else type(e).__name__


def cluster_launch() -> tuple[str, int] | None:
    """(launcher, process count) when this process was started by a cluster launcher that
    ``jax.distributed.initialize()`` detects by itself with more than one process:
    a SLURM job step (``srun``) or Open MPI's ``mpirun``; None otherwise (also when
    ``GIMBAL_JAX_NO_DISTRIBUTED`` is set)."""
    env = os.environ
    if env.get("GIMBAL_JAX_NO_DISTRIBUTED"):
        return None
    # the variables jax's own SLURM / Open MPI detection reads (jax._src.clusters)
    slurm = ("SLURM_JOB_ID", "SLURM_STEP_NODELIST", "SLURM_NTASKS", "SLURM_PROCID",
             "SLURM_LOCALID")
    for name, present, count in (
            ("SLURM", all(v in env for v in slurm), env.get("SLURM_NTASKS")),
            ("Open MPI", "OMPI_MCA_orte_hnp_uri" in env, env.get("OMPI_COMM_WORLD_SIZE"))):
        if present:
            try:
                n = int(count)
            except (TypeError, ValueError):
                continue
            if n > 1:
                return name, n
    return None


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None) -> Processes:
    """Join the sweep's processes: with explicit arguments, or with what
    ``jax.distributed.initialize()`` detects under a cluster launcher
    (:func:`cluster_launch`); a plain one-process run (no initialize call) otherwise.

    Must run before JAX's first computation."""
    import jax

    explicit = coordinator is not None
    if explicit and num_processes == 1:
        return SINGLE
    if not explicit and cluster_launch() is None:
        return SINGLE
    if explicit:
        jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                                   process_id=process_id)
    else:
        jax.distributed.initialize()
    from jax._src import distributed as _dist   # the client jax's multihost_utils uses too

    client = _dist.global_state.client
    if client is None:
        raise DistributedError("jax.distributed.initialize() left no coordination client")
    n, i = jax.process_count(), jax.process_index()
    return Processes(index=i, count=n, client=client) if n > 1 else SINGLE


def split(costs: list[float], count: int) -> list[int]:
    """The process index of each item: contiguous runs of items with about equal total
    cost per process (deterministic; contiguous, so each process compiles few groups).

    ``costs`` (any non-negative numbers, in order) → a non-decreasing list of indices
    in ``0 .. count - 1``."""
    total = float(sum(costs))
    if count <= 1 or not costs:
        return [0] * len(costs)
    if total <= 0:
        costs, total = [1.0] * len(costs), float(len(costs))
    out, before = [], 0.0
    for c in costs:
        mid = before + 0.5 * c
        out.append(min(count - 1, int(mid / total * count)))
        before += c
    return out


def encode_plan(missing: list[int] | None = None, error: str | None = None,
                layout: dict | None = None) -> str:
    """Process 0's message to the others: the chunks to compute (indices into the
    common chunk list) and the ``layout`` they must agree on, or why it stopped."""
    if error is not None:
        return json.dumps({"error": error})
    return json.dumps({"missing": missing, "layout": layout})


def decode_plan(text: str, layout: dict | None = None) -> list[int]:
    """The missing chunk indices of process 0's plan; raises when process 0 failed or
    this process's ``layout`` (spec fingerprint, chunk size …) is not process 0's."""
    plan = json.loads(text)
    if plan.get("error") is not None:
        raise DistributedError(f"process 0 stopped: {plan['error']}")
    if layout is not None and plan.get("layout") != layout:
        raise DistributedError(f"this process's sweep ({layout}) is not process 0's "
                               f"({plan.get('layout')}); start every process with the same "
                               f"spec, --chunk and precision")
    return [int(k) for k in plan["missing"]]
