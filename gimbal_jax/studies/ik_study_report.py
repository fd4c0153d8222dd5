"""Claims rows and the report section of the cold-start IK studies (issue 29 claims 1, 5
and 7; the studies themselves: :mod:`.ik_study`).

Every verdict is one of :mod:`.verdicts`' (the report's one rule): the speed-up ratios by
:func:`verdicts.ratio` on the paired interval of the ratio of mean iterations to plateau,
the iteration counts by :func:`verdicts.absolute` on the interval of the mean over
targets, the complexity exponents by :func:`verdicts.absolute` (exponent 1) on the
interval of the mean log-log slope over repeats.  Inputs are the dicts that
``run_convergence`` / ``run_complexity`` return or that ``load_results`` reads back
(NaN then reads None: an undefined interval gives "not testable").
"""
from __future__ import annotations

import math
import os

import numpy as np

from ..experiments import verdicts

QUOTES = {
    "de_vs_ga_convergence": "DE confirms convergence approximately three times faster "
                            "[than GA] toward solutions of comparable quality.",
    "hybrid_plateau_iterations": "The hybrid algorithm reaches a low error plateau roughly "
                                 "twice as fast as standalone DE (approximately 12 "
                                 "iterations vs. 25 iterations)",
    "de_plateau_iterations": "The hybrid algorithm reaches a low error plateau roughly "
                             "twice as fast as standalone DE (approximately 12 iterations "
                             "vs. 25 iterations)",
    "hybrid_vs_de_plateau": "The hybrid algorithm reaches a low error plateau roughly twice "
                            "as fast as standalone DE",
    "fabrik_complexity_joints": "the FABRIK algorithm has a linear complexity of O(n), "
                                "where n is the number of joints",
    "de_complexity_gnd": "The DE algorithm has a complexity of O(G * N * D)",
}
CLAIM_IDS = tuple(QUOTES)


def _f(x) -> float:
    return float(x) if isinstance(x, (int, float)) and x is not None else math.nan


def _ci(d: dict, p: int = 3) -> str:
    lo, hi = _f(d.get("ci_low")), _f(d.get("ci_high"))
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "no interval"
    return f"[{lo:.{p}g}, {hi:.{p}g}]"


def _mean_text(d: dict, unit: str = "", p: int = 3) -> str:
    return (f"{_f(d.get('mean')):.{p}g}{unit} {_ci(d, p)} (95 % CI, n = {d.get('n', 0)}; "
            f"{d.get('ci_label', '')})")


def _ratio_text(r: dict) -> str:
    return (f"{_f(r.get('estimate')):.3g}× {_ci(r)} (paired 95 % CI, n = "
            f"{r.get('n_pairs', 0)} targets)")


def _setting(conv: dict, solvers: str) -> str:
    s = conv["setting"]
    return (f"cold start, {s['targets']} targets, {s['source']}, {s['chain']}; {solvers}; "
            f"q0 = ({', '.join(f'{v:.1f}' for v in s['q0_deg'])})°; plateau: "
            f"{s['plateau_rule']}")


def _conv_rows(conv: dict | None) -> list[dict]:
    ids = ("de_vs_ga_convergence", "hybrid_plateau_iterations", "de_plateau_iterations",
           "hybrid_vs_de_plateau")
    papers = ("≈3× (GA/DE iterations)", "12 iterations", "25 iterations",
              "≈2× (DE/hybrid iterations; 25 vs 12)")
    if conv is None:
        return [verdicts.claim(i, QUOTES[i], "cold-start convergence study", p, "—",
                               verdicts.not_tested("the cold-start study was not run"))
                for i, p in zip(ids, papers)]
    per, ratios, budget = conv["solvers"], conv.get("ratios", {}), conv["setting"]["budget"]
    rows = []

    def missing(i, p, need):
        return verdicts.claim(i, QUOTES[i], _setting(conv, ", ".join(need)), p, "—",
                              verdicts.not_tested(f"needs {' and '.join(need)} in the "
                                                  f"study's solvers"))

    def cens(names):
        c = [f"{n} {per[n]['censored']}" for n in names if per[n]["censored"]]
        return ("; censored at the budget (counted as " f"{budget}: a lower bound): "
                + ", ".join(c)) if c else ""

    # claim 1: DE vs GA
    if "de_vs_ga" in ratios:
        r = ratios["de_vs_ga"]
        it, ev = r["iterations"], r["evaluations"]
        q = {n: np.nanmedian(np.asarray(per[n]["final_error_rad"], float)) for n in ("de", "ga")}
        ours = (f"GA/DE iterations to plateau {_ratio_text(it)}; evaluations "
                f"{_ratio_text(ev)}; mean iterations DE {_f(it['mean_x']):.3g}, GA "
                f"{_f(it['mean_y']):.3g}; median final error DE {q['de']:.2g} rad, GA "
                f"{q['ga']:.2g} rad after {budget} iterations{cens(('de', 'ga'))}")
        rows.append(verdicts.claim(ids[0], QUOTES[ids[0]], _setting(conv, "DE and GA, "
                                   f"population {conv['setting']['population']}"), papers[0],
                                   ours, verdicts.ratio(3.0, _f(it["estimate"]),
                                                        _f(it["ci_low"]), _f(it["ci_high"]))))
    else:
        rows.append(missing(ids[0], papers[0], ["de", "ga"]))
    # claim 5: absolute counts, then the ratio
    for i, p, name, paper in ((ids[1], papers[1], "hybrid", 12.0),
                              (ids[2], papers[2], "de", 25.0)):
        if name not in per:
            rows.append(missing(i, p, [name]))
            continue
        d = per[name]["plateau_iterations"]
        ours = f"{_mean_text(d)} iterations to plateau{cens((name,))}"
        if name == "hybrid" and "fabrik_stage_iterations" in per[name]:
            ours += (f"; of them FABRIK stage {_f(per[name]['fabrik_stage_iterations']['mean']):.3g}"
                     f" iterations on average")
        rows.append(verdicts.claim(i, QUOTES[i], _setting(conv, name), p, ours,
                                   verdicts.absolute(paper, d)))
    if "hybrid_vs_de" in ratios:
        r = ratios["hybrid_vs_de"]
        it, ev = r["iterations"], r["evaluations"]
        ours = (f"DE/hybrid iterations to plateau {_ratio_text(it)}; evaluations "
                f"{_ratio_text(ev)}{cens(('hybrid', 'de'))}")
        rows.append(verdicts.claim(ids[3], QUOTES[ids[3]], _setting(conv, "hybrid and DE"),
                                   papers[3], ours,
                                   verdicts.ratio(2.0, _f(it["estimate"]), _f(it["ci_low"]),
                                                  _f(it["ci_high"]))))
    else:
        rows.append(missing(ids[3], papers[3], ["hybrid", "de"]))
    return rows


def _comp_rows(comp: dict | None) -> list[dict]:
    ids = ("fabrik_complexity_joints", "de_complexity_gnd")
    papers = ("O(n): time ∝ n (log-log slope 1)", "O(G·N·D): time ∝ G·N·D (slope 1)")
    if comp is None:
        return [verdicts.claim(i, QUOTES[i], "complexity study", p, "—",
                               verdicts.not_tested("the complexity study was not run"))
                for i, p in zip(ids, papers)]
    s, sl, c = comp["setting"], comp["slopes"], comp["counts"]
    base = (f"cold start, {s['batch']} random workspace targets per call, synthetic "
            f"revolute chains, fixed work, {s['repeats']} repeats")
    fj = sl["fabrik_joints"]
    ours = (f"time per solve against n = {', '.join(map(str, fj['x']))}: slope "
            f"{_mean_text(fj['ci'])}; median {', '.join(f'{m:.3g}' for m in fj['median_ms'])} "
            f"ms per solve; traced work per iteration (exact) slope "
            f"{c['fabrik_elements_slope_joints']:.2f}")
    rows = [verdicts.claim(ids[0], QUOTES[ids[0]],
                           f"{base}; FABRIK, {s['fabrik_iterations']} iterations",
                           papers[0], ours, verdicts.absolute(1.0, fj["ci"]))]
    g = sl["de_gnd"]
    ours = (f"time per solve against G·N·D pooled over every DE configuration: slope "
            f"{_mean_text(g['ci'])}; by factor: N {_f(sl['de_population']['ci']['mean']):.2f} "
            f"{_ci(sl['de_population']['ci'], 2)}, G {_f(sl['de_generations']['ci']['mean']):.2f}"
            f" {_ci(sl['de_generations']['ci'], 2)}, D {_f(sl['de_joints']['ci']['mean']):.2f} "
            f"{_ci(sl['de_joints']['ci'], 2)}; evaluations reported = N (G + 1) and N "
            f"pointing-error evaluations per generation (exact): "
            f"{'yes' if c['de_evaluations_exact'] else 'no'}; traced work per generation "
            f"(exact) slope N {c['de_elements_slope_population']:.2f}, D "
            f"{c['de_elements_slope_joints']:.2f}")
    rows.append(verdicts.claim(ids[1], QUOTES[ids[1]],
                               f"{base}; DE best/1/bin, N ∈ {s['populations']}, G ∈ "
                               f"{s['generations']}, D ∈ {s['joints']}", papers[1], ours,
                               verdicts.absolute(1.0, g["ci"])))
    return rows


def claim_rows(conv: dict | None, comp: dict | None) -> list[dict]:
    """The claims-registry rows (verdicts.claim) of issue 29 claims 1, 5 and 7, ids
    :data:`CLAIM_IDS`; a study not run (None) gives "not tested" rows."""
    return _conv_rows(conv) + _comp_rows(comp)


# --------------------------------------------------------------------------- figures

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def convergence_figure(conv: dict, path: str) -> str:
    """Error against iteration and against evaluations, median and IQR band over targets,
    per solver (log scales), the plateau threshold dotted."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    grid = np.asarray(conv["evaluation_grid"], float)
    thr = conv["setting"]["threshold_rad"]
    for name, d in conv["solvers"].items():
        ci, ce = d["curve_iter"], d["curve_evals"]
        k = np.arange(1, len(ci["median"]) + 1)
        line, = a.plot(k, np.asarray(ci["median"], float), label=name, lw=1.3)
        a.fill_between(k, np.asarray(ci["q25"], float), np.asarray(ci["q75"], float),
                       color=line.get_color(), alpha=0.2, lw=0)
        b.plot(grid, np.asarray(ce["median"], float), color=line.get_color(), label=name,
               lw=1.3)
        b.fill_between(grid, np.asarray(ce["q25"], float), np.asarray(ce["q75"], float),
                       color=line.get_color(), alpha=0.2, lw=0)
    for ax in (a, b):
        ax.axhline(thr, color="k", ls=":", lw=1, label=f"plateau threshold {thr:g} rad")
        ax.set_yscale("log")
        ax.legend(fontsize=8)
    n = conv["setting"]["targets"]
    a.set(title=f"Cold-start convergence, median and IQR over {n} targets",
          xlabel="iteration (hybrid: FABRIK iterations, then DE generations)",
          ylabel="best pointing error (rad)")
    b.set(title="against objective evaluations", xlabel="evaluations (FK / objective)",
          ylabel="best pointing error (rad)", xscale="log")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def complexity_figure(comp: dict, path: str) -> str:
    """Median time per solve against joints (FABRIK, DE) and against N and G (DE), log-log."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    sl = comp["slopes"]
    for key, label in (("fabrik_joints", "FABRIK"), ("de_joints", "DE")):
        a.plot(sl[key]["x"], sl[key]["median_ms"], marker="o",
               label=f"{label}: slope {_f(sl[key]['ci']['mean']):.2f}")
    for key, label in (("de_population", "DE, against N"), ("de_generations",
                                                            "DE, against G")):
        b.plot(sl[key]["x"], sl[key]["median_ms"], marker="o",
               label=f"{label}: slope {_f(sl[key]['ci']['mean']):.2f}")
    a.set(title="time per solve against joints", xlabel="joints n",
          ylabel="median time per solve (ms)", xscale="log", yscale="log")
    b.set(title=f"DE time per solve (n = {comp['setting']['n0']})",
          xlabel="population N / generations G", ylabel="median time per solve (ms)",
          xscale="log", yscale="log")
    for ax in (a, b):
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- section

def _cell(d: dict) -> str:
    return f"{_f(d.get('mean')):.3g} {_ci(d)}"


def _complexity_words(sl: dict, cn: dict) -> list[str]:
    """Sentences reading the time slopes beside the exact work slopes."""
    out = []
    fab, work = _f(sl["fabrik_joints"]["ci"].get("mean")), cn["fabrik_elements_slope_joints"]
    if math.isfinite(fab):
        out.append(f"- FABRIK: time per solve grows as n^{fab:.2f} and the traced work of an "
                   f"iteration as n^{work:.2f} at these n (solvers/fabrik.py recomputes the "
                   f"forward kinematics of the chain after each joint's hinge update: n "
                   f"passes over n joints per iteration).")
    t_n, w_n = _f(sl["de_population"]["ci"].get("mean")), cn["de_elements_slope_population"]
    t_d, w_d = _f(sl["de_joints"]["ci"].get("mean")), cn["de_elements_slope_joints"]
    if math.isfinite(t_n) and math.isfinite(t_d):
        gap = ("the time grows more slowly than the work: a cost per call and per "
               "generation that does not scale with N or D still weighs at these sizes"
               if min(t_n / w_n, t_d / w_d) < 0.8 else "the time follows the work")
        out.append(f"- DE: time per solve grows as N^{t_n:.2f} and D^{t_d:.2f}, the traced "
                   f"work of a generation as N^{w_n:.2f} and D^{w_d:.2f}; {gap}.")
    return out


def section(conv: dict | None, comp: dict | None, figure_dir: str,
            link_dir: str | None = None) -> list[str]:
    """Markdown lines of the report section: figures (written into ``figure_dir``,
    linked relative to ``link_dir``, default ``figure_dir``), tables, wording generated
    from the figures and each study's cost."""
    os.makedirs(figure_dir, exist_ok=True)
    link_dir = figure_dir if link_dir is None else link_dir
    rel = lambda p: os.path.relpath(p, link_dir).replace(os.sep, "/")
    md = ["## Cold-start IK convergence and complexity (issue 29 claims 1, 5, 7)", ""]
    if conv is not None:
        s = conv["setting"]
        fig = convergence_figure(conv, os.path.join(figure_dir, "ik_convergence.png"))
        far = s.get("distance_to_solution_deg")
        far = (f" (the largest joint distance from q0 to the exact solution: median "
               f"{far['median']:.0f}°, least {far['min']:.0f}°)" if far else "")
        md += [f"Setting: {s['text']}{far}.  Budget {s['budget']} iterations per solver, "
               f"population {s['population']}; hybrid: {s['hybrid']}.  Plateau: "
               f"{s['plateau_rule']} (censored targets count as the budget).", "",
               f"![Cold-start convergence]({rel(fig)})", "",
               "| solver | iterations to plateau, mean [95 % CI] | median (IQR) | "
               "evaluations to plateau, mean [95 % CI] | censored | median final error (rad) |",
               "|---|---|---|---|---|---|"]
        for name, d in conv["solvers"].items():
            k = np.asarray(d["iterations_to_plateau"], float)
            if np.isfinite(k).any():
                q = np.nanpercentile(k, [25, 50, 75])
                mid = f"{q[1]:.3g} ({q[0]:.3g}–{q[2]:.3g})"
            else:
                mid = "— (none reached it)"
            md.append(f"| {name} | {_cell(d['plateau_iterations'])} | {mid} | "
                      f"{_cell(d['plateau_evaluations'])} | "
                      f"{d['censored']} of {k.size} | "
                      f"{np.nanmedian(np.asarray(d['final_error_rad'], float)):.2g} |")
        md.append("")
        words = {"de_vs_ga": ("GA", "DE"), "hybrid_vs_de": ("DE", "the hybrid")}
        for key, r in conv.get("ratios", {}).items():
            slow, fast = words[key]
            it = r["iterations"]
            md.append(f"- {slow} needs {_ratio_text(it)} the iterations of {fast} to reach "
                      f"the plateau ({_f(it['mean_y']):.3g} against {_f(it['mean_x']):.3g} "
                      f"on average), and {_ratio_text(r['evaluations'])} its evaluations.")
        bad = conv.get("hybrid_fabrik_stage_mismatch")
        if bad is not None:
            T = conv["setting"]["targets"]
            md.append("- The hybrid's FABRIK stage, replayed by the FABRIK solver from the "
                      "same start, " + ("ran the same iteration count on every target."
                                        if bad == 0 else f"ran a different iteration count "
                                        f"on {bad} of {T} targets."))
        c = conv["cost"]
        md += ["", f"Cost: {c['targets']} targets, {c['solves']} batched solves, "
                   f"{c['wall_s']:.1f} s wall time on this machine (compilation included).",
               ""]
    if comp is not None:
        s, sl, cn = comp["setting"], comp["slopes"], comp["counts"]
        fig = complexity_figure(comp, os.path.join(figure_dir, "ik_complexity.png"))
        md += [f"Complexity: {s['text']}.", "", f"![Time per solve]({rel(fig)})", "",
               "| quantity | against | values | log-log slope, mean [95 % CI over repeats] |",
               "|---|---|---|---|"]
        for key, what, against in (("fabrik_joints", "FABRIK time per solve", "joints n"),
                                   ("de_joints", "DE time per solve", "joints D"),
                                   ("de_population", "DE time per solve", "population N"),
                                   ("de_generations", "DE time per solve", "generations G"),
                                   ("de_gnd", "DE time per solve", "G·N·D (pooled)")):
            d = sl[key]
            md.append(f"| {what} | {against} | {', '.join(map(str, d['x']))} | "
                      f"{_cell(d['ci'])} |")
        md += ["", f"Exact counts (deterministic, from the traced programs): traced work of "
                   f"one FABRIK iteration against n, slope {cn['fabrik_elements_slope_joints']:.2f}"
                   f" ({', '.join(map(str, cn['fabrik_elements_per_iteration']))} array "
                   f"elements); of one DE generation against N, slope "
                   f"{cn['de_elements_slope_population']:.2f}, against D, slope "
                   f"{cn['de_elements_slope_joints']:.2f}.  Every DE solve reported N (G + 1) "
                   f"evaluations and traced N pointing-error evaluations per generation: "
                   f"{'yes' if cn['de_evaluations_exact'] else 'no'}.",
               ""] + _complexity_words(sl, cn) + [
               "", f"Cost: {comp['cost']['configs']} configurations, "
                   f"{comp['cost']['solves']} solves, {comp['cost']['wall_s']:.1f} s wall time "
                   f"on this machine" + (f" ({comp['cost']['compile_s']:.1f} s of it "
                                         f"compiling and first calls)."
                                         if comp["cost"].get("compile_s") is not None
                                         else "."), ""]
    if conv is None and comp is None:
        md += ["Neither study was run.", ""]
    return md


__all__ = ["CLAIM_IDS", "QUOTES", "claim_rows", "complexity_figure", "convergence_figure",
           "section"]
