"""``gimbal-jax bench ik``: accuracy, iterations and batch throughput of every solver.

On the reference targets of the example geometry and on a misaligned-axes
geometry (configs/gimbal/misaligned.yaml), with anchors measured in the same
run: scipy.optimize.differential_evolution and evosax's DE under jit(vmap), both
at pop 50, F 0.8, CR 0.9, 25 generations, and the XLA evaluation floor — the
same objective evaluations (pop 50 × (25 + 1) per target) under jit(vmap) with
no DE logic, the most any DE on this objective can reach here.  The report
gives our DE's throughput over the floor and over evosax.
"""
from __future__ import annotations

import json
import os

import numpy as np

from .machine import header_markdown, machine_info, timed

HELP = "accuracy and throughput of every IK solver, with scipy and evosax anchors"


def add_arguments(p) -> None:
    p.add_argument("--targets", type=int, default=2000, help="targets per geometry")
    p.add_argument("--scipy-targets", type=int, default=100,
                   help="targets for the (slow) scipy anchor")
    p.add_argument("--repeats", type=int, default=3)


def run(args, out_dir: str) -> int:
    from ..base import UserError

    if args.targets < 10 or args.scipy_targets < 1 or args.repeats < 1:
        raise UserError("--targets must be ≥ 10, --scipy-targets and --repeats ≥ 1")
    print(f"bench ik: {args.targets} targets per geometry → {out_dir}/ik.md")
    run_bench(out_dir, n_targets=args.targets, n_scipy=args.scipy_targets, repeats=args.repeats)
    print(f"wrote {os.path.join(out_dir, 'ik.md')} and ik.json")
    return 0

#: (label, registry name, static config) of each measured solver variant
VARIANTS = [
    ("analytic", "analytic", {}),
    ("fabrik", "fabrik", {}),
    ("de", "de", {}),
    ("de rand1bin", "de", {"strategy": "rand1bin"}),
    ("de current_to_best1bin", "de", {"strategy": "current_to_best1bin"}),
    ("de best1bin clip", "de", {"bound_rule": "clip"}),
    ("hybrid (polish)", "hybrid", {}),
    ("hybrid (as published)", "hybrid", {"polish_steps": 0}),
    ("pso", "pso", {}),
    ("ga", "ga", {}),
    ("dls", "dls", {}),
    ("ccd", "ccd", {}),
]


def misaligned_targets(chain, n: int, seed: int = 1) -> np.ndarray:
    """Reachable targets: q uniform inside the limits (2° margin), T = C(q) + s·LOS(q)."""
    import jax.numpy as jnp

    from ..model.geometry import camera_ray

    rng = np.random.default_rng(seed)
    lim = np.asarray(chain.limits, np.float64)
    margin = np.radians(2.0)
    q = rng.uniform(lim[:, 0] + margin, lim[:, 1] - margin, size=(n, lim.shape[0]))
    s = np.exp(rng.uniform(np.log(0.5), np.log(20.0), size=(n, 1)))
    cam, los = camera_ray(chain, jnp.asarray(q, chain.origins.dtype))
    return np.asarray(cam, np.float64) + s * np.asarray(los, np.float64)


def _stats(res, tol=1e-4) -> dict:
    err = np.asarray(res.error, np.float64)
    it = np.asarray(res.iterations)
    return {
        "error_rad": {"median": float(np.median(err)), "p95": float(np.percentile(err, 95)),
                      "max": float(np.max(err))},
        "iterations": {"median": float(np.median(it)), "mean": float(np.mean(it)),
                       "sd": float(np.std(it))},
        "evaluations_mean": float(np.mean(np.asarray(res.evaluations))),
        "within_tol": float(np.mean(err <= tol)),
        "status": {k: int(v) for k, v in zip(
            ["ok", "clamped", "not_converged", "singular", "unreachable", "invalid"],
            np.bincount(np.asarray(res.status), minlength=6))},
    }


def _keys(n):
    import jax

    root = jax.random.key(0)
    return jax.vmap(lambda i: jax.random.fold_in(root, i))(np.arange(n))


def _solver_call(solver, chain, targets):
    """(the jitted batch solve, its arguments) for ``targets``: the program solve_batch
    runs, with the chain compiled in."""
    import jax.numpy as jnp

    from ..solvers.batch import specialised_solve

    n = targets.shape[0]
    dt = chain.origins.dtype
    return specialised_solve(solver, chain), (jnp.asarray(targets, dt),
                                              jnp.zeros((n, chain.n_joints), dt), _keys(n),
                                              solver.default_params())


def _measure_solver(solver, chain, targets, repeats):
    n = targets.shape[0]
    fn, args = _solver_call(solver, chain, targets)
    first, best, res = timed(fn, *args, repeats=repeats)
    return {"compile_s": max(first - best, 0.0), "run_s": best, "solves_per_s": n / best}, res


def scipy_anchor(chain, targets, generations=25, pop=50, F=0.8, CR=0.9) -> dict:
    """scipy's DE (best1bin, polish=False, the whole budget) on the NumPy runtime's
    objective — the same one bench runtime uses (``bench.runtime.scipy_anchor``)."""
    from ..model.chain import chain_to_numpy
    from ..runtime.kinematics import FastChain
    from .runtime import scipy_anchor as _anchor

    ch = chain_to_numpy(chain)
    res = _anchor(FastChain(ch), np.asarray(targets, np.float64), ch["limits"])
    mean_ms = res["latency_ms"]["mean"]
    return {"n": res["n"], "ms_per_solve": mean_ms, "solves_per_s": 1e3 / mean_ms,
            "error_rad": res["error_rad"]}


def floor_call(chain, targets, pop=50, generations=25):
    """(jitted fn, args) of the XLA evaluation floor: ``pop × (generations + 1)`` objective
    evaluations per target, the DE budget, under ``jit(vmap)`` over targets with the
    solvers' batch arguments (targets, q_prev, keys, params; the chain compiled in, as
    solve_batch does) — no mutation, crossover, selection nor stopping rule.

    The population starts as DE's (uniform inside the limits) and moves by 1e-7 × f
    after each evaluation, so XLA can neither hoist nor merge the evaluations.
    """
    import jax
    import jax.numpy as jnp

    from ..solvers.base import Problem
    from ..solvers.batch import concrete_chain
    from ..solvers.de import de_params, random_population
    from ..solvers.objective import population_objective
    from ..solvers.rng import lane_seed

    fixed = concrete_chain(chain)

    def one(target, q_prev, key, params):
        x = random_population(Problem(fixed, target, q_prev), lane_seed(key), pop)

        def evaluation(_, carry):
            x, best = carry
            f, e = population_objective(fixed, x, target, q_prev, params.weights)
            x = (x + jnp.asarray(1e-7, x.dtype) * f[None, :]).astype(x.dtype)
            return x, jnp.minimum(best, jnp.min(e)).astype(x.dtype)

        return jax.lax.fori_loop(0, generations + 1, evaluation,
                                 (x, jnp.asarray(jnp.inf, x.dtype)))[1]

    n = targets.shape[0]
    dt = chain.origins.dtype
    fn = jax.jit(jax.vmap(one, in_axes=(0, 0, 0, None)))
    return fn, (jnp.asarray(targets, dt), jnp.zeros((n, chain.n_joints), dt), _keys(n),
                de_params(chain.n_joints))


def evosax_call(chain, targets, generations=25, pop=50, F=0.8, CR=0.9):
    """(jitted fn, args): evosax's DifferentialEvolution under jit(vmap) over targets,
    lax.scan over generations; fn returns the pointing error of each target.  Its fitness
    is our population objective's pointing error (``pointing_error_soa``), so both DEs
    evaluate the same code."""
    import jax
    import jax.numpy as jnp
    from evosax.algorithms import DifferentialEvolution

    from ..model.geometry import pointing_error, pointing_error_soa
    from ..solvers.batch import concrete_chain

    chain = concrete_chain(chain)   # compiled in, as solve_batch does
    lim = jnp.asarray(chain.limits)
    lo, hi = lim[:, 0], lim[:, 1]
    es = DifferentialEvolution(population_size=pop, solution=jnp.zeros(chain.n_joints))
    params = es.default_params.replace(crossover_rate=CR, differential_weight=F,
                                       differential_weight_min=F, differential_weight_max=F)
    def fit(x, target):  # x (pop, n) → (pop,)
        return pointing_error_soa(chain, [x[:, i] for i in range(chain.n_joints)], target)

    def one(key, target):
        k0, k1 = jax.random.split(key)
        x0 = jax.random.uniform(k0, (pop, chain.n_joints), minval=lo, maxval=hi)
        state = es.init(k1, x0, fit(x0, target), params)

        def gen(state, k):
            x, state = es.ask(k, state, params)
            x = jnp.clip(x, lo, hi)
            state, _ = es.tell(k, x, fit(x, target), state, params)
            return state, None

        state, _ = jax.lax.scan(gen, state, jax.random.split(key, generations))
        q = jnp.clip(state.best_solution, lo, hi)
        return pointing_error(chain, q, target)

    fn = jax.jit(jax.vmap(one))
    keys = jax.random.split(jax.random.key(0), targets.shape[0])
    return fn, (keys, jnp.asarray(targets, chain.origins.dtype))


def _error_stats(err) -> dict:
    err = np.asarray(err, np.float64)
    return {"median": float(np.median(err)), "p95": float(np.percentile(err, 95)),
            "max": float(err.max())}


def interleaved(calls: dict, rounds: int) -> dict:
    """Best wall seconds of each ``name: (fn, args)``, timed in turn, one call each per
    round, so that every one of them sees the same spells of machine load."""
    import time

    import jax

    best = {name: float("inf") for name in calls}
    for _ in range(rounds):
        for name, (fn, args) in calls.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def run_bench(out_dir: str, n_targets: int = 2000, n_scipy: int = 100, repeats: int = 3,
              progress=print) -> dict:

    from ..base import default_config_path, example_targets_path
    from ..config import load_config
    from ..io.targets import load_targets
    from ..model import chain_from_config
    from ..solvers import UnsupportedGeometry, check_supported, get_solver

    cfg_dir = os.path.dirname(default_config_path())
    geoms = {}
    ref_chain = chain_from_config(load_config(os.path.join(cfg_dir, "two_axis.yaml")).gimbal)
    geoms["reference (example geometry)"] = (ref_chain,
                                             load_targets(example_targets_path())[:n_targets])
    mis_chain = chain_from_config(load_config(os.path.join(cfg_dir, "misaligned.yaml")).gimbal)
    geoms["misaligned axes"] = (mis_chain, misaligned_targets(mis_chain, n_targets))

    report = {"machine": machine_info(), "n_targets": n_targets, "geometries": {}}
    for gname, (chain, targets) in geoms.items():
        rows = {}
        for label, name, static in VARIANTS:
            solver = get_solver(name, **static)
            if name == "analytic":
                try:
                    check_supported(chain)
                except UnsupportedGeometry as e:
                    rows[label] = {"skipped": str(e)}
                    continue
            timing, res = _measure_solver(solver, chain, targets, repeats)
            rows[label] = {**_stats(res), **timing, "static": dict(static)}
            progress(f"  {gname}: {label}: p95 {rows[label]['error_rad']['p95']:.3g} rad, "
                     f"{timing['solves_per_s']:.0f} solves/s")
        anchors, calls = {}, {"de": _solver_call(get_solver("de"), chain, targets)}
        n = int(targets.shape[0])
        fn, args = calls["floor"] = floor_call(chain, targets)
        first, best, _ = timed(fn, *args, repeats=repeats)
        anchors["XLA evaluation floor"] = {"n": n, "evaluations_per_target": 50 * 26,
                                           "compile_s": max(first - best, 0.0)}
        try:
            anchors["scipy differential_evolution"] = scipy_anchor(chain, targets[:n_scipy])
            progress(f"  {gname}: scipy DE {anchors['scipy differential_evolution']['ms_per_solve']:.2f} ms/solve")
        except ImportError as e:
            anchors["scipy differential_evolution"] = {"skipped": f"scipy not installed ({e})"}
        try:
            fn, args = calls["evosax"] = evosax_call(chain, targets)
            first, best, err = timed(fn, *args, repeats=repeats)
            anchors["evosax DE"] = {"n": n, "compile_s": max(first - best, 0.0),
                                    "error_rad": _error_stats(err)}
        except ImportError as e:
            anchors["evosax DE"] = {"skipped": f"evosax not installed ({e})"}
        # DE, its floor and evosax timed in turn, round after round (the machine is
        # shared and noisy: each sees the same spells of load)
        rounds = max(repeats, INTERLEAVED_ROUNDS)
        sps = {k: n / t for k, t in interleaved(calls, rounds).items()}
        for key, aname in (("floor", "XLA evaluation floor"), ("evosax", "evosax DE")):
            if key in sps:
                anchors[aname].update(run_s=n / sps[key], solves_per_s=sps[key])
        ratios = de_ratios(sps)
        report["geometries"][gname] = {"solvers": rows, "anchors": anchors,
                                       "de_vs_anchors": {"rounds": rounds, "solves_per_s": sps,
                                                         "ratios": ratios}}
        progress(f"  {gname}: interleaved, {rounds} rounds: de {sps['de']:.0f}, floor "
                 f"{sps['floor']:.0f}, evosax {sps.get('evosax', float('nan')):.0f} solves/s; "
                 f"de / floor {_ratio(ratios['floor'])}, de / evosax {_ratio(ratios['evosax'])}")
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "ik.json.tmp"), "w") as fh:
        json.dump(report, fh, indent=2)
    os.replace(os.path.join(out_dir, "ik.json.tmp"), os.path.join(out_dir, "ik.json"))
    md = render_markdown(report)
    with open(os.path.join(out_dir, "ik.md.tmp"), "w") as fh:
        fh.write(md)
    os.replace(os.path.join(out_dir, "ik.md.tmp"), os.path.join(out_dir, "ik.md"))
    return report


#: throughput goals of ``de`` (issue 15): at least this fraction of the evaluation
#: floor, and this many times evosax's DE
GOALS = {"floor": 0.6, "evosax": 30.0}


#: rounds of the interleaved timing of DE, its floor and evosax (at least ``--repeats``)
INTERLEAVED_ROUNDS = 5


def de_ratios(sps: dict) -> dict:
    """``de`` solves/s over the floor's and over evosax's (None where one is missing)."""
    return {key: sps["de"] / sps[key] if sps.get("de") and sps.get(key) else None
            for key in ("floor", "evosax")}


def _ratio(r) -> str:
    return "n/a" if r is None else (f"{r:.2f}×" if r < 10 else f"{r:.1f}×")


def render_markdown(rep: dict) -> str:
    lines = ["# IK solver benchmark (`gimbal-jax bench ik`)", "", header_markdown(rep["machine"]),
             f"- targets per geometry: {rep['n_targets']}; one vmapped, jitted batch per solver; "
             f"throughput = best of repeated runs after compilation (compile time apart)",
             "- errors are pointing errors in rad (atan2 form); iterations = iterations/generations "
             "until the error first fell below the tolerance (1e-4 rad), the budget if never",
             ""]
    for gname, g in rep["geometries"].items():
        lines += [f"## {gname}", "",
                  "| solver | median err | p95 err | max err | within tol | it. median | it. mean | "
                  "evals (mean) | solves/s | compile s |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for label, r in g["solvers"].items():
            if "skipped" in r:
                lines.append(f"| {label} | skipped: {r['skipped']} |||||||||")
                continue
            e, it = r["error_rad"], r["iterations"]
            lines.append(f"| {label} | {e['median']:.2e} | {e['p95']:.2e} | {e['max']:.2e} | "
                         f"{100 * r['within_tol']:.1f} % | {it['median']:.1f} | {it['mean']:.2f} | "
                         f"{r['evaluations_mean']:.0f} | {r['solves_per_s']:,.0f} | "
                         f"{r['compile_s']:.1f} |")
        lines += ["", "External anchors (same budget: pop 50, F 0.8, CR 0.9, 25 generations):", "",
                  "| anchor | n | median err | p95 err | solves/s | ratio ours (de) / anchor |",
                  "|---|---|---|---|---|---|"]
        cmp = g.get("de_vs_anchors", {})
        ours = cmp.get("solves_per_s", {}).get("de") or g["solvers"].get("de", {}).get(
            "solves_per_s")
        for aname, a in g["anchors"].items():
            if "skipped" in a:
                lines.append(f"| {aname} | skipped: {a['skipped']} |||||")
                continue
            ratio = _ratio(ours / a["solves_per_s"] if ours else None)
            err = a.get("error_rad")
            med, p95 = (f"{err['median']:.2e}", f"{err['p95']:.2e}") if err else ("—", "—")
            lines.append(f"| {aname} | {a['n']} | {med} | {p95} | {a['solves_per_s']:,.1f} | "
                         f"{ratio} |")
        if cmp:
            r = cmp["ratios"]
            lines += ["", f"`de` timed in turn with the floor and evosax, best of {cmp['rounds']} "
                      f"rounds each: {ours:,.0f} solves/s, {_ratio(r['floor'])} the XLA "
                      f"evaluation floor (goal ≥ {GOALS['floor']}×), {_ratio(r['evosax'])} "
                      f"evosax DE (goal ≥ {GOALS['evosax']:.0f}×)."]
        lines.append("")
    lines += ["Notes:", "",
              "- `de` is DE/best/1/bin with re-initialisation of out-of-bounds components; the "
              "other DE rows are the alternatives it was chosen against (same budget).",
              "- `hybrid (as published)` is Algorithm 1 of the paper (FABRIK seed → DE) without "
              "our Levenberg–Marquardt polish; `hybrid (polish)` adds 3 LM steps.",
              "- scipy runs one target at a time (its design), vectorised over the population; "
              "evosax and ours run all targets in one jit(vmap) call, on the same fitness "
              "code (the population path `pointing_error_soa`, whose sin/cos are polynomials).",
              "- XLA evaluation floor: the DE budget's objective evaluations (pop 50 × 26 per "
              "target) under the same jit(vmap), with no DE logic (no mutation, crossover, "
              "selection or stopping rule): the most any DE on this objective reaches here. "
              "It returns no solution, hence no errors.",
              "- the anchors' ratios divide the `de` throughput timed in turn with the floor "
              "and evosax (round after round, best of each), not the solver table's.", ""]
    return "\n".join(lines)
