"""Running a sweep: groups → fixed-size chunks → the store, resumable."""
from __future__ import annotations

import os
import sys
import time

from ..config.schema import ConfigError, to_dict
from .expand import build_cases, expand
from .spec import load_spec, note_deprecated, spec_fingerprint
from .store import assemble, chunk_path, now, open_store, write_chunk

#: rough cost (s per simulated second per case, batches of ~100) and compile time per
#: group (s), measured on the 2-core CI machine with `gimbal-jax reproduce` (180 cases
#: of 8 s in ~5 min); used by --dry-run
DEFAULT_COST = {"analytic": 0.01, "fabrik": 0.05}
OTHER_COST = 0.07
COMPILE_S = 40.0


def plan(spec_path: str):
    from ..config import load_config

    from ..config.loader import read_yaml

    sp, base = load_spec(spec_path)
    cfg = load_config(base)
    try:
        groups = expand(sp, cfg.hardware.control_rate_hz, cfg.gimbal.n_joints, cfg.controller,
                        config=cfg, base_data=read_yaml(base))
    except ConfigError as e:
        raise e.with_file(spec_path) from None
    note_deprecated(sp, spec_path)   # after the checks: an error stays one line
    case = 0
    for g in groups:
        for r in g.rows:
            r["case"] = case
            r["group"] = g.index
            case += 1
    return sp, base, cfg, groups


def estimate_seconds(groups, duration_s: float) -> float:
    total = 0.0
    for g in groups:
        total += COMPILE_S + len(g.rows) * duration_s * DEFAULT_COST.get(g.solver, OTHER_COST)
    return total


class Progress:
    """A one-line progress bar on stderr: cases done, rate, ETA."""

    def __init__(self, total: int, done: int = 0, stream=None):
        self.total, self.done = total, done
        self.stream = sys.stderr if stream is None else stream  # the current stderr
        self.t0, self.base = time.perf_counter(), done

    def update(self, n: int, label: str = "") -> None:
        self.done += n
        el = time.perf_counter() - self.t0
        rate = (self.done - self.base) / el if el > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta = f"{left / 60:.0f}m{left % 60:02.0f}s" if left == left else "?"
        frac = self.done / max(self.total, 1)
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        self.stream.write(f"\r[{bar}] {self.done}/{self.total} cases  {rate:.1f}/s  ETA {eta}  "
                          f"{label[:40]:40s}")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def chunk_list(groups, chunk: int) -> list:
    """Every chunk of a sweep, in store order: (group, chunk index, rows)."""
    return [(g, ci, g.rows[s:s + chunk]) for g in groups
            for ci, s in enumerate(range(0, len(g.rows), chunk))]


def chunk_cost(g, n_rows: int, duration_s: float) -> float:
    """Estimated seconds of one chunk (the --dry-run cost model, without compilation)."""
    return n_rows * duration_s * DEFAULT_COST.get(g.solver, OTHER_COST)


def shares(todo, duration_s: float, count: int) -> list[int]:
    """The process that computes each chunk of ``todo`` (``distributed.split`` by cost)."""
    from .distributed import split

    return split([chunk_cost(g, len(rows), duration_s) for g, _, rows in todo], count)


def _n(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


#: test hook: a process SIGKILLs itself after writing this many chunks (tests of resume)
_KILL_AFTER = "_GIMBAL_JAX_TEST_KILL_AFTER_CHUNKS"


def _prepare_store(out_dir: str, todo, metric_names) -> list[int]:
    """Remove stale temporaries, corrupt chunks and chunks of another chunk size;
    returns the indices in ``todo`` of the chunks still to compute."""
    import glob

    from .store import chunk_problem, remove_stale_temps
    remove_stale_temps(out_dir)
    for g, ci, rows in todo:   # a corrupt chunk (disk full, kill mid-write …) is recomputed
        path = chunk_path(out_dir, g.index, ci)
        if os.path.exists(path):
            why = chunk_problem(path, [r["case"] for r in rows], metric_names)
            if why:
                print(f"sweep: {why}; recomputing it")
                os.remove(path)
    keep = {chunk_path(out_dir, g.index, ci) for g, ci, _ in todo}
    for path in glob.glob(os.path.join(out_dir, "chunks", "g*-c*.npz")):
        if path not in keep:   # left by a run with another chunk size
            os.remove(path)
    return [k for k, (g, ci, _) in enumerate(todo)
            if not os.path.exists(chunk_path(out_dir, g.index, ci))]


def _relative(path: str, out_dir: str) -> str:
    """``path`` relative to the sweep folder (absolute where that is impossible: another
    drive on Windows)."""
    try:
        return os.path.relpath(os.path.abspath(path), os.path.abspath(out_dir))
    except ValueError:
        return os.path.abspath(path)


def run_sweep(spec_path: str, out_dir: str, *, progress: bool = True, chunk_size=None,
              processes=None, fresh_source: bool = False) -> list:
    """Run (or resume) a sweep into ``out_dir``; returns the result table.

    fresh_source: refuse (:class:`~.store.ForeignStore`) a folder computed by other
    gimbal_jax source of the same version, instead of keeping its finished chunks
    (``reproduce``: a report is computed by the code that writes it).

    processes: this process's :class:`~.distributed.Processes` in a ``jax.distributed``
    run (default: a one-process run).  Each process computes its share of the missing
    chunks on its local devices; process 0 writes the manifest first and merges the
    results last (see :mod:`.distributed`)."""
    import jax

    from .. import __version__
    from ..base import software_versions, source_digest
    from ..model.plant import plant_model_from_config
    from ..sim.batch import run_batch
    from ..sim.loop import SimSpec
    from ..sim.summary import SCALAR_METRICS
    from .distributed import (DONE_TIMEOUT_S, MERGE_TIMEOUT_S, PLAN_TIMEOUT_S, SINGLE,
                              decode_plan, encode_plan)

    procs = processes or SINGLE
    sp, base, cfg, groups = plan(spec_path)
    with open(base) as fh:
        base_text = fh.read()
    manifest = {
        # paths relative to the sweep folder: the store names no folder of this machine
        "created": now(), "spec_path": _relative(spec_path, out_dir), "spec": to_dict(sp),
        "base_config": _relative(base, out_dir), "fingerprint": spec_fingerprint(
            sp, base_text, "float64" if jax.config.jax_enable_x64 else "float32"),
        **software_versions(), "source": source_digest(),
        "devices": [str(d) for d in jax.devices()],
        "groups": [{"index": g.index, "label": g.label, "cases": len(g.rows)} for g in groups],
        "n_cases": sum(len(g.rows) for g in groups),
    }
    if procs.count > 1:
        manifest["processes"] = procs.count
    chunk = chunk_size or sp.chunk_size
    todo = chunk_list(groups, chunk)
    metric_names = list(SCALAR_METRICS)
    layout = {"fingerprint": manifest["fingerprint"], "chunk": chunk, "chunks": len(todo)}
    # process 0 alone touches the manifest and cleans the store, before anyone writes
    if procs.index == 0:
        try:
            held = open_store(out_dir, manifest)
            if fresh_source and held.get("source", manifest["source"]) != manifest["source"]:
                from .store import ForeignStore
                raise ForeignStore(f"{out_dir} was computed by other gimbal_jax source "
                                   f"(digest {held['source']}, now {manifest['source']}); "
                                   f"its results are not this code's")
            if held.get("source", manifest["source"]) != manifest["source"]:
                # same version numbers (open_store checked them), other code: a developer's
                # edit; the finished chunks are kept, and said so
                print(f"sweep: note: {out_dir} was computed by other gimbal_jax source "
                      f"(digest {held['source']}, now {manifest['source']}, same version "
                      f"{__version__}); its finished chunks are kept: delete the folder to "
                      f"recompute them")
            missing = _prepare_store(out_dir, todo, metric_names)
        except BaseException as e:
            procs.publish("sweep/plan", encode_plan(error=" ".join(str(e).split())
                                                    or type(e).__name__))
            raise
        procs.publish("sweep/plan", encode_plan(missing, layout=layout))
    else:
        missing = decode_plan(procs.fetch("sweep/plan", PLAN_TIMEOUT_S, "sweep plan"), layout)
    owner = shares([todo[k] for k in missing], sp.simulation.duration_s, procs.count)
    mine = [todo[k] for k, o in zip(missing, owner) if o == procs.index]
    devices = jax.local_devices() if procs.count > 1 else None
    plant = plant_model_from_config(cfg)
    from ..sim.controller import controller_from_config
    ctl = controller_from_config(cfg, plant, 1.0 / cfg.hardware.control_rate_hz)
    total = sum(len(rows) for _, _, rows in mine)
    if procs.count == 1:
        total, done = manifest["n_cases"], manifest["n_cases"] - total
    else:
        done = 0
    bar = Progress(total, done) if progress and procs.index == 0 else None
    if bar:
        bar.update(0, "resuming" if done else "compiling")
    from ..sim.batch import shared_leaves

    kill_after = int(os.environ.get(_KILL_AFTER, "0") or 0)
    # On an accelerator one call runs as many store chunks (of one group) as fit in device
    # memory (sim/chunking.py); on CPU one chunk per call, the measured CPU rule.
    from ..sim.batch import auto_chunk
    from ..sim.chunking import on_cpu
    pack = not on_cpu(devices or jax.devices())
    shared = {}  # per group: which case leaves are constant over the whole group
    per_call = {}  # per group: cases per call on an accelerator
    written, i = 0, 0
    while i < len(mine):
        g = mine[i][0]
        spec = SimSpec(solver=g.solver, solver_static=tuple(sorted(g.static.items())), **g.sim)
        if g.index not in shared:
            shared[g.index] = shared_leaves(build_cases(g, g.rows, plant, controller=ctl))
        part = [mine[i]]
        if pack:
            if g.index not in per_call:
                per_call[g.index] = auto_chunk(spec, build_cases(g, mine[i][2], plant,
                                                                 controller=ctl),
                                               devices, shared[g.index])
            n = len(mine[i][2])
            while (i + len(part) < len(mine) and mine[i + len(part)][0] is g
                   and n + len(mine[i + len(part)][2]) <= per_call[g.index]):
                n += len(mine[i + len(part)][2])
                part.append(mine[i + len(part)])
        i += len(part)
        rows = [r for _, _, rs in part for r in rs]
        cases = build_cases(g, rows, plant, controller=ctl)
        metrics = run_batch(spec, cases, chunk_size=per_call[g.index] if pack else chunk,
                            shared=shared[g.index], devices=devices)
        start = 0
        for _, ci, rs in part:
            stop = start + len(rs)
            write_chunk(out_dir, g.index, ci, [r["case"] for r in rs],
                        jax.tree.map(lambda x: x[start:stop], metrics))
            start = stop
            written += 1
            if bar:
                bar.update(len(rs), g.label)
            if kill_after and written >= kill_after:
                import signal
                os.kill(os.getpid(), signal.SIGKILL)
    if bar:
        bar.close()
    rows = [r for g in groups for r in g.rows]
    if procs.count == 1:
        return assemble(out_dir, rows, metric_names)
    print(f"sweep: process {procs.index}/{procs.count}: {_n(len(mine), 'chunk')} "
          f"({sum(len(r) for _, _, r in mine)} cases) written; waiting for the others",
          file=sys.stderr, flush=True)
    procs.barrier("sweep/chunks-done", DONE_TIMEOUT_S, "waiting for the other processes")
    table = assemble(out_dir, rows, metric_names) if procs.index == 0 else None
    procs.barrier("sweep/merged", MERGE_TIMEOUT_S, "waiting for process 0's merge")
    if table is None:
        from .store import load_results
        table = load_results(out_dir)
    return table
