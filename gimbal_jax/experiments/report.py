"""``gimbal-jax report DIR``: DIR/report.md with tables, statistics and figures."""
from __future__ import annotations

import json
import os
import time

import numpy as np

from . import figures, stats
from .verdicts import holm_floor_note
from .claims import STAGE_METRICS, has_stages, stage_means
from .store import load_results

PAPER_TABLE3 = {"fabrik": (4.2, 2.1, 0.4), "de": (25.0, 12.5, 2.6), "hybrid": (12.0, 6.0, 1.1),
                "pso": (30.0, 15.0, 3.3), "ga": (28.0, 14.0, 3.5)}
#: what places a result row (its case and the pairing of the comparisons)
ROW_KEYS = ("solver", "scenario", "trajectory", "seed", "case")
#: the per-run metrics the report's tables read; a row lacking one shows "–" there
TABLE_METRICS = ("los_error_deg", "encoder_los_error_deg", "energy_pos_J", "ik_iterations")


def param_keys(rows, manifest=None) -> list[str]:
    """The swept parameters of the rows: in the spec's axis order when the manifest gives
    it (axes written as config keys or in a sweep namespace), else sorted."""
    from .spec import CONFIG_ROOTS, NAMESPACES

    keys = {k for r in rows for k in r if "." in k and not k.startswith("los_")
            and k.split(".")[0] in NAMESPACES + CONFIG_ROOTS}
    order = [a.get("param") for a in ((manifest or {}).get("spec") or {}).get("axes") or ()
             if isinstance(a, dict)]
    return [k for k in dict.fromkeys(order) if k in keys] + sorted(keys - set(order))


#: the per-axis tables' columns: (metric, heading); the unit follows from sim.summary.UNITS
AXIS_METRICS = (("los_error_deg", "LOS error"), ("encoder_los_error_deg", "encoder-seen"),
                ("window_error_deg", "in the window [1, 5] s"),
                ("current_peak_A", "current peak"), ("current_rms_A", "current RMS"),
                ("saturated_steps", "saturated steps"))
#: the scenarios whose disturbance acts inside components.disturbances.WINDOW_S
DISTURBED = ("S1", "S2", "S3")


def run_duration(manifest) -> float | None:
    """The runs' duration (s) from the manifest's spec (None without a manifest)."""
    if not manifest:
        return None
    d = ((manifest.get("spec") or {}).get("simulation") or {}).get("duration_s")
    return 8.0 if d is None else float(d)   # a spec without it ran the default


def undefined_metrics(duration) -> set:
    """Metrics no run of this duration defines: window_error_deg (the mean over the steps
    inside the disturbance window, WINDOW_S) when the runs end before it opens."""
    from ..components.disturbances import WINDOW_S

    return {"window_error_deg"} if duration is not None and duration <= WINDOW_S[0] else set()


def duration_warnings(duration, scenarios) -> list[str]:
    """What a run duration leaves out: the disturbance window [1, 5] s of S1–S3 (not
    reached, or cut short) and S3's torque step [2, 2.1] s."""
    from ..components.disturbances import S3_END_S, S3_START_S, WINDOW_S

    if duration is None:
        return []
    lo, hi = WINDOW_S
    hit = [s for s in scenarios if s in DISTURBED]
    out = []
    if hit and duration <= lo:
        out.append(f"the runs end at {duration:g} s, before the disturbance window "
                   f"[{lo:g}, {hi:g}] s: no figure here includes a disturbance "
                   f"({', '.join(hit)} act{'s' * (len(hit) == 1)} only inside it) and "
                   f"window_error_deg is undefined "
                   f"(n/a)")
    elif hit and duration < hi:
        out.append(f"the runs end at {duration:g} s, inside the disturbance window "
                   f"[{lo:g}, {hi:g}] s: {', '.join(hit)} act{'s' * (len(hit) == 1)} only over "
                   f"[{lo:g}, {duration:g}] s")
    if "S3" in scenarios and lo < duration < S3_END_S:
        out.append(f"S3's torque step [{S3_START_S:g}, {S3_END_S:g}] s is "
                   + ("not reached" if duration <= S3_START_S else
                      f"cut short at {duration:g} s"))
    return out


def _control_rate(manifest, out_dir) -> float | None:
    """The base config's control rate (Hz), when its file is still there."""
    from ..config import load_config

    base = (manifest or {}).get("base_config")
    if not base:
        return None
    try:
        return float(load_config(os.path.join(out_dir, base) if not os.path.isabs(base)
                                 else base, checks=False).hardware.control_rate_hz)
    except Exception:   # noqa: BLE001 — moved or edited since: the report says "?"
        return None


def axis_label(param: str) -> str:
    """``param (unit)`` for a table heading or a figure axis."""
    from .spec import axis_unit

    u = axis_unit(param)
    return f"{param} ({u})" if u and u != "–" else param


def value_text(param: str, v, unit: bool = True) -> str:
    """An axis value as a report shows it, with its unit."""
    from .spec import axis_unit

    u = axis_unit(param) if unit else ""
    txt = f"{v:.4g}" if isinstance(v, float) else str(v)
    return f"{txt} {u}" if u and u != "–" else txt


def axis_values(rows, param) -> list:
    """The distinct values of an axis: numbers ascending, others in order of appearance."""
    vals = list(dict.fromkeys(r.get(param) for r in rows if r.get(param) is not None))
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return sorted(vals)
    return vals


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _cell(values, metric, undefined) -> str:
    """Mean of the finite values, or n/a (undefined for these runs, or none finite)."""
    if metric in undefined:
        return "n/a"
    m = _mean([_num(v) for v in values])
    return "n/a" if not np.isfinite(m) else _fmt(m)


def axis_tables(rows, params, solvers, scenarios, undefined) -> list[str]:
    """One table per swept axis: each value (with its unit) per solver and scenario, the
    runs pooled over the other axes' values, trajectories and seeds."""
    from ..sim.summary import CURRENT_DEFINITION, UNITS

    md = ["## Per swept axis", "",
          "One table per axis: each value with its unit, per solver and scenario; a row "
          "pools the runs over the other axes' values, the trajectories and the seeds (n "
          "runs).  n/a: undefined for these runs (window_error_deg when no run reached the "
          "disturbance window) or no finite value.  " + CURRENT_DEFINITION + ".", ""]
    heads = " | ".join(f"{h} mean ({UNITS.get(m, '')})" for m, h in AXIS_METRICS[1:])
    for p in params:
        others = [q for q in params if q != p]
        pooled = (f" (pooled over {', '.join(f'`{q}`' for q in others)})" if others else "")
        u = axis_label(p)[len(p):]
        md += [f"### `{p}`{u}{pooled}", "",
               f"| solver | scenario | {axis_label(p)} | n | LOS error mean (deg) | 95 % CI | "
               f"{heads} |", "|---|---|---|---|---|---|" + "---|" * (len(AXIS_METRICS) - 1)]
        for s in solvers:
            for sc in scenarios:
                sel = [r for r in rows if r["solver"] == s and r["scenario"] == sc]
                for v in axis_values(sel, p):
                    at = [r for r in sel if r.get(p) == v]
                    d = stats.describe([r["los_error_deg"] for r in at])
                    cells = " | ".join(_cell([r.get(m) for r in at], m, undefined)
                                       for m, _ in AXIS_METRICS[1:])
                    md.append(f"| {s} | {sc} | {value_text(p, v)} | {d['n']} | "
                              f"{_fmt(d['mean'])} | [{_fmt(d['ci_low'])}, {_fmt(d['ci_high'])}] "
                              f"| {cells} |")
        md.append("")
    return md


def reversal_table(rows, solvers, scenarios) -> list[str]:
    """The reversal transients (sim/metrics.py, R1) per solver, scenario and trajectory
    with reversals (moving20, moving45): the peak and the duration, mean over runs with
    a nominal 95 % CI, and the worst run; [] when no run has a counted reversal."""
    from ..sim.metrics import (RECOVERY_DEG, REVERSAL_FACTOR, REVERSAL_PRE_S,
                               REVERSAL_WATCH_S, START_S)
    from ..sim.summary import UNITS

    def vals(sel, m):
        return [_num(r.get(m)) for r in sel]

    cells = []
    for s in solvers:
        for sc in scenarios:
            sel = [r for r in rows if r["solver"] == s and r["scenario"] == sc]
            for tr in dict.fromkeys(r["trajectory"] for r in sel):
                at = [r for r in sel if r["trajectory"] == tr]
                if np.isfinite(vals(at, "reversal_peak_deg")).any():
                    cells.append((s, sc, tr, at))
    if not cells:
        return []
    up, ud = UNITS["reversal_peak_deg"], UNITS["reversal_duration_s"]
    md = ["## Reversal transients", "",
          "The target reverses abruptly (the triangle waves' extremes, at instants from the "
          "trajectory's definition and each run's phase).  *Peak*: the largest LOS error in "
          f"the {REVERSAL_WATCH_S:g} s after a reversal; *duration*: from the reversal to "
          f"the last step in that {REVERSAL_WATCH_S:g} s with the error over "
          f"max({REVERSAL_FACTOR:g} × the pre-reversal level, {RECOVERY_DEG:g}°), the level "
          f"being the largest error in the {REVERSAL_PRE_S:g} s before the reversal (0: "
          "never over).  Each run's figure is its worst counted reversal (one whose "
          f"pre-reversal window starts after the {START_S:g} s start-up and whose watch "
          "window ends inside the run); the error in the watch window includes whatever "
          "else acts then (S1–S3, base motion).  Mean over runs with a nominal 95 % CI "
          f"({stats.INTERVAL_METHOD}); n: runs with a counted reversal.", "",
          f"| solver | scenario | trajectory | n | peak mean ({up}) | 95 % CI | peak max ({up}) "
          f"| duration mean ({ud}) | 95 % CI | duration max ({ud}) |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for s, sc, tr, at in cells:
        p = stats.describe(vals(at, "reversal_peak_deg"))
        d = stats.describe(vals(at, "reversal_duration_s"))
        md.append(f"| {s} | {sc} | {tr} | {p['n']} | {_fmt(p['mean'])} | "
                  f"[{_fmt(p['ci_low'])}, {_fmt(p['ci_high'])}] | {_fmt(p['max'])} | "
                  f"{_fmt(d['mean'])} | [{_fmt(d['ci_low'])}, {_fmt(d['ci_high'])}] | "
                  f"{_fmt(d['max'])} |")
    return md + [""]


def heat_maps(rows, params, solvers, fig_dir) -> list[str]:
    """Mean LOS error over the first two axes (in the spec's order) per solver: a figure
    and the same numbers as a table, the runs pooled over scenarios, trajectories, seeds
    and any further axis."""
    if len(params) < 2:
        return []
    px, py = params[0], params[1]
    rest = params[2:]
    md = []
    for s in solvers:
        sel = [r for r in rows if r["solver"] == s and r.get(px) is not None
               and r.get(py) is not None]
        if not sel:
            continue
        xs, ys = axis_values(sel, px), axis_values(sel, py)
        grid = np.full((len(ys), len(xs)), np.nan)
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                grid[i, j] = _mean([r["los_error_deg"] for r in sel
                                    if r[px] == x and r[py] == y])
        over = "scenarios, trajectories, seeds" + (f" and {', '.join(rest)}" if rest else "")
        name = figures.heatmap(grid, [value_text(px, x, False) for x in xs],
                               [value_text(py, y, False) for y in ys], axis_label(px),
                               axis_label(py), f"{s}: mean LOS error (deg)\npooled over {over}",
                               os.path.join(fig_dir, f"heatmap_{s}.png"))
        md += [f"### Heat map: {s}, mean LOS error (deg) over `{px}` × `{py}`", "",
               f"Pooled over {over}.", "",
               f"| {axis_label(py)} \\ {axis_label(px)} | "
               + " | ".join(value_text(px, x) for x in xs) + " |",
               "|---|" + "---|" * len(xs)]
        for i, y in enumerate(ys):
            md.append(f"| {value_text(py, y)} | "
                      + " | ".join("n/a" if not np.isfinite(g) else _fmt(g) for g in grid[i])
                      + " |")
        md += ["", f"![heat map {s}]({name})", ""]
    return md


def latency(solvers, n_calls: int = 200) -> dict:
    """Single-solve latency (ms) of each solver: jit(solve) on one target at a time,
    cold start (q_prev = 0), reference targets; median, mean, SD over calls, and the
    calls' times (``samples_ms``, in target order: paired across solvers)."""
    import jax
    import jax.numpy as jnp

    from ..base import default_config_path, example_targets_path
    from ..compiled import cached
    from ..config import load_config
    from ..io.targets import load_targets
    from ..model import chain_from_config
    from ..solvers import Problem, get_solver

    chain = chain_from_config(load_config(default_config_path()).gimbal)
    targets = load_targets(example_targets_path())[:n_calls]
    out = {}
    for name in solvers:
        s = get_solver(name)
        fn = cached(("single_solve", s.key), lambda s=s: jax.jit(s.solve))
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
                     "sd_ms": float(ts.std(ddof=1)), "n": int(ts.size),
                     "samples_ms": [float(t) for t in ts]}   # paired by target across solvers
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
                 measure: bool = True, latency_ms: dict | None = None,
                 notes: list | None = None) -> str:
    """Write ``out_dir/report.md`` (tables, tests, figures) and return its path.

    measure: time each solver's single solve (:func:`latency`) for Table 3 and the
    trade-off figure; ``latency_ms`` passes a measurement already made (reproduce's,
    whose claims quote it), so the report quotes one figure, measured once; solvers it
    lacks are measured here.

    A damaged folder (no or an unreadable manifest.json, result rows lacking metrics, a
    missing or truncated traces.npz) still gets the report of what is there: a note at
    its top says what is missing and what was left out (``notes``, a list, receives the
    same lines).  Without usable rows (no results.json, or no row naming its run) there
    is nothing to report: a :class:`~gimbal_jax.experiments.store.StoreError` names the
    file."""
    notes = [] if notes is None else notes   # what the folder lacks, shown under the title
    rows = _complete_rows(load_results(out_dir), out_dir, notes)
    manifest = _read_manifest(out_dir, notes)
    params = param_keys(rows, manifest)
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    trajs = list(dict.fromkeys(r["trajectory"] for r in rows))
    fig_dir = out_dir
    # ---- figures first (they may add notes), written below the tables
    figs = figure_sections(out_dir, rows, solvers, scenarios, trajs, manifest, measure,
                           latency_ms, notes)
    md = [f"# {title}", ""]
    if notes:
        md += ["**This folder is incomplete**; the report shows what it holds:", ""]
        md += [f"- {n}" for n in notes] + [""]
    duration = run_duration(manifest)
    warn = duration_warnings(duration, scenarios)
    if warn:
        md += ["**Warning:** " + "; ".join(warn) + ".", ""]
    sim_spec = (manifest.get("spec") or {}).get("simulation") or {}
    rate = _control_rate(manifest, out_dir)
    ik = sim_spec.get("ik_rate_hz", 50.0) if manifest else None
    every = ("every run: duration unknown (no manifest)" if duration is None else
             f"every run: {duration:g} s at {f'{rate:g} Hz' if rate else 'the base config’s rate'}"
             f" (control), IK at {ik:g} Hz")
    md += [f"- sweep: `{_shown_path(manifest.get('spec_path'), out_dir)}`; {len(rows)} runs; "
           f"solvers "
           f"{', '.join(solvers)}; scenarios {', '.join(scenarios)}; trajectories "
           f"{', '.join(trajs)}; package {manifest.get('gimbal_jax', '?')} (source digest "
           f"{manifest.get('source', '?')}), JAX "
           f"{manifest.get('jax', '?')} on {', '.join(manifest.get('devices', [])) or '?'}",
           f"- {every}; seeds as common random numbers across solvers (same S2 draws per "
           "seed)",
           "- intervals are nominal 95 % confidence intervals of the mean over runs (" + stats.INTERVAL_METHOD + "); "
           "comparisons are paired on (scenario, trajectory, seed"
           + (", parameters" if params else "") + "), Wilcoxon signed-rank with Holm "
           "correction",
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
            distinct = len({r["los_error_deg"] for r in sel if np.isfinite(r["los_error_deg"])})
            enc = _mean([r["encoder_los_error_deg"] for r in sel])
            e = _mean([r["energy_pos_J"] for r in sel])
            it = _mean([r["ik_iterations"] for r in sel])
            md.append(f"| {s} | {sc} | {d['n']} | {distinct} | {_fmt(d['mean'])} | "
                      f"[{_fmt(d['ci_low'])}, {_fmt(d['ci_high'])}] | {_fmt(d['sd'])} | "
                      f"{_fmt(d['median'])} | {_fmt(d['p95'])} | {_fmt(enc)} | {_fmt(e)} | "
                      f"{_fmt(it)} |")
    md.append("")
    md += reversal_table(rows, solvers, scenarios)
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
                                    match=match, within=("scenario",), resolve=True)
        md += [f"## Paired comparisons against `{base}` (LOS error)", "",
               "rel. change = (mean_A − mean_B)/mean_B with a paired nominal 95 % interval; the "
               "verdict reads that interval (the one rule, experiments/verdicts.py: lower / "
               "higher when it excludes 0, no difference shown when it does not); the "
               "signed-rank p, Holm over all rows, is information.  "
               + holm_floor_note([c.get("n_nonzero", 0) for c in comp]), "",
               "| scenario | A | B | n pairs | mean A | mean B | rel. change [95 % CI] | p | "
               "p (Holm) | effect r | verdict |", "|---|---|---|---|---|---|---|---|---|---|---|"]
        for c in comp:
            md.append(f"| {c.get('scenario', 'all')} | {c['a']} | {c['b']} | {c['n_pairs']} | "
                      f"{_fmt(c['mean_a'])} | {_fmt(c['mean_b'])} | "
                      f"{_fmt(100 * c['rel_change'], 3)} % [{_fmt(100 * c['rel_ci_low'], 3)}, "
                      f"{_fmt(100 * c['rel_ci_high'], 3)}] | {_fmt(c['p'])} | "
                      f"{_fmt(c['p_holm'])} | {_fmt(c['effect_size'])} | {c['ci_verdict']} |")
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
        md += axis_tables(rows, params, solvers, scenarios, undefined_metrics(duration))
        md += heat_maps(rows, params, solvers, fig_dir)
    md += figs
    text = "\n".join(md) + "\n"
    tmp = os.path.join(out_dir, "report.md.tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, os.path.join(out_dir, "report.md"))
    return os.path.join(out_dir, "report.md")


def figure_sections(out_dir, rows, solvers, scenarios, trajs, manifest, measure,
                    latency_ms=None, notes=None):
    """The figures' markdown; what the folder lacks for them is appended to ``notes``."""
    notes = [] if notes is None else notes
    md = ["## Figures", ""]
    traces = _read_traces(out_dir, notes)
    # the run duration sets the time axis (None: no manifest, noted by _read_manifest)
    duration = run_duration(manifest)
    if traces is not None:
        ids, tr, azel = traces
        traced = [r for r in rows if r["case"] in ids]
        if len(traced) < len(rows):
            notes.append(f"traces.npz: no trace of {len(rows) - len(traced)} of {len(rows)} "
                         f"runs (first: case {next(r['case'] for r in rows if r['case'] not in ids)}"
                         f"); the figures show the others")
        sc0 = "S1" if "S1" in scenarios else scenarios[0]
        tj0 = "circular" if "circular" in trajs else trajs[0]
        if duration is not None:
            dt = duration / tr.shape[1]
            curves = {s: tr[[ids[r["case"]] for r in traced if r["solver"] == s
                             and r["scenario"] == sc0 and r["trajectory"] == tj0]]
                      for s in solvers}
            curves = {k: v for k, v in curves.items() if len(v)}
            name = figures.error_over_time(curves, dt,
                                           f"LOS error over time, {sc0}, {tj0} trajectory",
                                           os.path.join(out_dir, "fig1_error_over_time.png"))
            md += [f"**Figure 1 analogue.** ![error over time]({name})", ""]
            paths, targets, seeds = {}, {}, {}
            t = (np.arange(tr.shape[1]) + 1) * dt
            for s in solvers:
                sel = [r for r in traced if r["solver"] == s and r["scenario"] == sc0
                       and r["trajectory"] == tj0]
                if sel:
                    r0 = sel[0]
                    label = f"{s}, seed {r0['seed']}"
                    paths[label] = azel[ids[r0["case"]]]
                    if r0["seed"] not in seeds:    # one target path per seed's phase
                        targets[label], seeds[r0["seed"]] = target_path(tj0, r0["seed"], t)
            if paths:
                name = figures.tracking_paths(
                    paths, targets, os.path.join(out_dir, "fig3_tracking_paths.png"),
                    f"Tracking paths, {tj0} trajectory, {sc0} (one run per solver)")
                phases = ", ".join(f"seed {k}: {v:.3g} s" for k, v in seeds.items())
                md += [f"**Figure 3 analogue (paths).** Each run's LOS path beside its own "
                       f"target path (dashed, same colour): a run starts at its seed's "
                       f"trajectory phase ({phases}). ![tracking paths]({name})", ""]
        samples = {s: tr[[ids[r["case"]] for r in traced if r["solver"] == s]].ravel()
                   for s in solvers}
        name = figures.histograms(samples, os.path.join(out_dir, "fig3_histograms.png"))
        md += [f"**Figure 3 analogue (histograms).** ![histograms]({name})", ""]
    if len(md) == 2 and not measure:
        md += ["None: see the note at the top.", ""]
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
            points[s] = (L["median_ms"], _mean([r["los_error_deg"] for r in rows
                                                if r["solver"] == s]))
        name = figures.tradeoff(points, os.path.join(out_dir, "tradeoff.png"))
        md += ["", f"![accuracy vs compute]({name})", ""]
    return md


def target_path(trajectory: str, seed: int, t, dtype=np.float32):
    """((T, 2) deg, phase s): the target's azimuth/elevation at the trace times ``t`` (s)
    of the run of ``seed``, which starts at its own trajectory phase (the replicate's
    draw, components/replicates.py, as the simulator makes it; NumPy, no JAX)."""
    from ..components.replicates import initial_conditions
    from ..components.trajectories import angles_deg, period_s, trajectory_index

    k = trajectory_index(trajectory)
    ic = initial_conditions(np.uint32(seed), 1, np.asarray(period_s(k, np), dtype),
                            np.zeros(1, dtype), dtype=dtype, xp=np)
    phase = float(ic.phase_s)
    a, e = angles_deg(k, np.asarray(t, np.float64) + phase, np)
    return np.stack([np.asarray(a), np.asarray(e)], 1), phase


# ----------------------------------------------------------------- a damaged folder



def _rerun(out_dir: str) -> str:
    return f"`gimbal-jax sweep SPEC --out {out_dir}` rebuilds it from the chunks"


def _mean(values) -> float:
    """Mean of the finite values; NaN (shown "–") when there is none."""
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def _complete_rows(rows: list[dict], out_dir: str, notes: list[str]) -> list[dict]:
    """The rows the report can place (every :data:`ROW_KEYS` key present), each with every
    :data:`TABLE_METRICS` metric as a float (NaN where absent or null); what is lacking
    goes to ``notes``.  No placeable row at all is a StoreError naming results.json."""
    from .store import StoreError

    path = os.path.join(out_dir, "results.json")
    placed = [r for r in rows if all(r.get(k) is not None for k in ROW_KEYS)]
    if not placed:
        raise StoreError(f"{path}: no result row names its run ({', '.join(ROW_KEYS)}); "
                         f"{_rerun(out_dir)}")
    if len(placed) < len(rows):
        notes.append(f"results.json: {len(rows) - len(placed)} of {len(rows)} rows lack one of "
                     f"{', '.join(ROW_KEYS)} and are left out; {_rerun(out_dir)}")
    lacking = {m: [r for r in placed if m not in r] for m in TABLE_METRICS}
    for m, sel in lacking.items():
        if sel:
            notes.append(f"results.json: {len(sel)} of {len(placed)} rows lack {m} (first: case "
                         f"{sel[0]['case']}), shown as – and left out of its means and tests; "
                         f"{_rerun(out_dir)}")

    def num(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return float("nan")

    return [{**r, **{m: num(r.get(m)) for m in TABLE_METRICS}} for r in placed]


def _read_manifest(out_dir: str, notes: list[str]) -> dict:
    """The folder's manifest.json, or {} with a note saying why not."""
    from .store import MANIFEST

    path = os.path.join(out_dir, MANIFEST)
    try:
        with open(path) as fh:
            manifest = json.load(fh)
    except FileNotFoundError:
        why = "missing"
    except (OSError, ValueError) as e:
        why = f"unreadable ({type(e).__name__})"
    else:
        if isinstance(manifest, dict):
            return manifest
        why = "not a JSON object"
    notes.append(f"{MANIFEST}: {why}, so the sweep's spec, versions, devices and run duration "
                 f"are unknown; Figure 1 and the tracking paths of Figure 3, which need the "
                 f"duration, are left out")
    return {}


def _read_traces(out_dir: str, notes: list[str]):
    """traces.npz as ({case: row}, trace_deg (C, T), los_azel_deg (C, T, 2)), or None
    with a note (missing, truncated, corrupt, or arrays of the wrong shape)."""
    import zipfile

    path = os.path.join(out_dir, "traces.npz")
    why = None
    try:
        with np.load(path, allow_pickle=False) as z:
            cid, tr, azel = z["case_id"], z["trace_deg"], z["los_azel_deg"]
        if not (cid.ndim == 1 and tr.ndim == 2 and azel.ndim == 3 and azel.shape[2] == 2
                and len(cid) == len(tr) == len(azel) and tr.shape[1] == azel.shape[1] > 0):
            why = (f"arrays of unexpected shapes (case_id {cid.shape}, trace_deg {tr.shape}, "
                   f"los_azel_deg {azel.shape})")
    except FileNotFoundError:
        why = "missing"
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as e:
        why = f"truncated or corrupt ({type(e).__name__}: {' '.join(str(e).split())})"
    if why is not None:
        notes.append(f"traces.npz: {why}, so the figures of traces (1 and 3) are left out; "
                     f"{_rerun(out_dir)}")
        return None
    return {int(c): i for i, c in enumerate(cid)}, tr, azel
