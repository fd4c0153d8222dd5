"""The IK-only workspace check (issue 29 claims 3 and 4, paper sections 3.2–3.3): no
plant, no loop, the solvers alone.

* **Precision across the workspace and near the limits** ("DE … maintains more
  consistent precision across the entire workspace, with particularly impressive
  performance near joint limits").  Each *run* (seed) draws its own targets in joint
  space, so every run covers the workspace: a jittered grid over the joint ranges kept
  ``INTERIOR_MARGIN_DEG`` inside every stop, and a near-limit set with one joint drawn
  within ``NEAR_LIMIT_DEG`` of one of its stops (each stop in turn) and the other joints
  anywhere in range.  A target is the point ``DISTANCE_M`` along the camera's LOS at
  those joint angles, so it is reachable by construction.  Each solver solves every
  target from a **cold start** (q_prev = 0, the solver's own initial guess) and from a
  **warm start** (q_prev = the exact angles plus ``WARM_SD_DEG`` Gaussian noise per
  joint, about one IK period of a 45 °/s target).  Per run: the mean, SD and p95 over
  targets of the pointing error (deg, model/geometry.pointing_error of the returned q)
  — the spread is the claim's "consistency".
* **Time per solve, two against three joints** ("a slight increase in computation
  time proportional to the number of degrees of freedom"): the cold-start grid solves
  of each run timed one target after another (``lax.map`` inside one jitted call, no
  vmap: a vmapped while loop runs every lane to the slowest one), the 2-axis and the
  3-axis call of a run back to back so that both see the same machine load (paired by
  run).  The targets of the 3-axis call are the same points.
* **Oscillation when tracking near the limits** ("FABRIK tends to show oscillations"):
  each solver tracks the ``near_limits`` trajectory (and, for contrast, ``circular``)
  warm-started from its previous solution at the IK rate, IK only
  (solvers.tracking.track); the deviation from the exact solution (the analytic IK of
  the same targets) is scored by :func:`oscillation`.

Everything is returned as a plain dict of lists (JSON-able; the report's caller stores
it); :mod:`.workspace_claims` turns it into claim rows.
"""
from __future__ import annotations

import math
import time
from typing import Mapping, Sequence

import numpy as np

#: targets lie this far along the LOS (m): the trajectories' distance
DISTANCE_M = 10.0
#: the workspace grid stays this far inside every stop (deg)
INTERIOR_MARGIN_DEG = 5.0
#: a near-limit target has one joint within [NEAR_LIMIT_MIN_DEG, NEAR_LIMIT_DEG] of a stop
NEAR_LIMIT_DEG = 3.0
NEAR_LIMIT_MIN_DEG = 0.25
#: warm start: the exact angles plus this Gaussian SD per joint (deg)
WARM_SD_DEG = 1.0
#: sign reversals of increments smaller than this (deg) are not counted (float32 noise)
REVERSAL_DEADBAND_DEG = 1e-4
#: trajectories of the IK-only tracking check
TRACK_TRAJECTORIES = ("near_limits", "circular")

__all__ = ["DISTANCE_M", "INTERIOR_MARGIN_DEG", "NEAR_LIMIT_DEG", "REVERSAL_DEADBAND_DEG",
           "TRACK_TRAJECTORIES", "WARM_SD_DEG", "grid_angles", "ik_workspace",
           "near_limit_angles", "oscillation", "targets_at"]


# --------------------------------------------------------------------- the metric

def oscillation(x, deadband: float = 0.0) -> dict:
    """Oscillation of an evenly sampled sequence ``x`` (T,) or (T, n) (e.g. an IK
    solution's deviation from the exact one, deg, one row per IK period).

    * ``d2_rms``: √(mean over t of |x[t+1] − 2 x[t] + x[t−1]|²), the RMS length of the
      second difference (the columns as one vector; x's unit per sample²): 0 for any
      straight line, 4a for a ±a alternation of one column, so it reads chatter and not
      a steady offset or drift;
    * ``reversals``: the number of sign changes between consecutive increments
      x[t+1] − x[t] of one column, summed over columns, increments with
      |Δ| ≤ ``deadband`` left out (they carry no sign);
    * ``steps``: the increments per column (T − 1), so ``reversals / steps`` is a rate.

    NaN ``d2_rms`` (and 0 reversals) for T < 3.
    """
    a = np.asarray(x, np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"oscillation needs a (T,) or (T, n) sequence, got shape {a.shape}")
    T = a.shape[0]
    if T < 3:
        return {"d2_rms": math.nan, "reversals": 0, "steps": max(T - 1, 0)}
    d2 = a[2:] - 2.0 * a[1:-1] + a[:-2]
    d = np.diff(a, axis=0)
    rev = 0
    for col in d.T:
        s = np.sign(col[np.abs(col) > deadband])
        rev += int(np.count_nonzero(s[1:] != s[:-1]))
    return {"d2_rms": float(np.sqrt(np.mean(np.sum(d2 * d2, axis=1)))), "reversals": rev,
            "steps": T - 1}


# --------------------------------------------------------------------- the targets

def grid_angles(limits_rad, n_per_axis: int, rng: np.random.Generator,
                margin_deg: float = INTERIOR_MARGIN_DEG) -> np.ndarray:
    """(n_per_axis ** n, n) rad: one joint vector drawn uniformly in each cell of an
    n_per_axis-per-joint grid over [lo + margin, hi − margin] of every joint (a
    jittered grid: every cell of the workspace visited once per run)."""
    lim = np.asarray(limits_rad, np.float64)
    m = math.radians(margin_deg)
    lo, hi = lim[:, 0] + m, lim[:, 1] - m
    n = lim.shape[0]
    cells = np.stack(np.meshgrid(*[np.arange(n_per_axis)] * n, indexing="ij"), -1)
    cells = cells.reshape(-1, n).astype(np.float64)
    u = (cells + rng.uniform(size=cells.shape)) / n_per_axis
    return lo + u * (hi - lo)


def near_limit_angles(limits_rad, n_targets: int, rng: np.random.Generator,
                      near_deg: float = NEAR_LIMIT_DEG,
                      min_deg: float = NEAR_LIMIT_MIN_DEG) -> np.ndarray:
    """(n_targets, n) rad: target k has joint j = (k // 2) mod n within
    [min_deg, near_deg] of its lower (k even) or upper (k odd) stop, every other
    joint uniform over its range: each of the 2n stops gets an equal share."""
    lim = np.asarray(limits_rad, np.float64)
    n = lim.shape[0]
    q = lim[:, 0] + rng.uniform(size=(n_targets, n)) * (lim[:, 1] - lim[:, 0])
    gap = np.radians(rng.uniform(min_deg, near_deg, size=n_targets))
    k = np.arange(n_targets)
    j, upper = (k // 2) % n, (k % 2).astype(bool)
    q[k, j] = np.where(upper, lim[j, 1] - gap, lim[j, 0] + gap)
    return q


def targets_at(chain, q, distance: float = DISTANCE_M) -> np.ndarray:
    """(N, 3) m, base frame: the point ``distance`` along the LOS at joint angles q
    (N, n) rad (model/geometry.camera_ray), reachable with zero pointing error."""
    import jax.numpy as jnp

    from ..model.geometry import camera_ray

    cam, los = camera_ray(chain, jnp.asarray(q, chain.origins.dtype))
    return np.asarray(cam + distance * los, np.float64)


# --------------------------------------------------------------------- the solves

def _sequential_solve(solver):
    """Jitted (chain, targets (N, 3), q_prev (N, n), keys (N,), params) →
    (q (N, n), iterations (N,)): one ``solve`` after another (``lax.map``), so the wall
    time is N single solves; held per solver configuration in the one cache of programs
    (compiled.py; compiled once per chain shape)."""
    import jax

    from ..compiled import cached
    from ..solvers.base import Problem

    def build():
        def run(chain, targets, q_prev, keys, params):
            def one(x):
                t, qp, k = x
                res = solver.solve(Problem(chain, t, qp), k, params)
                return res.q, res.iterations
            return jax.lax.map(one, (targets, q_prev, keys))
        return jax.jit(run)

    return cached(("sequential_solve", solver.key), build)


def _errors_deg(chain, q, targets) -> np.ndarray:
    import jax
    import jax.numpy as jnp

    from ..model.geometry import pointing_error

    dt = chain.origins.dtype
    e = jax.vmap(lambda qq, tt: pointing_error(chain, qq, tt))(jnp.asarray(q, dt),
                                                              jnp.asarray(targets, dt))
    return np.degrees(np.asarray(e, np.float64))


def _spread(err_deg: np.ndarray) -> dict:
    return {"mean_deg": float(np.mean(err_deg)), "sd_deg": float(np.std(err_deg, ddof=1)),
            "p95_deg": float(np.percentile(err_deg, 95)), "max_deg": float(np.max(err_deg))}


def _keys(seed: int, n: int):
    import jax

    root = jax.random.key(seed)
    return jax.vmap(lambda i: jax.random.fold_in(root, i))(np.arange(n))


def _chain(config):
    from ..config import load_config
    from ..model.chain import chain_from_config

    cfg = load_config(config) if isinstance(config, str) else config
    return chain_from_config(cfg.gimbal)


def ik_workspace(config_2axis, config_3axis=None, *,
                 solvers: Sequence[str] = ("fabrik", "de", "hybrid", "pso", "ga"),
                 seeds: int = 8, grid_per_axis: int = 8, n_limit: int | None = None,
                 track_duration_s: float = 8.0, ik_rate_hz: float = 50.0,
                 track: bool = True, timing_rounds: int = 7) -> dict:
    """The IK-only check (module docstring) for ``solvers`` (registry names, default
    static configuration, as the sweeps build them) on the two-axis config (a path or
    a loaded config) and, for the time per solve, the three-axis one (None: no timing
    comparison).

    ``seeds`` runs, each with its own targets: ``grid_per_axis ** 2`` workspace
    targets and ``n_limit`` (default the same count) near-limit targets; the tracking
    check runs ``track_duration_s`` at ``ik_rate_hz`` per run, started at the run's
    replicate phase (report.target_path's rule).  A run's time per solve is the best of
    ``timing_rounds`` interleaved 2-axis/3-axis call pairs (the machine's load spikes
    left out; the same solves, so the same results).

    Returns a JSON-able dict: ``settings``; ``spread[solver][set][start]`` with lists
    over runs of ``mean_deg``, ``sd_deg``, ``p95_deg``, ``max_deg`` (set ``workspace``
    or ``near_limits``, start ``cold`` or ``warm``); ``time_us[solver]`` with lists over
    runs ``two_axis`` and ``three_axis`` (µs per cold solve) and ``iterations`` of each;
    ``tracking[solver][trajectory]`` with lists over runs ``d2_rms_deg`` (of the
    deviation from the exact solution), ``reversals`` (of the solution's joint
    increments), ``reversals_exact`` (of the exact solution's), ``error_deg`` (mean
    pointing error); ``cost_s`` the wall time of the whole check.
    """
    import jax
    import jax.numpy as jnp

    from ..solvers import get_solver

    t_start = time.perf_counter()
    ch2 = _chain(config_2axis)
    ch3 = _chain(config_3axis) if config_3axis is not None else None
    n_limit = grid_per_axis ** 2 if n_limit is None else int(n_limit)
    lim2 = np.asarray(ch2.limits, np.float64)
    dt = ch2.origins.dtype
    out = {"settings": {"seeds": seeds, "grid_targets": grid_per_axis ** 2,
                        "near_limit_targets": n_limit, "interior_margin_deg": INTERIOR_MARGIN_DEG,
                        "near_limit_deg": [NEAR_LIMIT_MIN_DEG, NEAR_LIMIT_DEG],
                        "warm_sd_deg": WARM_SD_DEG, "distance_m": DISTANCE_M,
                        "track_duration_s": track_duration_s, "ik_rate_hz": ik_rate_hz,
                        "solvers": list(solvers), "timing": ch3 is not None,
                        "timing_rounds": timing_rounds},
           "spread": {}, "time_us": {}, "tracking": {}}
    built = {s: get_solver(s) for s in solvers}
    for s in solvers:
        out["spread"][s] = {st: {c: {k: [] for k in ("mean_deg", "sd_deg", "p95_deg", "max_deg")}
                                 for c in ("cold", "warm")} for st in ("workspace", "near_limits")}
        out["time_us"][s] = {"two_axis": [], "three_axis": [], "iterations_two_axis": [],
                             "iterations_three_axis": []}
    for seed in range(seeds):
        rng = np.random.default_rng(10_000 + seed)
        sets = {"workspace": grid_angles(lim2, grid_per_axis, rng),
                "near_limits": near_limit_angles(lim2, n_limit, rng)}
        for s, solver in built.items():
            fn = _sequential_solve(solver)
            params = solver.default_params()
            for st, q_true in sets.items():
                tg = targets_at(ch2, q_true)
                n = tg.shape[0]
                keys = _keys(seed, n)
                warm = np.clip(q_true + np.radians(WARM_SD_DEG) * rng.standard_normal(q_true.shape),
                               lim2[:, 0], lim2[:, 1])
                for start, qp in (("cold", np.zeros_like(q_true)), ("warm", warm)):
                    args = (ch2, jnp.asarray(tg, dt), jnp.asarray(qp, dt), keys, params)
                    if st == "workspace" and start == "cold" and ch3 is not None:
                        tg3 = jnp.asarray(tg, ch3.origins.dtype)
                        args3 = (ch3, tg3, jnp.zeros((n, ch3.n_joints), ch3.origins.dtype),
                                 keys, params)
                        if seed == 0:     # compile both outside the timed calls
                            jax.block_until_ready(fn(*args))
                            jax.block_until_ready(fn(*args3))
                        best2 = best3 = math.inf
                        for _ in range(timing_rounds):   # interleaved, best of the rounds
                            t0 = time.perf_counter()
                            q, it = jax.block_until_ready(fn(*args))
                            t1 = time.perf_counter()
                            q3, it3 = jax.block_until_ready(fn(*args3))
                            t2 = time.perf_counter()
                            best2, best3 = min(best2, t1 - t0), min(best3, t2 - t1)
                        T = out["time_us"][s]
                        T["two_axis"].append(1e6 * best2 / n)
                        T["three_axis"].append(1e6 * best3 / n)
                        T["iterations_two_axis"].append(float(np.mean(np.asarray(it))))
                        T["iterations_three_axis"].append(float(np.mean(np.asarray(it3))))
                    else:
                        q, _ = fn(*args)
                    for k, v in _spread(_errors_deg(ch2, q, tg)).items():
                        out["spread"][s][st][start][k].append(v)
    if track:
        out["tracking"] = _tracking(ch2, built, seeds, track_duration_s, ik_rate_hz)
    out["cost_s"] = time.perf_counter() - t_start
    return out


def _tracking(chain, built: Mapping, seeds: int, duration_s: float, rate_hz: float) -> dict:
    """The IK-only tracking check: {solver: {trajectory: {metric: [per run]}}}."""
    import jax
    import jax.numpy as jnp

    from ..components.trajectories import target_point, trajectory_index
    from ..solvers import analytic_ik, tracker
    from ..experiments.report import target_path

    dt = chain.origins.dtype
    steps = int(round(duration_s * rate_hz))
    t = np.arange(steps) / rate_hz
    out = {s: {tr: {"d2_rms_deg": [], "reversals": [], "reversals_exact": [], "error_deg": []}
               for tr in TRACK_TRAJECTORIES} for s in built}
    exact = jax.jit(jax.vmap(lambda x: analytic_ik(chain, x, jnp.zeros(chain.n_joints, dt))[0]))
    for tr in TRACK_TRAJECTORIES:
        k = trajectory_index(tr)
        paths, refs = [], []
        for seed in range(seeds):
            _, phase = target_path(tr, seed, t[:1])
            pts = np.stack([target_point(np.int32(k), np.float64(ti + phase), DISTANCE_M, np)
                            for ti in t])
            paths.append(pts)
            refs.append(np.asarray(exact(jnp.asarray(pts, dt)), np.float64))
        targets = jnp.asarray(np.stack(paths), dt)                     # (B, T, 3)
        ref = np.stack(refs)                                           # (B, T, n) rad
        q0 = jnp.asarray(ref[:, 0], dt)
        keys = _keys(20_000 + k, seeds)
        for s, solver in built.items():
            res = tracker(solver, batched=True)(chain, targets, q0, keys, solver.default_params())
            q = np.asarray(res.q, np.float64)
            for b in range(seeds):
                dev = np.degrees(q[b] - ref[b])
                osc = oscillation(dev)
                o = out[s][tr]
                o["d2_rms_deg"].append(osc["d2_rms"])
                o["reversals"].append(oscillation(np.degrees(q[b]),
                                                  REVERSAL_DEADBAND_DEG)["reversals"])
                o["reversals_exact"].append(oscillation(np.degrees(ref[b]),
                                                        REVERSAL_DEADBAND_DEG)["reversals"])
                o["error_deg"].append(float(np.mean(_errors_deg(chain, q[b], paths[b]))))
    return out
