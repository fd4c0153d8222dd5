"""``gimbal-jax report DIR``: DIR/report.md with tables, statistics and figures."""
from __future__ import annotations

import json
import os
import time

import numpy as np

from . import figures, stats
from .claims import STAGE_METRICS, has_stages, stage_means
from .store import load_results

PAPER_TABLE3 = {"fabrik": (4.2, 2.1, 0.4), "de": (25.0, 12.5, 2.6), "hybrid": (12.0, 6.0, 1.1),
                "pso": (30.0, 15.0, 3.3), "ga": (28.0, 14.0, 3.5)}
ID_KEYS = ("solver", "scenario", "trajectory", "seed", "case", "group")


def param_keys(rows) -> list[str]:
    return sorted({k for r in rows for k in r if "." in k and not k.startswith("los_")
                   and k.split(".")[0] in ("solver", "params", "gains", "plant", "case", "sim")})


def latency(solvers, n_calls: int = 200) -> dict:
    """Single-solve latency (ms) of each solver: jit(solve) on one target at a time,
    cold start (q_prev = 0), reference targets; median, mean, SD over calls."""
    import jax
    import jax.numpy as jnp

    from ..base import default_config_path, example_targets_path
    from ..config import load_config
    from ..io.targets import load_targets
    from ..model import chain_from_config
    from ..solvers import Problem, get_solver

    chain = chain_from_config(load_config(default_config_path()).gimbal)
    targets = load_targets(example_targets_path())[:n_calls]
    out = {}
    for name in solvers:
        s = get_solver(name)
        fn = jax.jit(s.solve)
        params = s.default_params()
        q0 = jnp.zeros(chain.n_joints)
        key = jax.random.key(0)
        jax.block_until_ready(fn(Problem(chain, jnp.asarray(targets[0]), q0), key, params))
        ts = []
        for t in targets:
            tt = jnp.asarray(t, chain.origins.dtype)
            t0 = time.perf_counter()
            jax.block_until_ready(fn(Problem(chain, tt, q0), key, params))
            ts.append(1e3 * (time.perf_counter() - t0))
        ts = np.asarray(ts)
        out[name] = {"median_ms": float(np.median(ts)), "mean_ms": float(ts.mean()),
                     "sd_ms": float(ts.std(ddof=1)), "n": int(ts.size)}
    return out


def ik_histories(solvers, n: int = 500) -> dict:
    from ..base import default_config_path, example_targets_path
    from ..config import load_config
    from ..io.targets import load_targets
    from ..model import chain_from_config
    from ..solvers import get_solver, solve_batch

    chain = chain_from_config(load_config(default_config_path()).gimbal)
    targets = load_targets(example_targets_path())[:n]
    return {s: np.asarray(solve_batch(get_solver(s), chain, targets).history)
            for s in solvers if s != "analytic"}


def table3(rows, solvers, lat) -> list[str]:
    """Markdown of the Table 3 analogue: mean IK iterations per call, total over stages
    and each stage, beside single-solve latency ``lat`` ({solver: median_ms, mean_ms,
    sd_ms}) and the paper's quoted values.  Results stored before per-stage counting
    show "–" for the stages (and for a multi-stage solver's total)."""
    heads = " | ".join(label for _, label in STAGE_METRICS)
    md = ["## Table 3 analogue: iterations and time per solve", "",
          "Mean IK iterations per call in the closed loop (warm-started tracking, all runs), "
          "total over the solver's stages and per stage: FABRIK/CCD iterations, DE/PSO/GA "
          "generations, Levenberg–Marquardt steps (the hybrid's polish, DLS), each counted "
          "until the stage met its tolerance; time per solve from a single-solve latency "
          "benchmark (jit, one target per call, cold start from q = 0, 200 reference "
          "targets) on this machine — not derived from the batch.  The paper's values "
          "(MATLAB, its own machine) are quoted, not measured; what its hybrid count (12) "
          "covers is ambiguous (all stages, or DE generations alone: it also says the hybrid "
          "needs about 50 % fewer generations than DE's 25), so set it beside our total and "
          "our DE generations both.",
          "", f"| solver | iterations total (ours, tracking) | {heads} | paper iterations | "
          "time median ms | time mean ± SD ms | paper mean ± SD ms |",
          "|---|---|---|---|---|---|---|---|---|"]
    old = False
    for s in solvers:
        sel = [r for r in rows if r["solver"] == s]
        means = stage_means(sel)
        old = old or not has_stages(sel)
        stages = " | ".join(_fmt(means[m]) for m, _ in STAGE_METRICS)
        p = PAPER_TABLE3.get(s)
        L = lat.get(s, {})
        md.append(f"| {s} | {_fmt(means['ik_iterations'])} | {stages} | "
                  f"{p[0] if p else '–'} | {_fmt(L.get('median_ms'))} | "
                  f"{_fmt(L.get('mean_ms'))} ± {_fmt(L.get('sd_ms'))} | "
                  f"{f'{p[1]} ± {p[2]}' if p else '–'} |")
    if old:
        md += ["", "–: not in these stored results (recorded before per-stage counting; a "
               "multi-stage solver's total then counted its main stage only) — re-run the "
               "sweep for them."]
    return md


def _shown_path(path, out_dir) -> str:
    """The spec's path as the report shows it: relative to the report's folder (no
    machine-specific absolute path in a committed report).  ``path`` comes from the
    manifest in ``out_dir``: relative to that folder (absolute in older manifests)."""
    if not path:
        return "?"
    out_dir = os.path.abspath(out_dir)
    try:
        return os.path.relpath(os.path.join(out_dir, path), out_dir)
    except ValueError:  # another drive (Windows)
        return os.path.basename(path)


def _fmt(x, p=3):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "–"
    return f"{x:.{p}g}"


def write_report(out_dir: str, *, title: str = "Sweep report", extra_sections=None,
                 measure: bool = True, latency_ms: dict | None = None) -> str:
    """Write ``out_dir/report.md`` (tables, tests, figures) and return its path.

    measure: time each solver's single solve (:func:`latency`) for Table 3 and the
    trade-off figure; ``latency_ms`` passes a measurement already made (reproduce's,
    whose claims quote it), so the report quotes one figure, measured once; solvers it
    lacks are measured here."""
    rows = load_results(out_dir)
    with open(os.path.join(out_dir, "manifest.json")) as fh:
        manifest = json.load(fh)
    params = param_keys(rows)
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    trajs = list(dict.fromkeys(r["trajectory"] for r in rows))
    fig_dir = out_dir
    md = [f"# {title}", "",
          f"- sweep: `{_shown_path(manifest.get('spec_path'), out_dir)}`; {len(rows)} runs; "
          f"solvers "
          f"{', '.join(solvers)}; scenarios {', '.join(scenarios)}; trajectories "
          f"{', '.join(trajs)}; package {manifest.get('gimbal_jax')}, JAX {manifest.get('jax')} "
          f"on {', '.join(manifest.get('devices', []))}",
          "- every run: 8 s (or the spec's duration) at 1 kHz, IK at the spec's rate, "
          "seeds as common random numbers across solvers (same S2 draws per seed)",
          "- intervals are 95 % BCa bootstrap confidence intervals of the mean over runs; "
          "comparisons are paired on (scenario, trajectory, seed"
          + (", parameters" if params else "") + "), Wilcoxon signed-rank with Holm correction",
          ""]
    if extra_sections:
        md += extra_sections
    # ---- per cell tables
    md += ["## LOS error per solver and scenario", "",
           "Mean true LOS error per run (deg), pooled over trajectories and seeds (n runs per "
           "cell; *distinct*: how many of them differ — each seed draws its own initial "
           "conditions, so deterministic solvers under deterministic disturbances still give "
           "distinct replicates).  *encoder-seen*: the LOS error computed from the encoder "
           "angles, as the paper measured it.",
           "", "| solver | scenario | n | distinct | mean | 95 % CI | SD | median | p95 | "
           "encoder-seen mean | energy_pos_J mean | IK iterations mean |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in solvers:
        for sc in scenarios:
            sel = [r for r in rows if r["solver"] == s and r["scenario"] == sc]
            if not sel:
                continue
            d = stats.describe([r["los_error_deg"] for r in sel])
            distinct = len({float(r["los_error_deg"]) for r in sel})
            enc = np.nanmean([r.get("encoder_los_error_deg", np.nan) for r in sel])
            e = np.nanmean([r["energy_pos_J"] for r in sel])
            it = np.nanmean([r["ik_iterations"] for r in sel])
            md.append(f"| {s} | {sc} | {d['n']} | {distinct} | {_fmt(d['mean'])} | "
                      f"[{_fmt(d['ci_low'])}, {_fmt(d['ci_high'])}] | {_fmt(d['sd'])} | "
                      f"{_fmt(d['median'])} | {_fmt(d['p95'])} | {_fmt(enc)} | {_fmt(e)} | "
                      f"{_fmt(it)} |")
    md.append("")
    # ---- paired comparisons
    # Solvers are paired on (scenario, trajectory, seed); with parameter axes a solver
    # has several rows per key, so solver comparisons use each solver's default-free
    # rows only when they are unique (otherwise see the best settings below).
    match = ("scenario", "trajectory", "seed")
    keys = [(r["solver"],) + tuple(r[k] for k in match) for r in rows]
    if len(solvers) > 1 and len(set(keys)) < len(keys):
        md += ["## Paired comparisons", "",
               "Not made across solvers: this sweep varies parameters, so a solver has several "
               "runs per (scenario, trajectory, seed); compare settings in the section below.", ""]
    elif len(solvers) > 1:
        base = "hybrid" if "hybrid" in solvers else solvers[0]
        comp = stats.compare_paired(rows, by="solver", metric="los_error_deg", baseline=base,
                                    match=match, within=("scenario",))
        md += [f"## Paired comparisons against `{base}` (LOS error)", "",
               "rel. change = (mean_A − mean_B)/mean_B with a paired bootstrap CI; one Holm "
               "family over all rows.", "",
               "| scenario | A | B | n pairs | mean A | mean B | rel. change [95 % CI] | p | "
               "p (Holm) | effect r | verdict |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for c in comp:
            md.append(f"| {c.get('scenario', 'all')} | {c['a']} | {c['b']} | {c['n_pairs']} | "
                      f"{_fmt(c['mean_a'])} | {_fmt(c['mean_b'])} | "
                      f"{_fmt(100 * c['rel_change'], 3)} % [{_fmt(100 * c['rel_ci_low'], 3)}, "
                      f"{_fmt(100 * c['rel_ci_high'], 3)}] | {_fmt(c['p'])} | "
                      f"{_fmt(c['p_holm'])} | {_fmt(c['effect_size'])} | {c['verdict']} |")
        md.append("")
    # ---- best settings
    free = params
    if params:
        md += ["## Best parameter setting per solver and scenario", "",
               "| solver | scenario | best | mean [95 % CI] | runner-up | mean | verdict |",
               "|---|---|---|---|---|---|---|"]
        for s in solvers:
            for sc in scenarios:
                sel = [r for r in rows if r["solver"] == s and r["scenario"] == sc]
                keys = [k for k in free if any(r.get(k) is not None for r in sel)]
                if not keys or len({tuple(r.get(k) for k in keys) for r in sel}) < 2:
                    continue
                sel = [{**r, **{k: r.get(k) for k in keys}} for r in sel]
                b = stats.best_setting(sel, keys, "los_error_deg", match=("trajectory", "seed"))
                best, ru = b["best"], b.get("runner_up") or {}
                md.append(f"| {s} | {sc} | {best.get('label')} | {_fmt(best.get('mean'))} "
                          f"[{_fmt(best.get('ci_low'))}, {_fmt(best.get('ci_high'))}] | "
                          f"{ru.get('label', '–')} | {_fmt(ru.get('mean'))} | {b['verdict']} |")
        md.append("")
        numeric = [k for k in params if all(isinstance(r.get(k), (int, float)) or r.get(k) is None
                                            for r in rows)]
        if len(numeric) == 2:
            for s in solvers:
                sel = [r for r in rows if r["solver"] == s and r.get(numeric[0]) is not None]
                if not sel:
                    continue
                xs = sorted({r[numeric[0]] for r in sel})
                ys = sorted({r[numeric[1]] for r in sel})
                grid = np.full((len(ys), len(xs)), np.nan)
                for i, y in enumerate(ys):
                    for j, x in enumerate(xs):
                        v = [r["los_error_deg"] for r in sel if r[numeric[0]] == x and r[numeric[1]] == y]
                        grid[i, j] = np.mean(v) if v else np.nan
                name = figures.heatmap(grid, xs, ys, numeric[0], numeric[1],
                                       f"{s}: mean LOS error over all runs",
                                       os.path.join(fig_dir, f"heatmap_{s}.png"))
                md += [f"![heat map {s}]({name})", ""]
    # ---- figures
    md += figure_sections(out_dir, rows, solvers, scenarios, trajs, manifest, measure,
                          latency_ms)
    text = "\n".join(md) + "\n"
    tmp = os.path.join(out_dir, "report.md.tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, os.path.join(out_dir, "report.md"))
    return os.path.join(out_dir, "report.md")


def figure_sections(out_dir, rows, solvers, scenarios, trajs, manifest, measure,
                    latency_ms=None):
    from ..sim.trajectories import angles_deg, trajectory_index

    md = ["## Figures", ""]
    with np.load(os.path.join(out_dir, "traces.npz")) as z:
        ids = {int(c): i for i, c in enumerate(z["case_id"])}
        tr, azel = z["trace_deg"], z["los_azel_deg"]
    spec = manifest.get("spec", {})
    duration = spec.get("simulation", {}).get("duration_s", 8.0)
    dt = duration / tr.shape[1]
    sc0 = "S1" if "S1" in scenarios else scenarios[0]
    tj0 = "circular" if "circular" in trajs else trajs[0]
    curves = {s: tr[[ids[r["case"]] for r in rows if r["solver"] == s and r["scenario"] == sc0
                     and r["trajectory"] == tj0]] for s in solvers}
    curves = {k: v for k, v in curves.items() if len(v)}
    name = figures.error_over_time(curves, dt, f"LOS error over time, {sc0}, {tj0} trajectory",
                                   os.path.join(out_dir, "fig1_error_over_time.png"))
    md += [f"**Figure 1 analogue.** ![error over time]({name})", ""]
    paths = {}
    for s in solvers:
        sel = [r for r in rows if r["solver"] == s and r["scenario"] == sc0 and r["trajectory"] == tj0]
        if sel:
            paths[s] = azel[ids[sel[0]["case"]]]
    if paths:
        t = (np.arange(tr.shape[1]) + 1) * dt
        import jax.numpy as jnp
        a, e = angles_deg(jnp.int32(trajectory_index(tj0)), jnp.asarray(t))
        name = figures.tracking_paths(paths, np.stack([np.asarray(a), np.asarray(e)], 1),
                                      os.path.join(out_dir, "fig3_tracking_paths.png"))
        md += [f"**Figure 3 analogue (paths).** ![tracking paths]({name})", ""]
    samples = {s: tr[[ids[r["case"]] for r in rows if r["solver"] == s]].ravel() for s in solvers}
    name = figures.histograms(samples, os.path.join(out_dir, "fig3_histograms.png"))
    md += [f"**Figure 3 analogue (histograms).** ![histograms]({name})", ""]
    if measure:
        lat = dict(latency_ms or {})
        missing = [s for s in solvers if s not in lat]
        if missing:
            lat.update(latency(missing))
        hist = ik_histories(solvers)
        if hist:
            name = figures.convergence(hist, os.path.join(out_dir, "fig2_convergence.png"))
            md += [f"**Figure 2 analogue.** ![convergence]({name})", ""]
        md += table3(rows, solvers, lat)
        points = {}
        for s in solvers:
            L = lat[s]
            points[s] = (L["median_ms"], np.nanmean([r["los_error_deg"] for r in rows
                                                     if r["solver"] == s]))
        name = figures.tradeoff(points, os.path.join(out_dir, "tradeoff.png"))
        md += ["", f"![accuracy vs compute]({name})", ""]
    return md
