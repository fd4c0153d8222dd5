"""``gimbal-jax bench runtime``: single-solve latency of the exported NumPy solvers.

Exports the hybrid (with and without the LM polish), FABRIK and DE at their
default parameters (paper Table 1), loads each with ``gimbal_jax.runtime`` and
times ``solve`` one call at a time, pinned to one core:

* tracking — warm start (q_prev = the previous solution), 50 Hz targets for 8 s
  along four trajectories, angles from the base, R the range:
  sinusoidal  az = 30° sin(2π·0.25 t), el = 10° sin(2π·0.5 t), R = 5 m;
  circular    T = (6, 1.5 cos(2π·0.2 t), 0.5 + 1.5 sin(2π·0.2 t)) m;
  moving 20   az a triangle wave ±60° at 20 deg/s, el = 5°, R = 3 m;
  moving 45   az a triangle wave ±150° at 45 deg/s, el = −10°, R = 2 m;
  T = R (cos el cos az, cos el sin az, sin el), el above the horizon;
* cold — the shipped reference targets from q_prev = 0.

Beside them, in the same run: ``scipy.optimize.differential_evolution`` at the
same budget (pop 50, 25 generations, F 0.8, CR 0.9, best1bin, polish=False,
tol=0 so it runs the whole budget) on the runtime's NumPy objective, and the
paper's Table 3 times, quoted (not measured).  No JAX import at module import.
"""
from __future__ import annotations

import gc
import json
import os
import tempfile
import time

import numpy as np

HELP = "latency of the exported NumPy runtime solvers (tracking and cold targets)"

RATE_HZ = 50.0
REPEATS = 3
DURATION_S = 8.0
PAPER_TABLE3 = {  # paper Table 3: mean iterations, mean ms, SD ms — quoted, not measured
    "FABRIK": (4.2, 2.1, 0.4), "DE": (25.0, 12.5, 2.6), "Hybrid": (12.0, 6.0, 1.1),
    "PSO": (30.0, 15.0, 3.3), "GA": (28.0, 14.0, 3.5)}
VARIANTS = [("hybrid (polish)", {"name": "hybrid"}),
            ("hybrid (as published)", {"name": "hybrid", "hybrid": {"polish_steps": 0}}),
            ("fabrik", {"name": "fabrik"}),
            ("de", {"name": "de"})]


def add_arguments(p) -> None:
    p.add_argument("--cold", type=int, default=500, help="cold reference targets")
    p.add_argument("--scipy-targets", type=int, default=50, help="targets for the scipy anchor")
    p.add_argument("--no-pin", action="store_true", help="do not pin the process to one core")


def _direction(az, el):
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


def _triangle(t, rate_deg, amp_deg):
    """Triangle wave from −amp to +amp and back at ``rate_deg`` deg/s, rad."""
    ph = np.mod(rate_deg * t + amp_deg, 4.0 * amp_deg)
    return np.radians(np.where(ph < 2 * amp_deg, ph - amp_deg, 3 * amp_deg - ph))


def trajectories() -> dict[str, np.ndarray]:
    """name → (400, 3) targets, m, base frame, at 50 Hz for 8 s (module docstring)."""
    t = np.arange(int(DURATION_S * RATE_HZ)) / RATE_HZ
    w = lambda f: 2 * np.pi * f * t
    return {
        "sinusoidal": 5.0 * _direction(np.radians(30) * np.sin(w(0.25)),
                                       np.radians(10) * np.sin(w(0.5))),
        "circular": np.stack([np.full_like(t, 6.0), 1.5 * np.cos(w(0.2)),
                              0.5 + 1.5 * np.sin(w(0.2))], axis=-1),
        "moving 20 deg/s": 3.0 * _direction(_triangle(t, 20.0, 60.0),
                                            np.full_like(t, np.radians(5))),
        "moving 45 deg/s": 2.0 * _direction(_triangle(t, 45.0, 150.0),
                                            np.full_like(t, np.radians(-10))),
    }


def _stats_ms(x) -> dict:
    x = 1e3 * np.asarray(x)
    return {"median": float(np.median(x)), "p99": float(np.percentile(x, 99)),
            "max": float(np.max(x)), "mean": float(np.mean(x)), "sd": float(np.std(x))}


def _err(e) -> dict:
    e = np.asarray(e)
    return {"median": float(np.median(e)), "p95": float(np.percentile(e, 95)),
            "max": float(np.max(e))}


def _f2(x) -> str:
    return "–" if x is None else f"{x:.2f}"


def _run_sequence(solver, targets, warm: bool):
    from ..status import status_names

    lat, err, st, gens, fits, pols = [], [], [], [], [], []
    q = None
    gc.collect()
    for t in targets:
        t0 = time.perf_counter()
        q_new, info = solver.solve(t, q if warm else None)
        lat.append(time.perf_counter() - t0)
        q = q_new
        err.append(info.error)
        st.append(info.status)
        gens.append(info.generations)
        fits.append(info.fabrik_iterations)
        pols.append(info.polish_steps)
    return {"n": len(lat), "latency_ms": _stats_ms(lat), "error_rad": _err(err),
            "status": status_names(st), "generations_mean": float(np.mean(gens)),
            "fabrik_iterations_mean": float(np.mean(fits)),
            "polish_steps_mean": float(np.mean(pols))}


def scipy_anchor(fc, targets, lim) -> dict:
    """scipy DE (pop 50 = popsize 25 × 2 parameters, 25 generations, polish off)."""
    from scipy.optimize import differential_evolution

    lat, err = [], []
    for i, t in enumerate(targets):
        t9 = np.concatenate([t[[2, 0, 1]], t[[1, 2, 0]], t]).reshape(9, 1)
        n = lim.shape[0]
        f = lambda x: fc.population_error9(np.asarray(x).reshape(n, -1), t9)  # x (n, S)
        t0 = time.perf_counter()
        res = differential_evolution(f, bounds=list(map(tuple, lim)), strategy="best1bin",
                                     maxiter=25, popsize=50 // lim.shape[0], mutation=0.8,
                                     recombination=0.9, tol=0.0, atol=0.0, polish=False,
                                     seed=i, init="random", vectorized=True,
                                     updating="deferred")
        lat.append(time.perf_counter() - t0)
        err.append(fc.error(list(res.x), t))
    return {"n": len(lat), "latency_ms": _stats_ms(lat), "error_rad": _err(err)}


def run(args, out_dir: str) -> int:
    import jax

    from ..base import UserError, default_config_path, example_targets_path
    from ..config import load_config, parse
    from ..config.solver import SolverParams
    from ..deploy.export import export_artifact
    from ..io.targets import load_targets
    from ..runtime import load_solver
    from .machine import machine_info

    if args.cold < 10 or args.scipy_targets < 1:
        raise UserError("--cold must be ≥ 10 and --scipy-targets ≥ 1")
    jax.config.update("jax_enable_x64", True)  # the exporter works in float64
    cfg = load_config(default_config_path())
    pinned = None
    if not args.no_pin and hasattr(os, "sched_setaffinity"):
        pinned = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {pinned})
    report = {"machine": machine_info(), "pinned_core": pinned, "rate_hz": RATE_HZ,
              "duration_s": DURATION_S, "solvers": {}, "paper_table3_quoted": PAPER_TABLE3}
    report["load_avg_at_start"] = list(os.getloadavg())
    trajs = trajectories()
    cold = load_targets(example_targets_path())[:args.cold]
    with tempfile.TemporaryDirectory() as tmp:
        for label, spec in VARIANTS:
            path = os.path.join(tmp, spec["name"] + str(len(os.listdir(tmp))) + ".npz")
            export_artifact(cfg.gimbal, parse(SolverParams, spec), path, {"kind": "bench"})
            t0 = time.perf_counter()
            solver = load_solver(path)
            load_s = time.perf_counter() - t0
            row = {"load_s": load_s, "tracking": {}, "artifact_bytes": os.path.getsize(path)}
            for name, targets in trajs.items():
                solver.reset()
                row["tracking"][name] = _run_sequence(solver, targets, warm=True)
            # all four trajectories, one warm-started stream per trajectory; REPEATS passes
            # (identical: reset() replays the generator) → raw first pass and the per-solve
            # minimum over passes, which removes pre-emption by other jobs on a shared machine
            passes, err_all = [], []
            for rep in range(REPEATS):
                lat_all = []
                for name, targets in trajs.items():
                    solver.reset()
                    q = None
                    for t in targets:
                        t0 = time.perf_counter()
                        q, info = solver.solve(t, q)
                        lat_all.append(time.perf_counter() - t0)
                        if rep == 0:
                            err_all.append(info.error)
                passes.append(lat_all)
            row["tracking_all"] = {"n": len(err_all), "latency_ms": _stats_ms(passes[0]),
                                   "latency_min_of_passes_ms": _stats_ms(np.min(passes, axis=0)),
                                   "error_rad": _err(err_all)}
            cold_passes = []
            for rep in range(REPEATS):
                solver.reset()
                lat = []
                for t in cold:
                    t0 = time.perf_counter()
                    solver.solve(t, None)
                    lat.append(time.perf_counter() - t0)
                cold_passes.append(lat)
            solver.reset()
            row["cold"] = _run_sequence(solver, cold, warm=False)
            row["cold"]["latency_min_of_passes_ms"] = _stats_ms(np.min(cold_passes, axis=0))
            report["solvers"][label] = row
            print(f"  {label}: tracking median {row['tracking_all']['latency_ms']['median']:.3f}"
                  f" ms, p99 {row['tracking_all']['latency_ms']['p99']:.3f} ms "
                  f"(min of passes: {row['tracking_all']['latency_min_of_passes_ms']['p99']:.3f});"
                  f" cold p99 {row['cold']['latency_ms']['p99']:.3f} ms (min of passes: "
                  f"{row['cold']['latency_min_of_passes_ms']['p99']:.3f})")
        try:
            from ..runtime.kinematics import FastChain, chain_arrays_from_config

            chain = chain_arrays_from_config(cfg.gimbal)
            report["scipy"] = scipy_anchor(FastChain(chain), cold[:args.scipy_targets],
                                           chain["limits"])
        except ImportError as e:
            report["scipy"] = {"skipped": f"scipy not installed ({e})"}
    report["load_avg_at_end"] = list(os.getloadavg())
    os.makedirs(out_dir, exist_ok=True)
    for name, text in (("runtime.json", json.dumps(report, indent=2)),
                       ("runtime.md", render_markdown(report))):
        tmp = os.path.join(out_dir, name + ".tmp")
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, os.path.join(out_dir, name))
    print(f"wrote {os.path.join(out_dir, 'runtime.md')} and runtime.json")
    return 0


def render_markdown(rep: dict) -> str:
    from .machine import header_markdown

    la0, la1 = rep["load_avg_at_start"], rep["load_avg_at_end"]
    lines = ["# Exported NumPy runtime: single-solve latency (`gimbal-jax bench runtime`)", "",
             header_markdown(rep["machine"]),
             f"- pinned to core {rep['pinned_core']}; one `solve` call at a time, wall time "
             f"by `time.perf_counter`, garbage collector on; load average "
             f"{la0[0]:.2f} at start, {la1[0]:.2f} at end (the machine is shared: other "
             f"jobs inflate the tails)",
             f"- tracking: warm start, {rep['rate_hz']:.0f} Hz targets for "
             f"{rep['duration_s']:.0f} s on each of four trajectories (sinusoidal, circular, "
             f"moving at 20 and 45 deg/s; formulas in `gimbal_jax/bench/runtime.py`); cold: "
             f"shipped reference targets from q_prev = 0",
             "- every solver at its defaults (paper Table 1: FABRIK tol 1e-4 rad, 15 "
             "iterations; DE best1bin, pop 50, F 0.8, CR 0.9, ≤ 25 generations, early exit at "
             "1e-4 rad; hybrid polish 3 LM steps)", "",
             "## Latency and accuracy (measured)", "",
             "| solver | set | n | median ms | p99 ms | max ms | mean ± SD ms | "
             "median err rad | p95 err rad | max err rad |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for label, r in rep["solvers"].items():
        for set_name, s in (("tracking (all)", r["tracking_all"]), ("cold", r["cold"])):
            L, E = s["latency_ms"], s["error_rad"]
            lines.append(f"| {label} | {set_name} | {s['n']} | {L['median']:.3f} | "
                         f"{L['p99']:.3f} | {L['max']:.3f} | {L['mean']:.3f} ± {L['sd']:.3f} | "
                         f"{E['median']:.2e} | {E['p95']:.2e} | {E['max']:.2e} |")
    s = rep.get("scipy", {})
    if "skipped" in s:
        lines.append(f"| scipy differential_evolution | cold | skipped: {s['skipped']} ||||||||")
    elif s:
        L, E = s["latency_ms"], s["error_rad"]
        lines.append(f"| scipy differential_evolution (same budget, same NumPy objective) | "
                     f"cold | {s['n']} | {L['median']:.3f} | {L['p99']:.3f} | {L['max']:.3f} | "
                     f"{L['mean']:.3f} ± {L['sd']:.3f} | {E['median']:.2e} | {E['p95']:.2e} | "
                     f"{E['max']:.2e} |")
    lines += ["", f"Same solves, per-solve minimum over {REPEATS} identical passes (the generator "
              "is replayed by `reset()`), which removes pre-emption by other jobs on this "
              "shared machine; the table above is the first pass, as measured:", "",
              "| solver | set | median ms | p99 ms | max ms |", "|---|---|---|---|---|"]
    for label, r in rep["solvers"].items():
        for set_name, s_ in (("tracking (all)", r["tracking_all"]), ("cold", r["cold"])):
            L = s_["latency_min_of_passes_ms"]
            lines.append(f"| {label} | {set_name} | {L['median']:.3f} | {L['p99']:.3f} | "
                         f"{L['max']:.3f} |")
    lines += [""]
    lines += ["", "## Per trajectory (tracking, measured)", "",
              "Iterations per solve, every stage, counted as the JAX solvers count them: "
              "FABRIK iterations, DE generations and LM polish steps, each until its stage "
              "reached its tolerance (0 polish steps when DE already met it), and their "
              "total (`SolveInfo.iterations`).  –: not in this stored report (recorded "
              "before the polish count).", "",
              "| solver | trajectory | median ms | p99 ms | p95 err rad | FABRIK it. mean | "
              "DE gen. mean | polish steps mean | total mean | status |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for label, r in rep["solvers"].items():
        for name, s in list(r["tracking"].items()) + [("cold", r["cold"])]:
            st = ", ".join(f"{k} {v}" for k, v in s["status"].items())
            pol = s.get("polish_steps_mean")
            tot = (s["fabrik_iterations_mean"] + s["generations_mean"] + pol
                   if pol is not None else None)
            lines.append(f"| {label} | {name} | {s['latency_ms']['median']:.3f} | "
                         f"{s['latency_ms']['p99']:.3f} | {s['error_rad']['p95']:.2e} | "
                         f"{s['fabrik_iterations_mean']:.2f} | {s['generations_mean']:.2f} | "
                         f"{_f2(pol)} | {_f2(tot)} | {st} |")
    lines += ["", "## The paper's Table 3 (QUOTED from the paper, not measured here)", "",
              "| algorithm | mean iterations | mean ms | SD ms |", "|---|---|---|---|"]
    for k, (it, ms, sd) in rep["paper_table3_quoted"].items():
        lines.append(f"| {k} (paper) | {it} | {ms} | {sd} |")
    h = rep["solvers"].get("hybrid (as published)", {}).get("tracking_all")
    if h:
        lines += ["", f"Exported hybrid as published, tracking: median "
                      f"{h['latency_ms']['median']:.3f} ms against the paper's 6.0 ms mean "
                      f"(different hardware and implementation; the paper's times are for its "
                      f"own setup)."]
    lines += ["", "Notes:", "",
              "- The hybrid skips DE when the FABRIK seed already meets the DE tolerance "
              "(the seed is a DE member, so DE would stop at generation 0); most tracking "
              "solves are then FABRIK (+ polish) only.",
              "- scipy runs the full 25 generations (tol=0); our DE stops early at 1e-4 rad.", ""]
    return "\n".join(lines)
