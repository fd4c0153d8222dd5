"""The paper's claims (docs/conventions.md#simulation-protocol) set beside our
measurements, with a verdict each.

Verdict rules (stated in the report):
- an absolute value holds if the paper's number lies inside our nominal 95 % CI of the
  mean; otherwise "does not hold" with our value and the ratio;
- a relative claim ("x % below") holds if the paper's percentage lies inside our
  paired 95 % CI of the relative change; "holds only in direction" if our CI
  excludes 0 on the paper's side but not the paper's magnitude; otherwise does
  not hold;
- claims needing hardware are listed as not testable here, and so is a claim whose
  interval is undefined (too few finite runs): "not testable", never "does not hold".
"""
from __future__ import annotations

import numpy as np

from . import stats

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


def _vals(rows, **sel):
    return [r["los_error_deg"] if "metric" not in sel else r[sel["metric"]]
            for r in rows if all(r.get(k) == v for k, v in sel.items() if k != "metric")]


def _abs_claim(label, paper, d, unit="deg"):
    if d["n"] == 0:
        return [label, f"{paper}", "no runs", "not tested"]
    if not (np.isfinite(d["ci_low"]) and np.isfinite(d["ci_high"])):   # n = 1, or NaN runs
        return [label, f"{paper} {unit}", f"{d['mean']:.3g} {unit}, n {d['n']} (no interval)",
                "not testable (no interval: too few finite runs)"]
    inside = d["ci_low"] <= paper <= d["ci_high"]
    verdict = "holds" if inside else f"does not hold (ours {d['mean'] / paper:.2g}× the paper's)"
    return [label, f"{paper} {unit}",
            f"{d['mean']:.3g} {unit} [{d['ci_low']:.3g}, {d['ci_high']:.3g}], SD {d['sd']:.3g}, n {d['n']}",
            verdict]


def _rel_claim(label, paper_pct, rc):
    lo, hi, est = 100 * rc["ci_low"], 100 * rc["ci_high"], 100 * rc["estimate"]
    if not np.isfinite(est):
        return [label, f"{paper_pct:+g} %", "no paired runs", "not tested"]
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return [label, f"{paper_pct:+g} %", f"{est:+.3g} %, n {rc['n_pairs']} pairs (no interval)",
                "not testable (no interval: too few finite pairs)"]
    if lo <= paper_pct <= hi:
        v = "holds"
    elif (paper_pct < 0 and hi < 0) or (paper_pct > 0 and lo > 0):
        v = "holds only in direction (magnitude differs)"
    else:
        v = "does not hold"
    return [label, f"{paper_pct:+g} %", f"{est:+.3g} % [{lo:+.3g}, {hi:+.3g}], n {rc['n_pairs']} pairs", v]


def _paired(rows, a, b, metric, match=("scenario", "trajectory", "seed")):
    key = lambda r: tuple(r[k] for k in match)
    A = {key(r): r[metric] for r in rows if r["solver"] == a}
    B = {key(r): r[metric] for r in rows if r["solver"] == b}
    common = sorted(set(A) & set(B))
    x = np.array([B[k] for k in common], float)   # baseline
    y = np.array([A[k] for k in common], float)
    return stats.relative_change(x, y)


def evaluate(rows, latency=None) -> list[list[str]]:
    """Rows of [claim, paper, ours, verdict]."""
    out = []
    for s, (m, sd) in PAPER_MEAN_ERROR.items():
        d = stats.describe(_vals(rows, solver=s))
        out.append(_abs_claim(f"{s} mean tracking error (simulation, all scenarios)", m, d))
    for other, pct in (("pso", -40.0), ("ga", -30.0)):
        if any(r["solver"] == other for r in rows) and any(r["solver"] == "hybrid" for r in rows):
            out.append(_rel_claim(f"hybrid error vs {other}", pct,
                                  _paired(rows, "hybrid", other, "los_error_deg")))
    if any(r["solver"] == "de" for r in rows) and any(r["solver"] == "fabrik" for r in rows):
        for metric in ("energy_pos_J", "energy_abs_J"):
            out.append(_rel_claim(f"DE energy vs FABRIK ({metric})", -12.0,
                                  _paired(rows, "de", "fabrik", metric)))
    if any(r["solver"] == "de" for r in rows) and any(r["solver"] == "hybrid" for r in rows):
        # DE generations alone, like for like (results stored before stage counting:
        # ik_iterations, which then counted DE generations for both)
        gen = "ik_de_generations" if has_stages(rows) else "ik_iterations"
        out.append(_rel_claim("hybrid DE generations vs DE (≈ 50 % fewer)", -50.0,
                              _paired(rows, "hybrid", "de", gen)))
    for s, it in PAPER_ITERATIONS.items():
        sel = [r for r in rows if r["solver"] == s]
        if not sel:
            continue
        label = f"{s} mean iterations per solve, total over stages (Table 3)"
        means = stage_means(sel)
        if s in MULTI_STAGE and not has_stages(sel):
            out.append([label, f"{it} it.", "stored without per-stage counts (re-run the "
                        "sweep)", "not tested"])
            continue
        row = _abs_claim(label, it, stats.describe([_num(r, "ik_iterations") for r in sel]),
                         "it.")
        if s in MULTI_STAGE:
            row[2] += f"; {stage_text(means)}"
            row[3] += ("; the paper's count is ambiguous (total or DE generations only), "
                       "compared here with our total")
        out.append(row)
    fab45 = stats.describe([r["los_error_deg"] for r in rows
                            if r["solver"] == "fabrik" and r["trajectory"] == "moving45"])
    if fab45["n"]:
        out.append(_abs_claim("FABRIK dynamic error at 45 deg/s (paper: experiment)", 0.5, fab45))
    if latency:
        worst = max(v["median_ms"] for v in latency.values())
        out.append(["control cycle under 20 ms (50 Hz) for the IK", "< 20 ms",
                    f"slowest median single solve {worst:.3g} ms (JAX, this CPU)",
                    "holds" if worst < 20 else "does not hold"])
    out.append(["hybrid 0.10° mean error on hardware (SD 0.04)", "0.10 deg",
                "needs the hardware rig", "not testable here"])
    return out
