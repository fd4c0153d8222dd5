"""Report sections on the stabilised design (issue 12), from sweep rows (no JAX).

* :func:`side_by_side`: the paper's hardware with the paper's controller beside the
  stabilised design, same solver and protocol, mean LOS error with CIs;
* :func:`targets`: the stabilised design against the issue's targets (true LOS
  error, mean over seeds), with saturation and the motor's thermal limit;
* :func:`solver_comparison`: every solver against the hybrid on the stabilised
  design — paired differences with CIs — set beside the IK error each leaves;
* :func:`budget`: what each element of the design buys (one taken back per row).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .stats import (INTERVAL_METHOD, compare_paired, coverage_sentence, describe,
                    row_interval)
from .verdicts import comparison, direction, holm_floor, holm_floor_note

#: the issue's targets (mean true LOS error, deg): (scenario, trajectory) → limit
TARGETS = (("none", "circular", 0.005), ("S1", "circular", 0.01), ("S3", "circular", 0.01),
           ("S2", "circular", 0.03), ("none", "moving45", 0.05), ("S1", "moving45", 0.05),
           ("S2", "moving45", 0.05), ("S3", "moving45", 0.05))


def _cell(rows, **match):
    return [r for r in rows if all(r.get(k) == v for k, v in match.items())]


def _vals(rows, metric):
    return np.array([np.nan if r.get(metric) is None else float(r[metric]) for r in rows])


def _ci(d: dict, digits: int = 3) -> str:
    if not np.isfinite(d.get("mean", np.nan)):
        return "–"
    if not np.isfinite(d.get("ci_low", np.nan)):
        return f"{d['mean']:.{digits}g}"
    return f"{d['mean']:.{digits}g} [{d['ci_low']:.{digits}g}, {d['ci_high']:.{digits}g}]"


def side_by_side(paper_rows: Sequence[dict], stab_rows: Sequence[dict], solver: str = "hybrid"
                 ) -> list[str]:
    cells = [(sc, tr) for sc in ("none", "S1", "S2", "S3")
             for tr in ("circular", "sinusoidal", "step", "moving45")
             if _cell(paper_rows, solver=solver, scenario=sc, trajectory=tr)
             and _cell(stab_rows, solver=solver, scenario=sc, trajectory=tr)]
    md = ["## Paper hardware and the stabilised design, side by side", "",
          f"The same protocol ({solver} IK at 50 Hz, 8 s runs, true LOS error, mean over "
          f"seeds with a nominal 95 % interval, {INTERVAL_METHOD}).  *Paper*: `two_axis.yaml` — the paper's "
          f"hardware (14:1 gearhead with 1° free play, 4096-CPR motor encoder) and its "
          f"cascaded PI at 1 kHz.  *Stabilised*: `two_axis_stabilised.yaml` — direct drive, "
          f"20-bit axis encoder, payload MEMS gyro, the stabilised controller at 4 kHz with "
          f"constant-acceleration setpoints and the gains of `gimbal-jax tune` "
          f"(reports/tune/report.md).", "",
          "| scenario | trajectory | paper: LOS (deg) | stabilised: LOS (deg) | ratio | "
          "paper: energy (J) | stabilised: energy (J) |", "|---|---|---|---|---|---|---|"]
    ns = []
    for sc, tr in cells:
        a = _cell(paper_rows, solver=solver, scenario=sc, trajectory=tr)
        b = _cell(stab_rows, solver=solver, scenario=sc, trajectory=tr)
        da, db = describe(_vals(a, "los_error_deg")), describe(_vals(b, "los_error_deg"))
        ea, eb = (describe(_vals(x, "electrical_energy_J")) for x in (a, b))
        md.append(f"| {sc} | {tr} | {_ci(da)} (n={da['n']}) | {_ci(db)} (n={db['n']}) | "
                  f"{da['mean'] / db['mean']:.0f}× | {_ci(ea)} | {_ci(eb)} |")
        ns += [da["n"], db["n"]]
    return md + ["", coverage_sentence(ns), ""]


def targets(stab_rows: Sequence[dict], solver: str = "hybrid") -> tuple[list[str], list[dict]]:
    md = ["## The stabilised design against the targets of issue 12", "",
          f"{solver} IK at 50 Hz, `two_axis_stabilised.yaml`, true LOS error (mean over "
          f"distinct seeds; nominal 95 % CI, {INTERVAL_METHOD}).  *Saturated*: control steps with the voltage "
          f"at its limit, summed over the seeds; *I_rms/I_rated*: the worst seed's RMS "
          f"current over the motor's rated current; *winding*: seeds whose winding would "
          f"pass its rated temperature.", "",
          "| scenario | trajectory | target (deg) | mean LOS (deg) | seeds (distinct) | "
          "saturated | I_rms/I_rated | winding over | verdict |",
          "|---|---|---|---|---|---|---|---|---|"]
    results = []
    for sc, tr, limit in TARGETS:
        rows = _cell(stab_rows, solver=solver, scenario=sc, trajectory=tr)
        if not rows:
            continue
        d = describe(_vals(rows, "los_error_deg"))
        distinct = len(set(round(float(r["los_error_deg"]), 12) for r in rows))
        sat = int(np.nansum(_vals(rows, "saturated_steps")))
        irms = float(np.nanmax(_vals(rows, "current_rms_over_rated")))
        hot = int(np.nansum(_vals(rows, "winding_over_limit")))
        ok = d["mean"] <= limit and sat == 0 and hot == 0 and d["n"] >= 8 and distinct >= 8
        verdict = "meets" if ok else "misses"
        results.append(dict(scenario=sc, trajectory=tr, limit=limit, mean=d["mean"],
                            n=d["n"], distinct=distinct, saturated=sat, hot=hot, ok=ok))
        md.append(f"| {sc} | {tr} | ≤ {limit:g} | {_ci(d)} | {d['n']} ({distinct}) | {sat} | "
                  f"{irms:.3f} | {hot} | {verdict} |")
    n_ok = sum(r["ok"] for r in results)
    md += ["", f"{n_ok} of {len(results)} targets met (mean below the limit, ≥ 8 distinct "
               f"seeds, no saturated step, winding inside its limit).", ""]
    return md, results


def _pct(v: float) -> str:
    """A relative change in percent (``v`` a fraction), signed, with the digits a small
    one needs (-0.015 %, not -0.0 %)."""
    if not math.isfinite(v):
        return "nan"
    v = 100.0 * v
    return f"{v:+.1f}" if abs(v) >= 1 else f"{v:+.2g}"


def _cell_name(c: dict) -> str:
    return f"{c['scenario']} {c['trajectory']}"


def solver_comparison(stab_rows: Sequence[dict], baseline: str = "hybrid", seed: int = 0,
                      n_boot: int = 2000) -> list[str]:
    """Paired LOS-error differences of every solver against ``baseline`` per cell, and
    each solver's own IK error (what it leaves the loop to live with).

    The verdict column follows the report's one rule (experiments/verdicts.comparison on
    the paired interval of the relative change); the intervals come from
    stats.relative_change_resolved (``n_boot`` resamples, raised where a bound is within
    Monte-Carlo error of 0), so the verdicts do not depend on the bootstrap ``seed``
    (tests/test_verdict_stability.py).  Returns markdown lines."""
    solvers = list(dict.fromkeys(r["solver"] for r in stab_rows))
    comp = compare_paired(stab_rows, by="solver", metric="los_error_deg", baseline=baseline,
                          match=("scenario", "trajectory", "seed"),
                          within=("scenario", "trajectory"), seed=seed, n_boot=n_boot,
                          resolve=True)
    md = ["## Solver comparison on the stabilised design", "",
          "On the paper's hardware every solver tracks alike (the loop's own error, ~1°, "
          "hides any IK error below 0.006°).  On the stabilised design the loop's error is "
          "hundreds of times smaller, so an IK error becomes visible.  Mean IK pointing error "
          "(the solver's own, at each 50 Hz solve) against the mean true LOS error, over all "
          "cells:", "",
          "| solver | IK error (deg) | LOS error (deg) | IK error / LOS error | "
          "iterations per solve |", "|---|---|---|---|---|"]
    ik = {}
    for s in solvers:
        rows = _cell(stab_rows, solver=s)
        e_ik = float(np.nanmean(_vals(rows, "ik_error_rad"))) * 180.0 / math.pi
        e_los = float(np.nanmean(_vals(rows, "los_error_deg")))
        it = float(np.nanmean(_vals(rows, "ik_iterations")))
        ik[s] = (e_ik, e_los)
        md.append(f"| {s} | {e_ik:.3g} | {e_los:.3g} | {e_ik / e_los:.2g} | {it:.3g} |")
    md += ["", f"Paired differences against `{baseline}` (same scenario, trajectory and seed; "
               f"relative change with a paired nominal 95 % interval; Wilcoxon signed-rank, Holm "
               f"over the table, for information):", "",
           "| scenario | trajectory | solver | mean LOS (deg) | "
           f"{baseline} (deg) | difference (deg) | relative change [95 % CI] | p (Holm) | "
           "verdict |", "|---|---|---|---|---|---|---|---|---|"]
    for c in comp:
        rc = row_interval(c)
        c["direction"] = direction(rc)
        c["ci_verdict"] = comparison(c["a"], baseline, rc)
        lo = "≈0 †" if c["rel_ci_low_unresolved"] else _pct(c["rel_ci_low"])
        hi = "≈0 †" if c["rel_ci_high_unresolved"] else _pct(c["rel_ci_high"])
        md.append(f"| {c['scenario']} | {c['trajectory']} | {c['a']} | {c['mean_a']:.4g} | "
                  f"{c['mean_b']:.4g} | {c['mean_diff']:+.3g} | {_pct(c['rel_change'])} % "
                  f"[{lo}, {hi}] | "
                  f"{c['p_holm']:.2g} | {c['ci_verdict']} |")
    raised = [c for c in comp if c["rel_ci_runs"] > 1]
    unresolved = [c for c in comp if c["rel_ci_low_unresolved"] or c["rel_ci_high_unresolved"]]
    md += ["", "The verdict column follows the report's one verdict rule (stated at its top): "
               "the sign of the paired interval of the relative change."]
    if raised:
        md[-1] += (f"  {len(raised)} of {len(comp)} intervals had a bound near 0 at "
                   f"{n_boot:,} resamples; their bounds are the mean of "
                   f"{max(c['rel_ci_runs'] for c in raised)} independent bootstrap runs of "
                   f"up to {max(c['rel_ci_n_boot'] for c in raised):,} resamples each, "
                   f"raised until the sign of each bound lies beyond 3 Monte-Carlo "
                   f"standard errors (stats.relative_change_resolved)"
                   + (f"; ≈0 † marks a bound that stays within Monte-Carlo error of 0 even "
                      f"then ({len(unresolved)} of them), read as no change."
                      if unresolved else "."))
    tested = [c["n_nonzero"] for c in comp if math.isfinite(c["p"])]
    md += ["", coverage_sentence([c["n_pairs"] for c in comp], "ratio")]
    note = holm_floor_note(tested)
    if note:
        md += ["", note + (" More seeds (`reproduce --seeds N`) are what the test needs."
                           if holm_floor(max(tested), len(tested)) >= 0.05 else "")]
    md += ["", "What it shows (generated from the figures above):", ""]
    for s in solvers:
        if s == baseline:
            continue
        rows = [c for c in comp if c["a"] == s]
        worse = [c for c in rows if c["direction"] == "higher"]
        better = [c for c in rows if c["direction"] == "lower"]
        undefined = [c for c in rows if c["direction"] is None]
        e_ik, e_los = ik[s]
        b_ik, b_los = ik[baseline]
        line = (f"- **{s}**: IK error {e_ik:.2g}° ({100 * e_ik / e_los:.2g} % of its LOS error; "
                f"{baseline}: {b_ik:.2g}°).  Worse than {baseline} in {len(worse)} of "
                f"{len(rows)} cells, better in {len(better)}, "
                + (f"not testable in {len(undefined)}, " if undefined else "")
                + "no difference shown in the rest (paired nominal 95 % CI of the relative "
                  "change).")
        if e_ik > 0.1 * e_los:
            line += " Its IK error is a visible part of the loop's error budget here."
        else:
            line += " Its IK error is below a tenth of the loop's error"
            if rows and all(c["direction"] == "none" for c in rows):
                bound = max(max(abs(c["rel_ci_low"]), abs(c["rel_ci_high"])) for c in rows)
                n = sorted({c["n_pairs"] for c in rows})
                line += (f"; no cell shows a difference, and the intervals bound it to "
                         f"±{_pct(bound)[1:]} % of the LOS error (the largest |bound| over "
                         f"the {len(rows)} cells, {'/'.join(map(str, n))} pairs each).")
            else:
                differ = [c for c in rows if c["direction"] in ("lower", "higher")]
                line += ("; the cells that differ: " + "; ".join(
                    f"{_cell_name(c)} ({c['direction']}, {_pct(c['rel_change'])} % "
                    f"[{_pct(c['rel_ci_low'])}, {_pct(c['rel_ci_high'])}])" for c in differ)
                    + " — a systematic difference of that size is not explained by the IK "
                      "errors' magnitudes alone; its cause is not investigated here."
                    if differ else ".")
        md.append(line)
    return md + [""]


def zip_variants(spec_path: str, keys: Sequence[str]) -> list[tuple]:
    """The variants of a zip-mode sweep spec in the spec's order: one tuple of the
    ``keys`` axes' values per point (rows come grouped by compiled group, not in this
    order, so labels must be matched by value)."""
    from .spec import load_spec
    sp, _ = load_spec(spec_path)
    axes = {a.param: a.points() for a in sp.axes}
    n = min(len(axes[k]) for k in keys)
    return [tuple(axes[k][i] for k in keys) for i in range(n)]


def _same(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def budget(rows: Sequence[dict], keys: Sequence[str], labels: Sequence[str],
           scenarios=("none", "S1", "S2", "S3"), variants: Sequence[tuple] | None = None
           ) -> list[str]:
    """variants: the axis values of each label, in the labels' order (zip_variants);
    default: the order in which the rows show them."""
    if variants is None:
        variants = list(dict.fromkeys(tuple(r[k] for k in keys) for r in rows))
    md = ["## Error budget of the stabilised design: what each element buys", "",
          "Mean true LOS error (deg) with one element of the design taken back per row "
          "(`sweeps/error_budget_stabilised.yaml`: analytic IK, circular target, 4 seeds, "
          "8 s).  The paper's hardware rows are the error budget above.", "",
          "| variant | " + " | ".join(scenarios) + " | saturated steps |",
          "|---" * (2 + len(scenarios)) + "|"]
    for i, v in enumerate(variants):
        sel = [r for r in rows if all(_same(r[k], x) for k, x in zip(keys, v))]
        cells = []
        for sc in scenarios:
            x = _vals([r for r in sel if r["scenario"] == sc], "los_error_deg")
            cells.append(f"{np.nanmean(x):.3g}" if x.size else "–")
        sat = int(np.nansum(_vals(sel, "saturated_steps")))
        md.append(f"| {labels[i] if i < len(labels) else v} | {' | '.join(cells)} | {sat} |")
    return md + [""]
