"""Cold-start IK convergence and complexity (issue 29 claims 1, 5 and 7; paper §3, Fig. 2,
Table 3 and the complexity paragraph after it).

Two studies, each described by a YAML spec under ``sweeps/`` (validated by
config/schema.py: a bad key or value is one :class:`ConfigError` naming file and key):

* :func:`run_convergence` (``sweeps/ik_convergence.yaml``): every solver from the same
  fixed far initial guess (a *cold* start: no previous solution to warm-start from),
  the best pointing error after each iteration and the objective evaluations spent,
  median and IQR over targets, and the iterations (and evaluations) to a stated plateau
  per target with paired ratios DE/GA and DE/hybrid and their 95 % intervals.
* :func:`run_complexity` (``sweeps/ik_complexity.yaml``): median time per solve of FABRIK
  and DE against the joint count n (synthetic revolute chains), of DE against the
  population size N and the generations G; a log-log slope per repeat with a 95 %
  interval over repeats; and exact, deterministic counts: the objective evaluations a DE
  solve reports (N (G + 1)), the pointing-error evaluations (``atan2``) and the array
  elements produced by one traced iteration (jaxpr), against n, N and G.

Claims rows and the report section: :mod:`.ik_study_report` (:func:`claim_rows`,
:func:`section`, re-exported here).
"""
from __future__ import annotations

import collections
import io
import json
import math
import os
import time
from dataclasses import dataclass

import numpy as np

from ..config.schema import ConfigError, parse, spec, to_dict
from ..experiments import stats

#: the solvers the convergence study knows how to run for a budget of B iterations
CONVERGENCE_SOLVERS = ("fabrik", "de", "hybrid", "pso", "ga")
#: the quick size (tests, smoke runs): targets and iteration budget
QUICK_TARGETS, QUICK_ITERATIONS = 6, 30
CONVERGENCE_FILE, CONVERGENCE_CURVES = "ik_convergence.json", "ik_convergence.npz"
COMPLEXITY_FILE = "ik_complexity.json"


# --------------------------------------------------------------------------- specs

@dataclass(frozen=True)
class Targets:
    source: str = spec("reference", choices=("reference", "random"),
                       doc="the shipped reference targets (gimbal_jax/data/targets_2axis.npz, "
                           "a random subset drawn with seed) or random workspace draws")
    count: int = spec(64, ge=2, le=2000)
    seed: int = spec(0, ge=0)
    range_m: tuple[float, ...] = spec((0.5, 20.0), length=2, gt=0, increasing=True,
                                      doc="m, log-uniform target range of random draws")


@dataclass(frozen=True)
class Plateau:
    threshold_rad: float = spec(1e-4, gt=0, doc="rad; paper Table 1's convergence threshold")
    factor: float | None = spec(None, gt=1,
                                doc="also count a target on its plateau once its best error "
                                    "stays within factor × its final error (null: off)")


@dataclass(frozen=True)
class ConvergenceSpec:
    kind: str = spec(choices=("ik_convergence",))
    gimbal: str = spec("../configs/gimbal/two_axis.yaml", doc="config, relative to the spec")
    solvers: tuple[str, ...] = spec(CONVERGENCE_SOLVERS, min_items=1,
                                    choices=CONVERGENCE_SOLVERS)
    targets: Targets = spec(Targets())
    initial_fraction: float = spec(0.05, ge=0, le=1,
                                   doc="cold start q0_i = lo_i + f (hi_i - lo_i), every target")
    iterations: int = spec(200, ge=2, le=5000, doc="budget B of every solver (total over "
                                                   "the hybrid's stages)")
    population: int = spec(50, ge=4, le=2000, doc="DE, GA, PSO, hybrid (paper Table 1: 50)")
    fabrik_iterations: int = spec(15, ge=1, le=500, doc="the hybrid's FABRIK stage (Table 1)")
    seed: int = spec(0, ge=0, doc="root key of the solvers' random numbers")
    plateau: Plateau = spec(Plateau())
    description: str = spec("")

    def __validate__(self, path):
        if len(set(self.solvers)) != len(self.solvers):
            raise ConfigError("solvers", f"a solver is listed twice: {list(self.solvers)}")


@dataclass(frozen=True)
class ComplexitySpec:
    kind: str = spec(choices=("ik_complexity",))
    joints: tuple[int, ...] = spec((2, 3, 4, 6), min_items=2, ge=2, le=16)
    populations: tuple[int, ...] = spec((10, 50, 200), min_items=2, ge=4, le=4000)
    generations: tuple[int, ...] = spec((10, 25, 50), min_items=2, ge=1, le=2000)
    population: int = spec(50, ge=4, le=4000, doc="N held fixed while n or G vary")
    generation: int = spec(25, ge=1, le=2000, doc="G held fixed while n or N vary")
    base_joints: int = spec(2, ge=2, le=16, doc="n held fixed while N or G vary")
    fabrik_iterations: int = spec(15, ge=1, le=500)
    batch: int = spec(64, ge=1, le=4096, doc="targets per timed call")
    calls: int = spec(3, ge=1, le=100, doc="timed calls per repeat (their median)")
    repeats: int = spec(5, ge=2, le=200, doc="distinct repeats: the slopes' interval")
    seed: int = spec(0, ge=0)
    range_m: tuple[float, ...] = spec((0.5, 20.0), length=2, gt=0, increasing=True)
    initial_fraction: float = spec(0.05, ge=0, le=1)
    description: str = spec("")

    def __validate__(self, path):
        for key in ("joints", "populations", "generations"):
            v = getattr(self, key)
            if list(v) != sorted(set(v)):
                raise ConfigError(key, f"expected distinct values in increasing order, "
                                       f"found {list(v)}")


def _load(path: str, cls):
    from ..config.loader import read_yaml
    data = read_yaml(path)
    try:
        return parse(cls, data)
    except ConfigError as e:
        raise e.with_file(os.fspath(path)) from None


def load_convergence_spec(path: str) -> tuple[ConvergenceSpec, str]:
    """(spec, absolute path of its gimbal config); one ConfigError naming the file else."""
    sp = _load(path, ConvergenceSpec)
    cfg = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), sp.gimbal))
    if not os.path.isfile(cfg):
        raise ConfigError("gimbal", f"file not found: {cfg}", file=os.fspath(path))
    return sp, cfg


def load_complexity_spec(path: str) -> ComplexitySpec:
    return _load(path, ComplexitySpec)


# --------------------------------------------------------------------------- problems

def synthetic_chain(n: int):
    """A synthetic n-joint revolute pointing chain, built through the gimbal config
    (config/gimbal.py) and :func:`model.chain_from_config`: axes cycling z, y, x from
    the base, joint i > 0 at (0.02, 0, 0.03) m from its parent, limits ±170° for joint 0
    and ±80° for the others, camera (0.02, 0, 0.01) m, LOS +x (n ≥ 2)."""
    from ..config import Gimbal
    from ..model import chain_from_config
    axes = ((0, 0, 1), (0, 1, 0), (1, 0, 0))
    joints = [{"name": f"j{i}", "axis": list(axes[i % 3]),
               "origin": [0.0, 0.0, 0.0] if i == 0 else [0.02, 0.0, 0.03],
               "limits_deg": [-170.0, 170.0] if i == 0 else [-80.0, 80.0]} for i in range(n)]
    g = parse(Gimbal, {"joints": joints, "camera": {"origin": [0.02, 0.0, 0.01],
                                                    "los": [1, 0, 0]}})
    return chain_from_config(g)


def random_targets(chain, count: int, seed: int, range_m) -> np.ndarray:
    """(count, 3) m: q uniform inside the limits, the point at a log-uniform range
    (range_m) along the LOS from the camera (model/geometry.camera_ray)."""
    import jax.numpy as jnp
    from ..model.geometry import camera_ray
    rng = np.random.default_rng(seed)
    lim = np.asarray(chain.limits, np.float64)
    q = lim[:, 0] + rng.random((count, chain.n_joints)) * (lim[:, 1] - lim[:, 0])
    r = np.exp(rng.uniform(math.log(range_m[0]), math.log(range_m[1]), count))
    cam, los = camera_ray(chain, jnp.asarray(q, chain.origins.dtype))
    return np.asarray(cam, np.float64) + r[:, None] * np.asarray(los, np.float64)


def cold_start(chain, fraction: float, count: int) -> np.ndarray:
    """(count, n) rad: the fixed far initial guess q0_i = lo_i + fraction (hi_i - lo_i)."""
    lim = np.asarray(chain.limits, np.float64)
    return np.tile(lim[:, 0] + fraction * (lim[:, 1] - lim[:, 0]), (count, 1))


def _static(name: str, budget: int, pop: int, fabrik_iterations: int) -> dict:
    """Static configuration of ``name`` for a budget of ``budget`` iterations."""
    return {"fabrik": dict(max_iterations=budget),
            "de": dict(pop_size=pop, generations=budget),
            "ga": dict(pop_size=pop, generations=budget),
            "pso": dict(pop_size=pop, iterations=budget),
            "hybrid": dict(pop_size=pop, generations=budget,
                           fabrik_iterations=fabrik_iterations, polish_steps=0)}[name]


def full_budget_params(solver, n_joints: int):
    """The solver's default parameters with its stopping tolerance at -1 rad, so it runs
    its whole budget (fixed work; history never filled forward); the hybrid keeps its
    FABRIK stage's own tolerance (Alg. 1: FABRIK to tolerance, then DE).  GA's mutation
    probability is 1/n for an n-joint chain."""
    import jax.numpy as jnp
    p = solver.default_params()
    never = jnp.asarray(-1.0)
    if solver.name == "hybrid":
        return p._replace(de=p.de._replace(tol=never))
    if solver.name == "ga":
        p = p._replace(mutation_prob=jnp.asarray(1.0 / n_joints))
    return p._replace(tol=never)


# --------------------------------------------------------------------------- plateau

def plateau_index(curves: np.ndarray, threshold: float, factor: float | None = None
                  ) -> np.ndarray:
    """Iterations to the plateau, per row of ``curves`` (T, B) of best error (rad) after
    iterations 1..B: the first iteration k after which the error stays at or below
    max(threshold, factor × the row's final error) (factor None: threshold alone) for
    every later iteration of the budget.  NaN where the last iteration is above it
    (censored: not reached within the budget).  Returns (T,) float, values 1..B."""
    c = np.asarray(curves, np.float64)
    if c.ndim != 2 or c.shape[1] == 0:
        raise ValueError(f"curves must be (targets, iterations), got shape {c.shape}")
    level = np.full(c.shape[0], float(threshold))
    if factor is not None:
        level = np.maximum(level, float(factor) * c[:, -1])
    above = ~(c <= level[:, None])                      # NaN counts as above
    b = c.shape[1]
    last_above = np.where(above.any(axis=1), b - 1 - np.argmax(above[:, ::-1], axis=1), -1)
    out = (last_above + 2).astype(np.float64)            # 1-based iteration after it
    out[above[:, -1]] = np.nan
    return out


def at_index(values: np.ndarray, k: np.ndarray) -> np.ndarray:
    """values[t, k_t - 1] per row (k 1-based, NaN → NaN): e.g. evaluations at the plateau."""
    v = np.asarray(values, np.float64)
    ok = np.isfinite(k)
    out = np.full(v.shape[0], np.nan)
    idx = np.where(ok, k, 1).astype(np.int64) - 1
    out[ok] = v[np.arange(v.shape[0]), idx][ok]
    return out


def paired_ratio(x, y, *, seed: int = 0) -> dict:
    """mean(y) / mean(x) over paired targets with its 95 % interval: stats.relative_change
    (x, y) plus 1 (the ratio interval of that function; pairs with a NaN dropped)."""
    rc = stats.relative_change(x, y, seed=seed)
    return {"estimate": rc["estimate"] + 1.0, "ci_low": rc["ci_low"] + 1.0,
            "ci_high": rc["ci_high"] + 1.0, "n_pairs": rc["n_pairs"],
            "ci_label": rc["ci_label"], "ci_method": rc["ci_method"],
            "mean_x": rc["mean_x"], "mean_y": rc["mean_y"]}


def _censor(k: np.ndarray, budget: int) -> np.ndarray:
    """Censored (NaN) iteration counts set to the budget: a lower bound."""
    return np.where(np.isfinite(k), k, float(budget))


def _quantiles(a: np.ndarray) -> dict:
    """Median and IQR over targets (axis 0) of (T, K), NaN left out (an all-NaN column
    stays NaN)."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # all-NaN columns
        q = np.nanpercentile(a, [25, 50, 75], axis=0)
    return {"q25": q[0], "median": q[1], "q75": q[2]}


def _plain(obj):
    """NumPy arrays and scalars → lists and Python numbers, recursively (what the JSON
    file holds, so the returned summary and the reloaded one are the same data)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def evaluation_grid(cum_evals: dict, points: int = 80) -> np.ndarray:
    """A log-spaced grid of evaluation counts covering every solver's curves."""
    lo = min(float(np.min(e)) for e in cum_evals.values())
    hi = max(float(np.max(e)) for e in cum_evals.values())
    return np.unique(np.round(np.geomspace(max(lo, 1.0), max(hi, lo + 1), points)))


def error_at_evaluations(curves: np.ndarray, cum_evals: np.ndarray, grid: np.ndarray
                         ) -> np.ndarray:
    """(T, len(grid)): each target's best error after the last iteration whose cumulative
    evaluations are ≤ the grid value (a step function); NaN before its first iteration
    and past its budget."""
    out = np.full((curves.shape[0], grid.size), np.nan)
    for t in range(curves.shape[0]):
        k = np.searchsorted(cum_evals[t], grid, side="right") - 1
        ok = (k >= 0) & (grid <= cum_evals[t, -1])
        out[t, ok] = curves[t, k[ok]]
    return out


# --------------------------------------------------------------------------- convergence

def _write_json(path: str, obj) -> None:
    from ..base import json_safe
    from ..cli.common import atomic_write
    text = json.dumps(json_safe(obj), indent=1, allow_nan=False)
    atomic_write(path, lambda fh: fh.write(text), text=True)


def _write_npz(path: str, arrays: dict) -> None:
    from ..cli.common import atomic_write
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write(path, lambda fh: fh.write(buf.getvalue()))


def _solver_curves(name, chain, targets, q0, keys, budget, pop, f_its):
    """(curves (T, B) rad, cumulative evaluations (T, B), extra) of one solver, cold start.

    The hybrid's curve is its FABRIK stage's iterations (the standalone FABRIK solver with
    the hybrid's tolerance and iteration limit from the same q0: the same computation,
    checked against the hybrid's own stage count) followed by its DE generations, cut at
    ``budget`` total iterations; evaluations as the solvers count them: n + 1 FK per
    FABRIK iteration, P per generation plus P for the first population.
    """
    import jax
    from ..solvers import get_solver, solve_batch
    n = chain.n_joints
    s = get_solver(name, **_static(name, budget, pop, f_its))
    r = jax.device_get(solve_batch(s, chain, targets, q0, keys=keys,
                                   params=full_budget_params(s, n)))
    hist = np.asarray(r.history, np.float64)
    T = hist.shape[0]
    k = np.arange(1, budget + 1, dtype=np.float64)[None, :]
    extra = {"evaluations_reported": np.asarray(r.evaluations)}
    if name == "fabrik":
        return hist, np.broadcast_to(k * (n + 1), hist.shape).copy(), extra
    if name != "hybrid":
        return hist, np.broadcast_to(pop * (k + 1), hist.shape).copy(), extra
    fab = get_solver("fabrik", max_iterations=f_its)
    rf = jax.device_get(solve_batch(fab, chain, targets, q0, keys=keys))
    f_it = np.asarray(r.stage_iterations)[:, 0].astype(np.int64)
    extra["fabrik_stage_mismatch"] = int(np.sum(np.asarray(rf.iterations) != f_it))
    extra["fabrik_stage_iterations"] = f_it
    fh = np.asarray(rf.history, np.float64)
    idx = np.arange(budget)[None, :]
    in_fab = idx < f_it[:, None]
    g = np.clip(idx - f_it[:, None], 0, budget - 1)     # DE generation index
    curves = np.where(in_fab, fh[np.arange(T)[:, None], np.minimum(idx, f_its - 1)],
                      hist[np.arange(T)[:, None], g])
    evals = np.where(in_fab, (idx + 1) * (n + 1), f_it[:, None] * (n + 1) + pop * (g + 2))
    return curves, evals.astype(np.float64), extra


def summarise_convergence(curves: dict, evals: dict, threshold: float,
                          factor: float | None = None, fabrik_stage=None) -> dict:
    """Per-solver plateau statistics and the paired ratios from the curves.

    curves: name → (T, B) best error (rad) after iterations 1..B, the same T targets in
    the same order for every solver (the pairing); evals: name → (T, B) cumulative
    objective evaluations; threshold, factor: :func:`plateau_index`; fabrik_stage: (T,)
    the hybrid's FABRIK-stage iterations, or None.  Censored targets count as the
    budget B (iterations) or the evaluations spent by B (a lower bound) in the means
    and ratios.  Returns {"solvers", "ratios", "evaluation_grid"} (see run_convergence).
    """
    per = {}
    for name, c in curves.items():
        c = np.asarray(c, np.float64)
        e = np.asarray(evals[name], np.float64)
        budget = c.shape[1]
        k = plateau_index(c, threshold, factor)
        ev = at_index(e, k)
        per[name] = {"iterations_to_plateau": k, "evaluations_to_plateau": ev,
                     "censored": int(np.sum(~np.isfinite(k))),
                     "final_error_rad": c[:, -1],
                     "plateau_iterations": stats.describe(_censor(k, budget)),
                     "plateau_evaluations": stats.describe(
                         np.where(np.isfinite(ev), ev, e[:, -1])),
                     "reached_threshold": float(np.mean(c[:, -1] <= threshold)),
                     "curve_iter": _quantiles(c)}
        if name == "hybrid" and fabrik_stage is not None:
            per[name]["fabrik_stage_iterations"] = stats.describe(
                np.asarray(fabrik_stage, np.float64))
    grid = evaluation_grid(evals)
    for name in curves:
        per[name]["curve_evals"] = _quantiles(error_at_evaluations(
            np.asarray(curves[name], np.float64), np.asarray(evals[name], np.float64), grid))
    ratios = {}
    for key, fast, slow in (("de_vs_ga", "de", "ga"), ("hybrid_vs_de", "hybrid", "de")):
        if fast in per and slow in per:
            a, b = per[fast], per[slow]
            ba, bb = np.shape(curves[fast])[1], np.shape(curves[slow])[1]
            ea, eb = np.asarray(evals[fast])[:, -1], np.asarray(evals[slow])[:, -1]
            ratios[key] = {
                "iterations": paired_ratio(_censor(a["iterations_to_plateau"], ba),
                                           _censor(b["iterations_to_plateau"], bb)),
                "evaluations": paired_ratio(
                    np.where(np.isfinite(a["evaluations_to_plateau"]),
                             a["evaluations_to_plateau"], ea),
                    np.where(np.isfinite(b["evaluations_to_plateau"]),
                             b["evaluations_to_plateau"], eb)),
                "censored": {fast: a["censored"], slow: b["censored"]}}
    return {"solvers": per, "ratios": ratios, "evaluation_grid": grid}


def run_convergence(spec_path: str, out_dir: str, *, quick: bool = False,
                    targets: int | None = None, iterations: int | None = None) -> dict:
    """Run the cold-start convergence study of ``spec_path`` and store it in ``out_dir``
    (``ik_convergence.json``: the summary returned here; ``ik_convergence.npz``: the
    per-target curves), both written atomically.

    ``quick`` (or ``targets``/``iterations``) overrides the size: QUICK_TARGETS targets
    and QUICK_ITERATIONS iterations.  Returns a dict: ``setting`` (words and numbers of
    the protocol), ``solvers`` → per solver ``iterations_to_plateau`` and
    ``evaluations_to_plateau`` (T,) (NaN: censored), ``censored``, ``final_error_rad``,
    ``plateau_iterations`` / ``plateau_evaluations`` (stats.describe of the counts with
    censored ones at the budget), the median/IQR curves against iteration
    (``curve_iter``) and against evaluations (``curve_evals`` on ``evaluation_grid``);
    ``ratios`` → ``de_vs_ga`` (GA / DE: DE's speed-up) and ``hybrid_vs_de`` (DE / hybrid)
    of iterations and evaluations, :func:`paired_ratio`; ``cost`` (targets, solves,
    wall_s).
    """
    import jax
    from ..base import example_targets_path
    from ..config import load_config
    from ..io.targets import load_targets
    from ..model import chain_from_config

    t_start = time.perf_counter()
    sp, cfg_path = load_convergence_spec(spec_path)
    count = targets or (QUICK_TARGETS if quick else sp.targets.count)
    budget = iterations or (QUICK_ITERATIONS if quick else sp.iterations)
    chain = chain_from_config(load_config(cfg_path).gimbal)
    n = chain.n_joints
    if sp.targets.source == "reference":
        ref = load_targets(example_targets_path())
        pick = np.sort(np.random.default_rng(sp.targets.seed).choice(
            ref.shape[0], size=min(count, ref.shape[0]), replace=False))
        pts = ref[pick]
        source = f"{pts.shape[0]} of the shipped reference targets (seed {sp.targets.seed})"
    else:
        pts = random_targets(chain, count, sp.targets.seed, sp.targets.range_m)
        source = (f"{count} random workspace targets (seed {sp.targets.seed}, range "
                  f"{sp.targets.range_m[0]:g}-{sp.targets.range_m[1]:g} m)")
    T = pts.shape[0]
    q0 = cold_start(chain, sp.initial_fraction, T)
    root = jax.random.key(sp.seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(np.arange(T))
    pl = sp.plateau
    curves, evals, fabrik_stage = {}, {}, None
    mismatch = None
    for name in sp.solvers:
        c, e, extra = _solver_curves(name, chain, pts, q0, keys, budget, sp.population,
                                     sp.fabrik_iterations)
        curves[name], evals[name] = c, e
        if name == "hybrid":
            mismatch = extra["fabrik_stage_mismatch"]
            fabrik_stage = extra["fabrik_stage_iterations"]
    summary = summarise_convergence(curves, evals, pl.threshold_rad, pl.factor, fabrik_stage)
    per, ratios, grid = summary["solvers"], summary["ratios"], summary["evaluation_grid"]
    q0_deg = np.degrees(q0[0])
    rule = (f"the first iteration after which the best pointing error stays ≤ "
            f"{pl.threshold_rad:g} rad" + (f" or within {pl.factor:g}× the target's final "
                                           f"error" if pl.factor else "")
            + f" to the end of the {budget}-iteration budget")
    setting = {
        "text": (f"cold start from q0 = ({', '.join(f'{v:.1f}' for v in q0_deg)})° for "
                 f"every target, {T} targets ({source}), {os.path.basename(cfg_path)}"),
        "targets": T, "source": source, "chain": os.path.basename(cfg_path),
        "n_joints": n, "q0_deg": q0_deg.tolist(), "budget": budget,
        "population": sp.population, "fabrik_iterations": sp.fabrik_iterations,
        "plateau_rule": rule, "threshold_rad": pl.threshold_rad, "factor": pl.factor,
        "hybrid": f"polish off (the paper's version), FABRIK stage ≤ {sp.fabrik_iterations} "
                  f"iterations to 1e-4 rad, then DE", "seed": sp.seed, "quick": quick}
    if sp.targets.source == "reference" and n == 2:
        # how far the cold start is: the largest joint distance from q0 to the shipped
        # exact solution q_ref, when q_ref solves this chain (the example geometry)
        import jax.numpy as jnp
        from ..model.geometry import camera_ray
        with np.load(example_targets_path()) as z:
            q_ref = z["q_ref"][pick]
        cam, los = (np.asarray(a, np.float64) for a in
                    camera_ray(chain, jnp.asarray(q_ref, chain.origins.dtype)))
        v = pts - cam
        err = np.arctan2(np.linalg.norm(np.cross(los, v), axis=1), np.sum(los * v, axis=1))
        if np.max(err) < 1e-4:
            dq = np.degrees(np.abs(q_ref - q0)).max(axis=1)
            setting["distance_to_solution_deg"] = {"median": float(np.median(dq)),
                                                   "min": float(dq.min())}
    wall = time.perf_counter() - t_start
    out = {"kind": "ik_convergence", "spec": to_dict(sp), "spec_path": os.fspath(spec_path),
           "setting": setting, "solvers": per, "ratios": ratios,
           "evaluation_grid": grid, "hybrid_fabrik_stage_mismatch": mismatch,
           "cost": {"targets": T, "solves": T * (len(sp.solvers) + ("hybrid" in per)),
                    "wall_s": wall}}
    out = _plain(out)
    os.makedirs(out_dir, exist_ok=True)
    _write_npz(os.path.join(out_dir, CONVERGENCE_CURVES),
               {**{f"curve_{k}": v for k, v in curves.items()},
                **{f"evals_{k}": v for k, v in evals.items()}, "targets": pts, "q0": q0})
    _write_json(os.path.join(out_dir, CONVERGENCE_FILE), out)
    return out


# --------------------------------------------------------------------------- complexity

def jaxpr_counts(fn, *args) -> dict:
    """Exact, deterministic work of one call of ``fn(*args)`` as traced: ``elements`` =
    the array elements produced by every primitive (sub-programs entered once: call it on
    a loop-free step), ``atan2`` = the pointing-error evaluations (one atan2 each,
    docs/conventions.md#pointing-error)."""
    import jax
    from jax.extend import core as jcore

    acc = collections.Counter()

    def walk(jaxpr):
        for e in jaxpr.eqns:
            subs = [v for v in e.params.values()
                    if isinstance(v, (jcore.ClosedJaxpr, jcore.Jaxpr))]
            for s in subs:
                walk(s.jaxpr if isinstance(s, jcore.ClosedJaxpr) else s)
            if not subs:
                acc[e.primitive.name] += sum(int(np.prod(v.aval.shape)) for v in e.outvars)

    walk(jax.make_jaxpr(fn)(*args).jaxpr)
    return {"elements": int(sum(acc.values())), "atan2": int(acc.get("atan2", 0))}


def _step_counts(name, chain, static, target, q0) -> dict:
    """jaxpr_counts of the solver's init and of one step (iteration / generation)."""
    import jax
    import jax.numpy as jnp
    from ..solvers import Problem, get_solver
    s = get_solver(name, **static)
    p = full_budget_params(s, chain.n_joints)
    pr = Problem(chain, jnp.asarray(target, chain.origins.dtype),
                 jnp.asarray(q0, chain.origins.dtype))
    key = jax.random.key(0)
    state = jax.eval_shape(lambda: s.init(pr, key, p))   # shapes only: nothing runs
    return {"init": jaxpr_counts(lambda: s.init(pr, key, p)),
            "step": jaxpr_counts(lambda st: s.step(pr, st, p), state)}


def loglog_slope(x, y) -> float:
    """Least-squares slope of log y on log x."""
    lx, ly = np.log(np.asarray(x, np.float64)), np.log(np.asarray(y, np.float64))
    return float(np.polyfit(lx, ly, 1)[0])


def run_complexity(spec_path: str, out_dir: str, *, quick: bool = False,
                   repeats: int | None = None) -> dict:
    """Run the complexity/timing study of ``spec_path``; store ``ik_complexity.json``
    (atomically) in ``out_dir``.

    Every solve runs its whole budget (tolerance -1 rad: fixed work), cold start,
    ``batch`` random workspace targets per jit(vmap(solve)) call, the median of ``calls``
    timed calls per repeat, repeats interleaved over the configurations.  ``quick``:
    joints / populations / generations cut to their first two values, batch 8, 1 call,
    2 repeats (or ``repeats``).

    Returns a dict: ``configs`` (rows: solver, n, N, G, ``ms_per_solve`` (repeats,),
    ``median_ms``, ``first_call_s`` (compilation and first run), ``evaluations`` reported, ``evaluations_expected``, counts per step);
    ``slopes`` → ``fabrik_joints``, ``de_joints``, ``de_population``, ``de_generations``,
    ``de_gnd`` (pooled over every DE configuration against log G·N·n): the per-repeat
    log-log slopes and stats.describe of them; ``counts`` → the exact slopes of the
    traced work (elements per iteration) against n and N, and the evaluation check
    (``de_evaluations_exact``: every DE solve reported N (G + 1) evaluations and one
    generation traces N pointing-error evaluations); ``cost``.
    """
    import jax
    from ..solvers import get_solver, solve_batch

    t_start = time.perf_counter()
    sp = load_complexity_spec(spec_path)
    cut = (lambda v: v[:2]) if quick else (lambda v: v)
    joints, pops, gens = cut(sp.joints), cut(sp.populations), cut(sp.generations)
    batch = 8 if quick else sp.batch
    calls = 1 if quick else sp.calls
    reps = repeats or (2 if quick else sp.repeats)
    N0, G0, n0 = sp.population, sp.generation, sp.base_joints
    configs = [("fabrik", n, None, sp.fabrik_iterations) for n in joints]
    configs += [("de", n, N0, G0) for n in joints]
    configs += [("de", n0, N, G0) for N in pops]
    configs += [("de", n0, N0, G) for G in gens]
    configs = list(dict.fromkeys(configs))            # unique, in order
    chains, problems = {}, {}
    for n in sorted({c[1] for c in configs}):
        ch = synthetic_chain(n)
        chains[n] = ch
        pts = random_targets(ch, batch, sp.seed + n, sp.range_m)
        root = jax.random.key(sp.seed)
        keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(np.arange(batch))
        problems[n] = (pts, cold_start(ch, sp.initial_fraction, batch), keys)
    rows, fns = [], []
    for name, n, N, G in configs:
        static = (dict(max_iterations=G) if name == "fabrik"
                  else dict(pop_size=N, generations=G))
        s = get_solver(name, **static)
        params = full_budget_params(s, n)
        pts, q0, keys = problems[n]
        run = (lambda s=s, ch=chains[n], pts=pts, q0=q0, keys=keys, params=params:
               solve_batch(s, ch, pts, q0, keys=keys, params=params))
        t0 = time.perf_counter()
        r = jax.device_get(run())                       # compile + first run
        first_s = time.perf_counter() - t0
        counts = _step_counts(name, chains[n], static, pts[0], q0[0])
        expected = G * (n + 1) if name == "fabrik" else N * (G + 1)
        rows.append({"solver": name, "n": n, "N": N, "G": G, "ms_per_solve": [],
                     "first_call_s": first_s,
                     "evaluations": np.unique(np.asarray(r.evaluations)).tolist(),
                     "evaluations_expected": expected, "iterations":
                     np.unique(np.asarray(r.iterations)).tolist(), "counts": counts})
        fns.append(run)
    for _ in range(reps):
        for row, run in zip(rows, fns):
            ts = []
            for _ in range(calls):
                t0 = time.perf_counter()
                jax.block_until_ready(run())
                ts.append(time.perf_counter() - t0)
            row["ms_per_solve"].append(1e3 * float(np.median(ts)) / batch)
    for row in rows:
        row["median_ms"] = float(np.median(row["ms_per_solve"]))

    def sel(name, **fixed):
        return [r for r in rows if r["solver"] == name
                and all(r[k] == v for k, v in fixed.items())]

    def slope(rs, x_of):
        rs = sorted(rs, key=x_of)
        per = [loglog_slope([x_of(r) for r in rs], [r["ms_per_solve"][i] for r in rs])
               for i in range(reps)]
        return {"per_repeat": per, "ci": stats.describe(per),
                "x": [x_of(r) for r in rs], "median_ms": [r["median_ms"] for r in rs]}

    de_all = sel("de")
    slopes = {"fabrik_joints": slope(sel("fabrik"), lambda r: r["n"]),
              "de_joints": slope(sel("de", N=N0, G=G0), lambda r: r["n"]),
              "de_population": slope(sel("de", n=n0, G=G0), lambda r: r["N"]),
              "de_generations": slope(sel("de", n=n0, N=N0), lambda r: r["G"]),
              "de_gnd": slope(de_all, lambda r: r["G"] * r["N"] * r["n"])}
    fab = sel("fabrik")
    de_n, de_N = sel("de", N=N0, G=G0), sel("de", n=n0, G=G0)
    counts = {
        "fabrik_elements_per_iteration": [r["counts"]["step"]["elements"] for r in fab],
        "fabrik_elements_slope_joints": loglog_slope(
            [r["n"] for r in fab], [r["counts"]["step"]["elements"] for r in fab]),
        "de_elements_per_generation_joints": [r["counts"]["step"]["elements"] for r in de_n],
        "de_elements_slope_joints": loglog_slope(
            [r["n"] for r in de_n], [r["counts"]["step"]["elements"] for r in de_n]),
        "de_elements_per_generation_population": [r["counts"]["step"]["elements"]
                                                  for r in de_N],
        "de_elements_slope_population": loglog_slope(
            [r["N"] for r in de_N], [r["counts"]["step"]["elements"] for r in de_N]),
        "de_evaluations_exact": all(
            r["evaluations"] == [r["N"] * (r["G"] + 1)] and r["iterations"] == [r["G"]]
            and r["counts"]["step"]["atan2"] == r["N"] for r in de_all),
        "fabrik_evaluations_exact": all(
            r["evaluations"] == [r["G"] * (r["n"] + 1)] for r in fab),
    }
    wall = time.perf_counter() - t_start
    out = {"kind": "ik_complexity", "spec": to_dict(sp), "spec_path": os.fspath(spec_path),
           "setting": {"text": (f"cold start (q0 = lo + {sp.initial_fraction:g} (hi - lo)), "
                                f"{batch} random workspace targets per call, synthetic "
                                f"revolute chains of {', '.join(map(str, joints))} joints, "
                                f"fixed work (tolerance off), {reps} repeats × {calls} calls"),
                       "batch": batch, "calls": calls, "repeats": reps, "quick": quick,
                       "joints": list(joints), "populations": list(pops),
                       "generations": list(gens), "N0": N0, "G0": G0, "n0": n0,
                       "fabrik_iterations": sp.fabrik_iterations},
           "configs": rows, "slopes": slopes, "counts": counts,
           "cost": {"configs": len(rows), "solves": len(rows) * batch * (1 + reps * calls),
                    "wall_s": wall,
                    "compile_s": float(sum(r["first_call_s"] for r in rows))}}
    out = _plain(out)
    os.makedirs(out_dir, exist_ok=True)
    _write_json(os.path.join(out_dir, COMPLEXITY_FILE), out)
    return out


def load_results(out_dir: str) -> tuple[dict | None, dict | None]:
    """(convergence, complexity) summaries stored in ``out_dir`` (None where absent);
    strict JSON, so NaN came back as None."""
    got = []
    for name in (CONVERGENCE_FILE, COMPLEXITY_FILE):
        path = os.path.join(out_dir, name)
        if os.path.isfile(path):
            with open(path, encoding="utf-8") as fh:
                got.append(json.load(fh))
        else:
            got.append(None)
    return got[0], got[1]


from .ik_study_report import claim_rows, section  # noqa: E402  (re-exported)

__all__ = ["ComplexitySpec", "ConvergenceSpec", "at_index", "claim_rows", "cold_start",
           "error_at_evaluations", "full_budget_params", "jaxpr_counts",
           "load_complexity_spec", "load_convergence_spec", "load_results", "loglog_slope",
           "paired_ratio", "plateau_index", "random_targets", "run_complexity",
           "run_convergence", "section", "summarise_convergence", "synthetic_chain"]
