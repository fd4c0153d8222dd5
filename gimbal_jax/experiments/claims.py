"""The paper's claims (docs/conventions.md#simulation-protocol) set beside our
measurements: one registry of every quantitative or comparative claim of the study,
each evaluated by the report's one verdict rule (experiments/verdicts.py).

* :data:`REGISTRY`: claim id → the study's words and where they stand (section 3 unless
  said otherwise).  Every id gets a row in the report: evaluated, or "not tested" with
  the reason (its experiment was left out, or it needs the paper's rig).
* :func:`evaluate`: the claims the paper protocol's runs test (errors, spreads, relative
  changes, energy, iterations, time per solve, dynamic error), on one design.
* :func:`table`: the report's claims table over the paper design and, where its verdict
  differs, the stabilised design; rows from the other experiments (IK convergence and
  complexity, three-axis, reversals and joint limits, the 20 °/s + impulse protocol) come
  from their own modules and are merged in registry order.
"""
from __future__ import annotations

import numpy as np

from . import stats
from .spread import sd_interval
from . import verdicts as V

PAPER_MEAN_ERROR = {"fabrik": (0.12, 0.04), "de": (0.08, 0.03), "hybrid": (0.05, 0.02)}

#: Per-stage IK counts per run (RunMetrics; slots of solvers.base.STAGES) with their
#: labels: geometric iterations (FABRIK, CCD), population generations (DE, PSO, GA),
#: Levenberg–Marquardt steps (the hybrid's polish, DLS).  ``ik_iterations`` is their total.
STAGE_METRICS = (("ik_fabrik_iterations", "FABRIK/CCD it."),
                 ("ik_de_generations", "DE/PSO/GA gen."),
                 ("ik_polish_steps", "LM/polish steps"))
#: Solvers with more than one stage: their ``ik_iterations`` in results stored before
#: per-stage counting (no stage columns) counted the main stage only (hybrid: DE).
MULTI_STAGE = ("hybrid",)
#: Paper Table 3, mean iterations per solve.  For the hybrid the paper does not say
#: what its 12 counts: "convergence time … (mean=12 iterations)" reads as all of it,
#: "the number of generations required is … reduced (by approximately 50 %)" as DE
#: generations alone.  We set it beside our total over stages and show each stage.
PAPER_ITERATIONS = {"fabrik": 4.2, "de": 25.0, "hybrid": 12.0, "pso": 30.0, "ga": 28.0}
#: Section 3.1, the SD of the iterations per solve
PAPER_ITERATIONS_SD = {"fabrik": 0.8, "de": 5.2, "hybrid": 2.1}
#: Table 3, mean time per solve (ms) on the paper's PC
PAPER_TIME_MS = {"fabrik": 2.1, "de": 12.5, "hybrid": 6.0, "pso": 15.0, "ga": 14.0}

_T3 = "Table 3"
#: every claim of the study the report answers: id → (the study's words, where)
REGISTRY: dict[str, tuple[str, str]] = {
    "mean_error_hybrid": ("the hybrid … a mean error of less than 0.05 degrees (SD=0.02)", "3.1"),
    "mean_error_fabrik": ("standalone FABRIK … mean errors of 0.12 degrees (SD=0.04)", "3.1"),
    "mean_error_de": ("… and [DE] 0.08 degrees (SD=0.03)", "3.1"),
    "sd_error_hybrid": ("hybrid SD=0.02°", "3.1"),
    "sd_error_fabrik": ("FABRIK SD=0.04°", "3.1"),
    "sd_error_de": ("DE SD=0.03°", "3.1"),
    "hybrid_lowest_error": ("the hybrid FABRIK-DE algorithm consistently achieved the lowest "
                            "tracking error", "3.1"),
    "hybrid_vs_fabrik": ("a significant improvement over the standalone FABRIK [0.05 vs 0.12°]",
                         "3.1"),
    "hybrid_vs_de": ("… and DE algorithms [0.05 vs 0.08°]", "3.1"),
    "de_vs_fabrik_error": ("DE … provided a more optimal solution [0.08 vs 0.12°]", "3.1"),
    "hybrid_vs_pso": ("reduced the tracking error by approximately 40% [against PSO]", "3.1"),
    "hybrid_vs_ga": ("… and 30% [against GA]", "3.1"),
    "de_energy_pos": ("DE … an average reduction of 12% in required energy compared to FABRIK "
                      "(positive mechanical work)", "3.1"),
    "de_energy_abs": ("(the same, absolute mechanical work)", "3.1"),
    "hybrid_de_generations": ("the number of generations required is significantly reduced "
                              "(by approximately 50%)", "3.1"),
    "iterations_fabrik": ("FABRIK … within 3-5 iterations (mean=4.2 iterations)", _T3),
    "iterations_de": ("DE … mean=25 iterations", _T3),
    "iterations_hybrid": ("hybrid … mean=12 iterations", _T3),
    "iterations_pso": ("PSO 30.0 mean iterations", _T3),
    "iterations_ga": ("GA 28.0 mean iterations", _T3),
    "sd_iterations_fabrik": ("FABRIK SD=0.8 iterations", "3.1"),
    "sd_iterations_de": ("DE SD=5.2 iterations", "3.1"),
    "sd_iterations_hybrid": ("hybrid SD=2.1 iterations", "3.1"),
    "time_ratio_de": ("mean time per solve 12.5 ms (DE) against 2.1 ms (FABRIK)", _T3),
    "time_ratio_hybrid": ("6.0 ms (hybrid) against 2.1 ms (FABRIK)", _T3),
    "time_ratio_pso": ("15.0 ms (PSO) against 2.1 ms (FABRIK)", _T3),
    "time_ratio_ga": ("14.0 ms (GA) against 2.1 ms (FABRIK)", _T3),
    "de_vs_ga_convergence": ("DE confirms convergence approximately three times faster [than "
                             "GA] toward solutions of comparable quality", "3.1"),
    "hybrid_plateau_iterations": ("the hybrid … reaches a low error plateau … (approximately 12 "
                                  "iterations", "Figure 2"),
    "de_plateau_iterations": ("… vs. 25 iterations [DE])", "Figure 2"),
    "hybrid_vs_de_plateau": ("roughly twice as fast as standalone DE", "Figure 2"),
    "fabrik_complexity_joints": ("FABRIK … O(n) in the joints", "2.2"),
    "de_complexity_gnd": ("DE … O(G·N·D)", "2.2"),
    "fabrik_best_continuous": ("FABRIK surpasses all other methods for tracking continuous and "
                               "regular trajectories", "3.3"),
    "de_best_abrupt": ("DE excels in situations involving multiple constraints or abrupt "
                       "direction changes", "3.3"),
    "dof_ranking_consistent": ("on two and three-degree-of-freedom systems … relative algorithm "
                               "performances remain consistent", "3.3"),
    "dof_time_increase": ("… with only a slight increase in computation time proportional to "
                          "the number of degrees of freedom", "3.3"),
    "de_consistent_workspace": ("DE … maintains more consistent precision across the entire "
                                "workspace", "3.2"),
    "fabrik_oscillation_near_limits": ("… near joint limits where FABRIK tends to show "
                                       "oscillations", "3.2"),
    "fabrik_dynamic_45": ("FABRIK … an average dynamic tracking error of 0.5 degree at angular "
                          "velocities up to 45 degrees per second", "3.2"),
    "cycle_20ms": ("complete control cycles (data acquisition, IK calculation, and actuator "
                   "command) maintained under 20 milliseconds", "3.2"),
    "hardware_protocol_sim": ("targets moving up to 20 deg/s … small, calibrated impulses applied "
                              "to the gimbal structure: hybrid 0.10° (in our simulator)", "2.3.2"),
    "hardware_protocol_hil": ("the same protocol over the hardware loop (our virtual device)",
                              "2.3.2"),
    "hardware_protocol_sd": ("… SD=0.04° on hardware", "3.2"),
    "hardware_protocol_sd_within": ("(the same SD read as the spread within a run)", "3.2"),
    "hardware_protocol_hil_vs_sim": ("the tracking error was slightly higher than in the "
                                     "simulations … (mean error increase of 0.05 degrees)",
                                     "3.2, 3.3"),
    "hardware_hybrid_010": ("the tracking error was slightly higher than in the simulations "
                            "(mean error of 0.10 degrees, SD=0.04) [on the paper's rig]", "3.2"),
}

#: why a claim's row is empty when its experiment did not run (the module that makes it)
SOURCES = {
    **{k: "the IK convergence and complexity study" for k in (
        "de_vs_ga_convergence", "hybrid_plateau_iterations", "de_plateau_iterations",
        "hybrid_vs_de_plateau", "fabrik_complexity_joints", "de_complexity_gnd")},
    **{k: "the three-axis, reversal and joint-limit sweeps" for k in (
        "fabrik_best_continuous", "de_best_abrupt", "dof_ranking_consistent",
        "dof_time_increase", "de_consistent_workspace", "fabrik_oscillation_near_limits")},
    **{k: "the 20 °/s + impulse protocol" for k in (
        "hardware_protocol_sim", "hardware_protocol_hil", "hardware_protocol_sd",
        "hardware_protocol_sd_within", "hardware_protocol_hil_vs_sim")},
}


def _num(r, metric) -> float:
    """r[metric] as a float; NaN when the column is missing or empty (older results)."""
    v = r.get(metric)
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def has_stages(rows) -> bool:
    """Whether every row carries the per-stage IK counts (results stored after them)."""
    return bool(rows) and all(np.isfinite(_num(r, m)) for r in rows for m, _ in STAGE_METRICS)


def stage_means(rows) -> dict:
    """{metric: mean per IK call over the rows (NaN where not stored)} for the total
    (``ik_iterations``; NaN for a multi-stage solver stored before stage counting)
    and for each stage."""
    staged = has_stages(rows)
    out = {}
    for m in ("ik_iterations",) + tuple(m for m, _ in STAGE_METRICS):
        x = np.array([_num(r, m) for r in rows], float)
        x = x[np.isfinite(x)]
        out[m] = float(x.mean()) if x.size and (staged or m == "ik_iterations") else float("nan")
    if not staged and any(r.get("solver") in MULTI_STAGE for r in rows):
        out["ik_iterations"] = float("nan")
    return out


def stage_text(means: dict) -> str:
    """'FABRIK/CCD it. a + DE/PSO/GA gen. b + LM/polish steps c' (– where not stored)."""
    def f(x):
        return f"{x:.3g}" if np.isfinite(x) else "–"
    return " + ".join(f"{label} {f(means[m])}" for m, label in STAGE_METRICS)


def _vals(rows, metric="los_error_deg", **sel):
    return [_num(r, metric) for r in rows if all(r.get(k) == v for k, v in sel.items())]


def _mean_text(d, unit) -> str:
    if not np.isfinite(d.get("mean", np.nan)):
        return "no runs"
    if not (np.isfinite(d["ci_low"]) and np.isfinite(d["ci_high"])):
        return f"{d['mean']:.3g} {unit}, n {d['n']} (no interval)"
    return (f"{d['mean']:.3g} {unit} [{d['ci_low']:.3g}, {d['ci_high']:.3g}], "
            f"SD {d['sd']:.3g}, n {d['n']}")


def _rel_text(rc) -> str:
    est = 100 * rc["estimate"]
    if not np.isfinite(est):
        return "no paired runs"
    lo, hi = 100 * rc["ci_low"], 100 * rc["ci_high"]
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{est:+.3g} %, n {rc['n_pairs']} pairs (no interval)"
    return f"{est:+.3g} % [{lo:+.3g}, {hi:+.3g}], n {rc['n_pairs']} pairs"


def _paired(rows, a, b, metric, match=("scenario", "trajectory", "seed"), seed=0):
    """Relative change of ``a``'s metric against ``b``'s on runs matched by ``match``."""
    key = lambda r: tuple(r[k] for k in match)
    A = {key(r): _num(r, metric) for r in rows if r["solver"] == a}
    B = {key(r): _num(r, metric) for r in rows if r["solver"] == b}
    common = sorted(set(A) & set(B))
    x = np.array([B[k] for k in common], float)   # baseline
    y = np.array([A[k] for k in common], float)
    return stats.relative_change_resolved(x, y, seed=seed)


def _row(cid, setting, paper, ours, verdict, design):
    return V.claim(cid, REGISTRY[cid][0], setting, paper, ours, verdict, design)


def _sd_row(cid, paper, x, unit, setting, design, bound_of=None):
    d = sd_interval(x)
    if d["n"] < 5:
        ours, verdict = f"n {d['n']}", V.not_testable("runs")
    else:
        ours = (f"{d['sd']:.3g} {unit} [{d['ci_low']:.3g}, {d['ci_high']:.3g}], n {d['n']} runs "
                f"(Bonett interval)")
        if bound_of is None:
            verdict = V.absolute(paper, {"n": d["n"], "mean": d["sd"], "ci_low": d["ci_low"],
                                         "ci_high": d["ci_high"]})
        else:
            verdict = V.lower_bound(paper, d["ci_low"], d["ci_high"], bound_of)
    return _row(cid, setting, f"{paper} {unit}", ours, verdict, design)


def evaluate(rows, latency=None, design: str = "paper", seed: int = 0) -> list[dict]:
    """The registry's rows that the paper protocol's runs test, on one design.

    Args:
      rows: one dict per run (experiments.store.load_results of a paper-protocol sweep:
        solver, scenario, trajectory, seed and the RunMetrics columns).
      latency: {solver: {"median_ms", "samples_ms", …}} of report.latency (single
        solves on the reference targets), or None to leave the time rows out.
      design: the design the rows ran on, written into each row ("paper",
        "stabilised"; the time rows, which run the IK alone, say "solver").
      seed: bootstrap seed of the intervals (the verdict-stability test varies it).
    Returns:
      verdicts.claim rows (id, claim, setting, paper, ours, verdict, design).
    """
    out = []
    solvers = {r["solver"] for r in rows}
    cells = sorted({(r["scenario"], r["trajectory"]) for r in rows})
    scen = ", ".join(sorted({c[0] for c in cells}))
    traj = ", ".join(sorted({c[1] for c in cells}))
    every = f"{design} design, all cells ({scen} × {traj}), mean LOS error per run"
    for s, (m, sd) in PAPER_MEAN_ERROR.items():
        if s not in solvers:
            continue
        d = stats.describe(_vals(rows, solver=s), seed=seed)
        out.append(_row(f"mean_error_{s}", every, f"{m} deg", _mean_text(d, "deg"),
                        V.absolute(m, d), design))
        out.append(_sd_row(f"sd_error_{s}", sd, _vals(rows, solver=s), "deg",
                           f"{design} design, SD over runs of the mean LOS error", design))
    paired = "paired by scenario, trajectory and seed"
    if "hybrid" in solvers and len(solvers) > 1:
        rcs = {o: _paired(rows, "hybrid", o, "los_error_deg", seed=seed)
               for o in sorted(solvers - {"hybrid", "analytic"})}
        out.append(_row("hybrid_lowest_error", f"{design} design, hybrid against every other "
                        f"solver, {paired}", "lowest of all",
                        "; ".join(f"vs {o} {_rel_text(rc)}" for o, rc in rcs.items()),
                        V.ordering("hybrid", rcs), design))
    for cid, a, b in (("hybrid_vs_fabrik", "hybrid", "fabrik"), ("hybrid_vs_de", "hybrid", "de"),
                      ("de_vs_fabrik_error", "de", "fabrik")):
        if a in solvers and b in solvers:
            pct = 100 * (PAPER_MEAN_ERROR[a][0] / PAPER_MEAN_ERROR[b][0] - 1)
            rc = _paired(rows, a, b, "los_error_deg", seed=seed)
            out.append(_row(cid, f"{design} design, {a} against {b}, {paired}",
                            f"{pct:+.3g} %", _rel_text(rc), V.relative(pct, rc), design))
    for other, pct in (("pso", -40.0), ("ga", -30.0)):
        if other in solvers and "hybrid" in solvers:
            rc = _paired(rows, "hybrid", other, "los_error_deg", seed=seed)
            out.append(_row(f"hybrid_vs_{other}", f"{design} design, hybrid against {other}, "
                            f"{paired}", f"{pct:+g} %", _rel_text(rc), V.relative(pct, rc),
                            design))
    if "de" in solvers and "fabrik" in solvers:
        for cid, metric in (("de_energy_pos", "energy_pos_J"), ("de_energy_abs", "energy_abs_J")):
            rc = _paired(rows, "de", "fabrik", metric, seed=seed)
            out.append(_row(cid, f"{design} design, {metric}, {paired}", "-12 %",
                            _rel_text(rc), V.relative(-12.0, rc), design))
    if "de" in solvers and "hybrid" in solvers:
        # DE generations alone, like for like (results stored before stage counting:
        # ik_iterations, which then counted DE generations for both)
        gen = "ik_de_generations" if has_stages(rows) else "ik_iterations"
        rc = _paired(rows, "hybrid", "de", gen, seed=seed)
        out.append(_row("hybrid_de_generations", f"{design} design, DE generations per solve, "
                        f"closed loop (warm starts), {paired}", "-50 %", _rel_text(rc),
                        V.relative(-50.0, rc), design))
    for s, it in PAPER_ITERATIONS.items():
        sel = [r for r in rows if r["solver"] == s]
        if not sel:
            continue
        cid = f"iterations_{s}"
        setting = (f"{design} design, closed loop (warm starts), mean per solve over runs"
                   + (", total over stages" if s in MULTI_STAGE else ""))
        if s in MULTI_STAGE and not has_stages(sel):
            out.append(_row(cid, setting, f"{it} it.", "stored without per-stage counts",
                            V.not_tested("re-run the sweep: no per-stage counts"), design))
            continue
        d = stats.describe([_num(r, "ik_iterations") for r in sel], seed=seed)
        ours, verdict = _mean_text(d, "it."), V.absolute(it, d)
        if s in MULTI_STAGE:
            ours += f"; {stage_text(stage_means(sel))}"
            verdict += ("; the paper's count is ambiguous (total or DE generations only), "
                        "compared here with our total")
        out.append(_row(cid, setting, f"{it} it.", ours, verdict, design))
        if s in PAPER_ITERATIONS_SD:
            out.append(_sd_row(f"sd_iterations_{s}", PAPER_ITERATIONS_SD[s],
                               [_num(r, "ik_iterations") for r in sel], "it.",
                               f"{design} design, SD over runs of the per-run mean", design,
                               bound_of="the paper's SD is over single solves"))
    fab45 = stats.describe(_vals(rows, solver="fabrik", trajectory="moving45"), seed=seed)
    if fab45["n"]:
        out.append(_row("fabrik_dynamic_45", f"{design} design, FABRIK, moving45 (45 °/s "
                        "triangle), every scenario (paper: experiment)", "0.5 deg",
                        _mean_text(fab45, "deg"), V.absolute(0.5, fab45), design))
    if latency:
        out += _time_rows(latency, design, seed)
    return out


def _time_rows(latency: dict, design: str, seed: int) -> list[dict]:
    """Table 3's times as ratios to FABRIK's (the paper's PC is not ours, so only the
    ratios can be compared), paired by reference target; and the 20 ms cycle."""
    out = []
    base = latency.get("fabrik", {}).get("samples_ms")
    for s in ("de", "hybrid", "pso", "ga"):
        lat = latency.get(s)
        if base is None or not lat or lat.get("samples_ms") is None:
            continue
        x, y = np.asarray(base, float), np.asarray(lat["samples_ms"], float)
        n = min(x.size, y.size)
        rc = stats.relative_change_resolved(x[:n], y[:n], seed=seed)
        paper = PAPER_TIME_MS[s] / PAPER_TIME_MS["fabrik"]
        est, lo, hi = 1 + rc["estimate"], 1 + rc["ci_low"], 1 + rc["ci_high"]
        ours = (f"{est:.3g}× [{lo:.3g}, {hi:.3g}] ({lat['median_ms']:.3g} ms median against "
                f"{latency['fabrik']['median_ms']:.3g} ms), n {rc['n_pairs']} targets")
        out.append(_row(f"time_ratio_{s}", "single cold-start solves of the reference targets, "
                        "jit-compiled JAX on this CPU, paired by target", f"{paper:.3g}×", ours,
                        V.ratio(paper, est, lo, hi), "solver"))
    worst = max(v["median_ms"] for v in latency.values())
    out.append(_row("cycle_20ms", "the slowest solver's median single solve (JAX, this CPU)",
                    "< 20 ms", f"{worst:.3g} ms",
                    "holds" if worst < 20 else "does not hold", "solver"))
    return out


HARDWARE_ROWS = [V.claim("hardware_hybrid_010", REGISTRY["hardware_hybrid_010"][0],
                         "the paper's Teensy rig", "0.10 deg", "needs the paper's rig",
                         V.not_tested("needs the paper's hardware; see the virtual-device "
                                      "rows"), "rig")]


def table(paper: list[dict], stabilised: list[dict] = (), extra: list[dict] = (),
          skipped: dict | None = None) -> list[str]:
    """Markdown: every registry id in order, one row each.

    Args:
      paper, stabilised: evaluate()'s rows on each design.
      extra: rows of the other experiments (their ``design`` field says which).
      skipped: {source label (SOURCES' values): why it did not run}, for the reason of
        an empty row.
    """
    by: dict[str, dict[str, dict]] = {}
    for r in list(paper) + list(stabilised) + list(extra) + HARDWARE_ROWS:
        by.setdefault(r["id"], {}).setdefault(r["design"], r)
    skipped = skipped or {}
    md = ["| id | claim (the study's words) | setting | paper | ours | verdict | "
          "stabilised design |", "|---|---|---|---|---|---|---|"]
    for cid, (quote, where) in REGISTRY.items():
        rows = by.get(cid, {})
        main = rows.get("paper") or next(iter(rows.values()), None)
        if main is None:
            src = SOURCES.get(cid, "the paper protocol")
            why = skipped.get(src, f"{src} did not run")
            md.append(f"| {cid} | “{quote}” ({where}) | – | – | – | {V.not_tested(why)} | – |")
            continue
        st = rows.get("stabilised") if main["design"] == "paper" else None
        if st is None:
            other = {"paper": "not run on it", "solver": "independent of the design (IK "
                     "alone)"}.get(main["design"], "–")
        elif st["verdict"] == main["verdict"]:
            other = f"same verdict ({st['ours']})"
        else:
            other = f"{st['ours']}: **{st['verdict']}**"
        md.append(f"| {cid} | “{quote}” ({where}) | {main['setting']} | {main['paper']} | "
                  f"{main['ours']} | {main['verdict']} | {other} |")
    return md


def counts(md_rows: list[str]) -> dict:
    """{verdict head word: count} over a claims table's rows (for the summary line)."""
    out: dict[str, int] = {}
    for line in md_rows[2:]:
        verdict = line.split(" | ")[5]
        head = verdict.split(" (")[0].split(";")[0]
        if ": " in head:          # one verdict per solver ("fabrik: holds …; de: …")
            parts = {p.split(": ", 1)[-1].split(" (")[0] for p in verdict.split("; ")}
            head = parts.pop() if len(parts) == 1 else "mixed (per solver)"
        out[head] = out.get(head, 0) + 1
    return out
