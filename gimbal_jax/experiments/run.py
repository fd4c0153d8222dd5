"""Running a sweep: groups → fixed-size chunks → the store, resumable."""
from __future__ import annotations

import os
import sys
import time

from ..config.schema import ConfigError, to_dict
from .expand import build_cases, expand
from .spec import load_spec, spec_fingerprint
from .store import assemble, chunk_path, now, open_store, write_chunk

#: rough cost (s per simulated second per case, batches of ~100) and compile time per
#: group (s), measured on the 2-core CI machine with `gimbal-jax reproduce` (180 cases
#: of 8 s in ~5 min); used by --dry-run
DEFAULT_COST = {"analytic": 0.01, "fabrik": 0.05}
OTHER_COST = 0.07
COMPILE_S = 40.0


def plan(spec_path: str):
    from ..config import load_config

    sp, base = load_spec(spec_path)
    cfg = load_config(base)
    try:
        groups = expand(sp, cfg.hardware.control_rate_hz, cfg.gimbal.n_joints, cfg.controller)
    except ConfigError as e:
        raise e.with_file(spec_path) from None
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


def run_sweep(spec_path: str, out_dir: str, *, progress: bool = True, chunk_size=None) -> list:
    import jax

    from .. import __version__
    from ..model.plant import plant_model_from_config
    from ..sim.batch import run_batch
    from ..sim.loop import SimSpec
    from ..sim.summary import SCALAR_METRICS

    sp, base, cfg, groups = plan(spec_path)
    with open(base) as fh:
        base_text = fh.read()
    manifest = {
        "created": now(), "spec_path": os.path.abspath(spec_path), "spec": to_dict(sp),
        "base_config": base, "fingerprint": spec_fingerprint(
            sp, base_text, "float64" if jax.config.jax_enable_x64 else "float32"),
        "gimbal_jax": __version__, "jax": jax.__version__,
        "devices": [str(d) for d in jax.devices()],
        "groups": [{"index": g.index, "label": g.label, "cases": len(g.rows)} for g in groups],
        "n_cases": sum(len(g.rows) for g in groups),
    }
    open_store(out_dir, manifest)
    chunk = chunk_size or sp.chunk_size
    plant = plant_model_from_config(cfg)
    from ..sim.controller import controller_from_config
    ctl = controller_from_config(cfg, plant, 1.0 / cfg.hardware.control_rate_hz)
    todo = [(g, ci, g.rows[s:s + chunk]) for g in groups
            for ci, s in enumerate(range(0, len(g.rows), chunk))]
    from .store import chunk_problem, remove_stale_temps
    remove_stale_temps(out_dir)
    for g, ci, rows in todo:   # a corrupt chunk (disk full, kill mid-write …) is recomputed
        path = chunk_path(out_dir, g.index, ci)
        if os.path.exists(path):
            why = chunk_problem(path, [r["case"] for r in rows], list(SCALAR_METRICS))
            if why:
                print(f"sweep: {why}; recomputing it")
                os.remove(path)
    import glob
    keep = {chunk_path(out_dir, g.index, ci) for g, ci, _ in todo}
    for path in glob.glob(os.path.join(out_dir, "chunks", "g*-c*.npz")):
        if path not in keep:   # left by a run with another chunk size
            os.remove(path)
    done = sum(len(rows) for g, ci, rows in todo if os.path.exists(chunk_path(out_dir, g.index, ci)))
    bar = Progress(manifest["n_cases"], done) if progress else None
    if bar:
        bar.update(0, "resuming" if done else "compiling")
    from ..sim.batch import shared_leaves

    shared = {}  # per group: which case leaves are constant over the whole group
    for g, ci, rows in todo:
        if os.path.exists(chunk_path(out_dir, g.index, ci)):
            continue
        spec = SimSpec(solver=g.solver, solver_static=tuple(sorted(g.static.items())), **g.sim)
        if g.index not in shared:
            shared[g.index] = shared_leaves(build_cases(g, g.rows, plant, controller=ctl))
        cases = build_cases(g, rows, plant, controller=ctl)
        metrics = run_batch(spec, cases, chunk_size=chunk, shared=shared[g.index])
        write_chunk(out_dir, g.index, ci, [r["case"] for r in rows], metrics)
        if bar:
            bar.update(len(rows), g.label)
    if bar:
        bar.close()
    rows = [r for g in groups for r in g.rows]
    return assemble(out_dir, rows, list(SCALAR_METRICS))
