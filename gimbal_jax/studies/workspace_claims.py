"""Claims 2–4 of issue 29 (paper sections 3.2–3.3): continuous against abrupt
trajectories, two against three joints, and precision across the workspace and near the
joint limits — each a claims-registry row by the report's one verdict rule
(experiments/verdicts.py), and the report's section of tables.

Inputs (the caller, cli/reproduce, runs and loads them):

* ``paper_rows``: sweeps/paper.yaml (two-axis, the paper protocol);
* ``three_rows``: sweeps/three_axis.yaml (the same protocol on the three-axis gimbal);
* ``revlim_rows``: sweeps/reversals_limits.yaml (moving20/moving45 reversals and the
  ``near_limits`` trajectory), with the LOS oscillation of :func:`with_trace_oscillation`
  where its traces were read;
* ``ik_ws``: studies/ik_workspace.ik_workspace (IK only: spread over the workspace
  and near the limits, time per solve on two and three joints, IK-only tracking).

How each claim is judged (every comparison is the paired 95 % interval of the relative
change of the means, stats.relative_change_resolved, pairs matched by scenario, trajectory and
seed — or by IK-only run):

* ``fabrik_best_continuous``: FABRIK's mean LOS error against every other solver on the
  continuous trajectories (circular, sinusoidal), verdicts.ordering (lower is better);
* ``de_best_abrupt``: DE against every other solver on the reversal peak
  (``reversal_peak_deg``, sim/metrics.py R1) of moving45 and moving20 and on the mean LOS
  error of near_limits, one ordering over all of them;
* ``dof_ranking_consistent``: every pair of solvers the two-axis runs order (interval
  excluding 0) must be ordered the same way on three axes: an ordering whose entries are
  the two-axis winner against the loser on three axes (a pair tied on two axes has no
  order to keep and is listed beside it);
* ``dof_time_increase``: time per solve three-axis / two-axis per solver (IK only, paired
  by run), verdicts.ratio against 3/2, the ratio "proportional to the number of degrees
  of freedom" would give;
* ``de_consistent_workspace``: DE's SD of the IK error over a run's targets against
  FABRIK's, over the workspace and near the limits (cold start), ordering (lower better);
* ``fabrik_oscillation_near_limits``: DE's oscillation (RMS second difference,
  ik_workspace.oscillation) near the limits against FABRIK's, in the closed loop (LOS
  error vector) and IK only (deviation from the exact solution), ordering (lower
  better); FABRIK near the limits against FABRIK on circular is shown beside it.
"""
from __future__ import annotations

import itertools
import math
from typing import Mapping, Sequence

import numpy as np

from ..experiments import stats
from ..experiments import verdicts as V
from .ik_workspace import NEAR_LIMIT_DEG, NEAR_LIMIT_MIN_DEG

SOLVERS = ("fabrik", "de", "hybrid", "pso", "ga")
#: the "continuous and regular trajectories" of the claim
CONTINUOUS = ("circular", "sinusoidal")
#: trajectories with abrupt direction changes (components/trajectories.TRIANGLES)
REVERSING = ("moving45", "moving20")
NEAR_LIMITS = "near_limits"
#: what pairs two runs
PAIR_KEYS = ("scenario", "trajectory", "seed")
#: the closed-loop oscillation metric :func:`with_trace_oscillation` adds (deg)
OSC_METRIC = "los_osc_d2_deg"
#: "a slight increase in computation time proportional to the number of degrees of
#: freedom": 3 joints / 2 joints
DOF_RATIO = 1.5
IDS = ("fabrik_best_continuous", "de_best_abrupt", "dof_ranking_consistent",
       "dof_time_increase", "de_consistent_workspace", "fabrik_oscillation_near_limits")

__all__ = ["CONTINUOUS", "DOF_RATIO", "IDS", "OSC_METRIC", "PAIR_KEYS", "claim_rows",
           "paired", "section", "trace_oscillation", "with_trace_oscillation"]


# --------------------------------------------------------------------- pairing

def _num(r: Mapping, metric: str) -> float:
    v = r.get(metric)
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _index(rows, solver: str, metric: str, sel: Mapping) -> dict:
    out = {}
    for r in rows or ():
        if r.get("solver") != solver or any(r.get(k) not in v for k, v in sel.items()):
            continue
        out[tuple(r.get(k) for k in PAIR_KEYS)] = _num(r, metric)
    return out


def paired(rows_a, a: str, b: str, metric: str, rows_b=None, **sel) -> tuple:
    """(x_a, x_b) float arrays of ``metric`` for solver ``a`` in ``rows_a`` and solver
    ``b`` in ``rows_b`` (default ``rows_a``), matched by :data:`PAIR_KEYS`; ``sel``
    restricts a key to a tuple of values (``trajectory=("circular",)``)."""
    ia = _index(rows_a, a, metric, sel)
    ib = _index(rows_a if rows_b is None else rows_b, b, metric, sel)
    keys = sorted((k for k in ia if k in ib), key=repr)
    return (np.array([ia[k] for k in keys], float), np.array([ib[k] for k in keys], float))


def _rc(x, y) -> dict:
    """stats.relative_change_resolved of y against x (the interval's signs independent of
    the bootstrap seed); NaN-filled when there are no pairs."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size == 0:
        return {"estimate": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n_pairs": 0}
    return stats.relative_change_resolved(x, y)


def _p(v: float) -> str:
    """A percentage, signed, with the digits a small one needs (−0.015, not −0.0)."""
    return f"{v:+.1f}" if abs(v) >= 1 else f"{v:+.2g}"


def _pct(rc: Mapping) -> str:
    """"+12.3 % [+1.5, +20] (n = 36)" from a relative change (fractions)."""
    e, lo, hi = (100 * rc.get(k, math.nan) for k in ("estimate", "ci_low", "ci_high"))
    n = rc.get("n_pairs", 0)
    if not math.isfinite(e):
        return f"– (n = {n})"
    ci = f" [{_p(lo)}, {_p(hi)}]" if math.isfinite(lo) and math.isfinite(hi) else ""
    return f"{_p(e)} %{ci} (n = {n})"


def _mean_ci(x, unit: str = "°", fmt: str = ".3g") -> str:
    d = stats.describe(np.asarray(x, float))
    if d["n"] == 0:
        return "–"
    lo, hi = d["ci_low"], d["ci_high"]
    ci = f" [{lo:{fmt}}, {hi:{fmt}}]" if math.isfinite(lo) and math.isfinite(hi) else ""
    return f"{d['mean']:{fmt}}{unit}{ci} (n = {d['n']})"


def _quote(cid: str) -> str:
    from ..experiments.claims import REGISTRY

    return REGISTRY[cid][0] if cid in REGISTRY else cid


def _solvers(rows) -> list[str]:
    present = {r.get("solver") for r in rows or ()}
    return [s for s in SOLVERS if s in present]


# --------------------------------------------------------------------- traces

def trace_oscillation(out_dir: str) -> dict:
    """{case id: RMS second difference (deg) of the LOS pointing-error vector} of a sweep
    folder's traces (traces.npz, every ``trace_every`` control steps): the error vector
    is (Δaz·cos el, Δel) of the LOS (los_azel_deg) against the target's azimuth and
    elevation at the same instants (report.target_path, the run's replicate phase), and
    its oscillation is ik_workspace.oscillation's ``d2_rms`` — 0 for a steady offset or
    a drift, 4a for a ±a alternation at the trace rate."""
    import json
    import os

    from .ik_workspace import oscillation
    from ..experiments.report import target_path
    from ..experiments.store import load_results

    rows = load_results(out_dir)
    with open(os.path.join(out_dir, "manifest.json")) as fh:
        duration = float(json.load(fh)["spec"]["simulation"]["duration_s"])
    tr = np.load(os.path.join(out_dir, "traces.npz"))
    by_case = {int(c): i for i, c in enumerate(tr["case_id"])}
    azel = tr["los_azel_deg"]
    out = {}
    for r in rows:
        i = by_case.get(int(r["case"]))
        if i is None:
            continue
        los = np.asarray(azel[i], np.float64)                    # (T, 2) deg
        t = (np.arange(los.shape[0]) + 1) * (duration / los.shape[0])
        tgt, _ = target_path(r["trajectory"], int(r["seed"]), t)
        d_az = (los[:, 0] - tgt[:, 0] + 180.0) % 360.0 - 180.0
        e = np.stack([d_az * np.cos(np.radians(tgt[:, 1])), los[:, 1] - tgt[:, 1]], 1)
        out[int(r["case"])] = oscillation(e)["d2_rms"]
    return out


def with_trace_oscillation(rows: Sequence[Mapping], out_dir: str) -> list[dict]:
    """``rows`` (load_results(out_dir)) with :data:`OSC_METRIC` added from the folder's
    traces (NaN for a run without a trace)."""
    osc = trace_oscillation(out_dir)
    return [{**r, OSC_METRIC: osc.get(int(r["case"]), math.nan)} for r in rows]


# --------------------------------------------------------------------- the claims

def _fabrik_best_continuous(paper_rows) -> dict:
    cid = "fabrik_best_continuous"
    setting = ("paper protocol, two-axis, circular + sinusoidal, S1–S3; mean LOS error, "
               "FABRIK against each other solver, paired by scenario/trajectory/seed")
    others = [s for s in _solvers(paper_rows) if s != "fabrik"]
    if "fabrik" not in _solvers(paper_rows) or not others:
        return V.claim(cid, _quote(cid), setting, "FABRIK lowest", "–",
                       V.not_tested("the paper sweep has no FABRIK runs to compare"))
    rcs = {o: _rc(*paired(paper_rows, o, "fabrik", "los_error_deg", trajectory=CONTINUOUS))
           for o in others}
    ours = "; ".join(f"FABRIK vs {o} {_pct(rc)}" for o, rc in rcs.items())
    return V.claim(cid, _quote(cid), setting, "FABRIK lowest (no figure)", ours,
                   V.ordering("fabrik", rcs))


def _abrupt_rcs(revlim_rows) -> dict:
    """{label: relative change of DE against the other solver} on the reversal peaks
    and the near-limit error."""
    trajs = {r.get("trajectory") for r in revlim_rows or ()}
    rcs = {}
    for o in (s for s in _solvers(revlim_rows) if s != "de"):
        for tr in REVERSING:
            if tr in trajs:
                rcs[f"{o} ({tr} reversal peak)"] = _rc(*paired(
                    revlim_rows, o, "de", "reversal_peak_deg", trajectory=(tr,)))
        if NEAR_LIMITS in trajs:
            rcs[f"{o} ({NEAR_LIMITS} LOS error)"] = _rc(*paired(
                revlim_rows, o, "de", "los_error_deg", trajectory=(NEAR_LIMITS,)))
    return rcs


def _de_best_abrupt(revlim_rows) -> dict:
    cid = "de_best_abrupt"
    setting = ("sweeps/reversals_limits.yaml: two-axis, paper protocol, S1–S3; the reversal "
               "peak (largest error in the 1 s after a reversal, R1) on moving45 and moving20 "
               "and the mean LOS error on near_limits, DE against each other solver")
    if "de" not in _solvers(revlim_rows):
        return V.claim(cid, _quote(cid), setting, "DE best (no figure)", "–",
                       V.not_tested("the reversal and joint-limit sweep did not run"))
    rcs = _abrupt_rcs(revlim_rows)
    ours = "; ".join(f"DE vs {k} {_pct(rc)}" for k, rc in rcs.items()) or "–"
    return V.claim(cid, _quote(cid), setting, "DE best (no figure)", ours, V.ordering("de", rcs))


def ranking_pairs(paper_rows, three_rows, metric: str = "los_error_deg") -> dict:
    """The pairwise comparisons behind ``dof_ranking_consistent``: {"ordered": {label:
    relative change of the two-axis winner against the loser on three axes}, "two":
    {(a, b): relative change of a against b, two-axis}, "three": {(a, b): the same,
    three-axis}, "tied": [(a, b) tied on two axes]}."""
    common = [s for s in _solvers(paper_rows) if s in _solvers(three_rows)]
    out = {"ordered": {}, "two": {}, "three": {}, "tied": []}
    for a, b in itertools.combinations(common, 2):
        rc2 = _rc(*paired(paper_rows, b, a, metric))
        rc3 = _rc(*paired(three_rows, b, a, metric))
        out["two"][(a, b)], out["three"][(a, b)] = rc2, rc3
        d = V.direction(rc2)
        if d == "lower":
            out["ordered"][f"{b} against {a}"] = rc3
        elif d == "higher":
            out["ordered"][f"{a} against {b}"] = _rc(*paired(three_rows, a, b, metric))
        elif d == "none":
            out["tied"].append((a, b))
    return out


def _kendall_tau(x: Sequence[float], y: Sequence[float]) -> float:
    """Kendall's τ-a of two equally long sequences (pairs tied in either count 0)."""
    n, s = len(x), 0
    for i, j in itertools.combinations(range(n), 2):
        s += int(np.sign(x[i] - x[j]) * np.sign(y[i] - y[j]))
    return 2.0 * s / (n * (n - 1)) if n > 1 else math.nan


def _dof_ranking(paper_rows, three_rows) -> dict:
    cid = "dof_ranking_consistent"
    setting = ("paper protocol (S1–S3 × circular, sinusoidal, step, moving45) on two_axis.yaml "
               "and three_axis.yaml; mean LOS error; consistent = every solver pair reads "
               "the same on both (lower, higher or no difference shown, by its paired "
               "interval)")
    if not _solvers(three_rows) or not _solvers(paper_rows):
        return V.claim(cid, _quote(cid), setting, "same ranking (no figure)", "–",
                       V.not_tested("the three-axis sweep did not run"))
    P = ranking_pairs(paper_rows, three_rows)
    common = [s for s in _solvers(paper_rows) if s in _solvers(three_rows)]
    m2 = [np.nanmean([_num(r, "los_error_deg") for r in paper_rows if r["solver"] == s])
          for s in common]
    m3 = [np.nanmean([_num(r, "los_error_deg") for r in three_rows if r["solver"] == s])
          for s in common]
    order = lambda m: " < ".join(s for _, s in sorted(zip(m, common)))   # noqa: E731
    parts = [f"two-axis order by mean {order(m2)}; three-axis {order(m3)}; Kendall τ of the "
             f"means {_kendall_tau(m2, m3):+.2f}",
             f"{len(P['ordered'])} of {len(P['two'])} pairs ordered on two axes; three axes: "
             + (", ".join(f"{k} {_pct(rc)}" for k, rc in P["ordered"].items()) or "–")]
    if P["tied"]:
        flips = [f"{a}/{b}: {V.comparison(a, b, P['three'][(a, b)])}" for a, b in P["tied"]]
        parts.append("tied on two axes: " + "; ".join(flips))
    # every pair's reading (lower / higher / no difference) must be the same on both
    verdict = V.consistent({f"{a} vs {b}": (P["two"][(a, b)], P["three"][(a, b)])
                            for (a, b) in P["two"] if (a, b) in P["three"]})
    return V.claim(cid, _quote(cid), setting, "same ranking (no figure)", "; ".join(parts),
                   verdict)


def time_ratios(ik_ws: Mapping) -> dict:
    """{solver: (ratio, low, high, relative change dict)}: time per solve three-axis /
    two-axis, paired by IK-only run (ratio = 1 + relative change)."""
    out = {}
    for s, T in (ik_ws or {}).get("time_us", {}).items():
        if not T.get("two_axis") or not T.get("three_axis"):
            continue
        rc = _rc(T["two_axis"], T["three_axis"])
        out[s] = (1 + rc["estimate"], 1 + rc["ci_low"], 1 + rc["ci_high"], rc)
    return out


def _dof_time(ik_ws) -> dict:
    cid = "dof_time_increase"
    setting = ("IK only, cold start, the workspace targets of each run solved one after "
               "another on two_axis.yaml and three_axis.yaml (the same points), time per "
               "solve three-axis / two-axis per solver, paired by run")
    R = time_ratios(ik_ws)
    if not R:
        return V.claim(cid, _quote(cid), setting, f"{DOF_RATIO:g}× (3/2 joints)", "–",
                       V.not_tested("the IK-only timing did not run"))
    ours = "; ".join(f"{s} {r:.2f}× [{lo:.2f}, {hi:.2f}] (n = {rc['n_pairs']})"
                     for s, (r, lo, hi, rc) in R.items())
    verdict = "; ".join(f"{s}: {V.ratio(DOF_RATIO, r, lo, hi)}" for s, (r, lo, hi, _) in R.items())
    return V.claim(cid, _quote(cid), setting, f"{DOF_RATIO:g}× (3/2 joints; \"slight\")", ours,
                   verdict)


def _near_text(settings: Mapping) -> str:
    lo, hi = settings.get("near_limit_deg", (NEAR_LIMIT_MIN_DEG, NEAR_LIMIT_DEG))
    return f"{lo:g}–{hi:g}°"


def _spread_rcs(ik_ws, start: str = "cold") -> dict:
    sp = (ik_ws or {}).get("spread", {})
    if "fabrik" not in sp or "de" not in sp:
        return {}
    return {f"fabrik ({st.replace('_', ' ')}, {start} start)":
            _rc(sp["fabrik"][st][start]["sd_deg"], sp["de"][st][start]["sd_deg"])
            for st in ("workspace", "near_limits")}


def _de_consistent(ik_ws) -> dict:
    cid = "de_consistent_workspace"
    st = (ik_ws or {}).get("settings", {})
    setting = (f"IK only, two-axis: per run {st.get('grid_targets', '?')} targets on a "
               f"jittered grid over the joint ranges and {st.get('near_limit_targets', '?')} "
               f"within {_near_text(st)} of a stop; SD of the pointing error over a run's "
               f"targets, DE against FABRIK, paired by run, cold start (warm start shown)")
    rcs = _spread_rcs(ik_ws, "cold")
    if not rcs:
        return V.claim(cid, _quote(cid), setting, "DE more consistent (no figure)", "–",
                       V.not_tested("the IK-only workspace check did not run"))
    sp = ik_ws["spread"]
    parts = []
    for s in ("de", "fabrik"):
        for set_ in ("workspace", "near_limits"):
            sd = _mean_ci(sp[s][set_]["cold"]["sd_deg"], "°")
            parts.append(f"{s} {set_.replace('_', ' ')} SD {sd}")
    parts += [f"DE vs {k} {_pct(rc)}" for k, rc in {**rcs, **_spread_rcs(ik_ws, 'warm')}.items()]
    return V.claim(cid, _quote(cid), setting, "DE more consistent (no figure)", "; ".join(parts),
                   V.ordering("de", rcs))


def _osc_rcs(revlim_rows, ik_ws) -> dict:
    rcs = {}
    if OSC_METRIC in {k for r in revlim_rows or () for k in r}:
        x = paired(revlim_rows, "fabrik", "de", OSC_METRIC, trajectory=(NEAR_LIMITS,))
        if x[0].size:
            rcs["fabrik (closed loop, LOS error)"] = _rc(*x)
    tk = (ik_ws or {}).get("tracking", {})
    if "fabrik" in tk and "de" in tk and NEAR_LIMITS in tk["fabrik"]:
        rcs["fabrik (IK only, deviation from the exact solution)"] = _rc(
            tk["fabrik"][NEAR_LIMITS]["d2_rms_deg"], tk["de"][NEAR_LIMITS]["d2_rms_deg"])
    return rcs


def _oscillation(revlim_rows, ik_ws) -> dict:
    cid = "fabrik_oscillation_near_limits"
    setting = ("near_limits (azimuth to 3° of +170°, elevation to 1.1° of −45°): RMS second "
               "difference of the LOS error vector at the 100 Hz trace (closed loop, "
               "sweeps/reversals_limits.yaml, paired by scenario/seed) and of the IK-only "
               "warm-started solution's deviation from the exact one at 50 Hz (paired by "
               "run); DE against FABRIK")
    rcs = _osc_rcs(revlim_rows, ik_ws)
    if not rcs:
        return V.claim(cid, _quote(cid), setting, "FABRIK oscillates (no figure)", "–",
                       V.not_tested("neither the near-limit sweep's traces nor the IK-only "
                                    "tracking were available"))
    parts = [f"DE vs {k} {_pct(rc)}" for k, rc in rcs.items()]
    tk = (ik_ws or {}).get("tracking", {}).get("fabrik", {})
    if NEAR_LIMITS in tk and "circular" in tk:
        rc = _rc(tk["circular"]["d2_rms_deg"], tk[NEAR_LIMITS]["d2_rms_deg"])
        parts.append(f"FABRIK near_limits vs circular (IK only) {_pct(rc)}: "
                     f"{V.comparison('near_limits', 'circular', rc)}")
    return V.claim(cid, _quote(cid), setting, "FABRIK oscillates (no figure)", "; ".join(parts),
                   V.ordering("de", rcs))


def claim_rows(paper_rows, three_rows, revlim_rows, ik_ws: Mapping | None, *,
               design: str = "paper") -> list[dict]:
    """The six claims-registry rows (:data:`IDS`, verdicts.claim), each "not tested"
    with the reason where its inputs are missing (None or empty).  ``design`` labels
    every row (the sweeps here run the paper's design; the IK-only rows, which have no
    controller, say "IK only" in their setting)."""
    rows = [_fabrik_best_continuous(paper_rows), _de_best_abrupt(revlim_rows),
            _dof_ranking(paper_rows, three_rows), _dof_time(ik_ws), _de_consistent(ik_ws),
            _oscillation(revlim_rows, ik_ws)]
    for r in rows:
        r["design"] = design
    return rows


# --------------------------------------------------------------------- the section

def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows])


def _comparison_table(paper_rows, three_rows, revlim_rows) -> list[str]:
    """One line per pairwise comparison behind the orderings of claims 2 and 3."""
    out = []
    for o in (s for s in _solvers(paper_rows) if s != "fabrik"):
        rc = _rc(*paired(paper_rows, o, "fabrik", "los_error_deg", trajectory=CONTINUOUS))
        out.append(("fabrik_best_continuous", "circular + sinusoidal, LOS error",
                    f"fabrik vs {o}", _pct(rc), V.comparison("fabrik", o, rc)))
    for k, rc in _abrupt_rcs(revlim_rows).items():
        other, what = k.split(" ", 1)
        out.append(("de_best_abrupt", what.strip("()"), f"de vs {other}", _pct(rc),
                    V.comparison("de", other, rc)))
    if _solvers(three_rows) and _solvers(paper_rows):
        P = ranking_pairs(paper_rows, three_rows)
        for (a, b), rc2 in P["two"].items():
            rc3 = P["three"][(a, b)]
            out.append(("dof_ranking_consistent", "all four trajectories, LOS error",
                        f"{a} vs {b}", f"two-axis {_pct(rc2)}; three-axis {_pct(rc3)}",
                        f"two-axis: {V.comparison(a, b, rc2)}; three-axis: "
                        f"{V.comparison(a, b, rc3)}"))
    if not out:
        return []
    return _table(("claim", "setting", "comparison", "change of the means [95 % CI]",
                   "reading"), out)


def _dof_table(paper_rows, three_rows, ik_ws) -> list[str]:
    """Per solver: mean LOS error and IK iterations on two and three axes (closed
    loop), and the IK-only time per solve."""
    R = time_ratios(ik_ws)
    T = (ik_ws or {}).get("time_us", {})
    rows = []
    for s in SOLVERS:
        if s not in _solvers(paper_rows) and s not in T:
            continue
        e2 = [_num(r, "los_error_deg") for r in paper_rows or () if r.get("solver") == s]
        e3 = [_num(r, "los_error_deg") for r in three_rows or () if r.get("solver") == s]
        i2, i3 = paired(paper_rows, s, s, "ik_iterations", rows_b=three_rows)
        it = _rc(i2, i3)
        t = T.get(s, {})
        ratio = (f"{R[s][0]:.2f}× [{R[s][1]:.2f}, {R[s][2]:.2f}]" if s in R else "–")
        rows.append((s, _mean_ci(e2), _mean_ci(e3), _pct(it),
                     _mean_ci(t.get("two_axis", []), " µs"),
                     _mean_ci(t.get("three_axis", []), " µs"), ratio,
                     V.ratio(DOF_RATIO, *R[s][:3]) if s in R else V.not_tested("no timing")))
    if not rows:
        return []
    return _table(("solver", "LOS error, 2-axis", "LOS error, 3-axis",
                   "IK iterations 3- vs 2-axis", "time per solve, 2-axis",
                   "time per solve, 3-axis", "time ratio 3/2 [95 % CI]",
                   f"against {DOF_RATIO:g}×"), rows)


def _spread_table(ik_ws) -> list[str]:
    sp = (ik_ws or {}).get("spread", {})
    rows = []
    for s in (x for x in SOLVERS if x in sp):
        for st in ("workspace", "near_limits"):
            for start in ("cold", "warm"):
                d = sp[s][st][start]
                rows.append((s, st.replace("_", " "), start, _mean_ci(d["mean_deg"]),
                             _mean_ci(d["sd_deg"]), _mean_ci(d["p95_deg"])))
    if not rows:
        return []
    return _table(("solver", "targets", "start", "mean IK error", "SD over targets",
                   "p95 over targets"), rows)


def _osc_table(revlim_rows, ik_ws) -> list[str]:
    tk = (ik_ws or {}).get("tracking", {})
    have_loop = any(OSC_METRIC in r for r in revlim_rows or ())
    rows = []
    for s in SOLVERS:
        loop = [_num(r, OSC_METRIC) for r in revlim_rows or ()
                if r.get("solver") == s and r.get("trajectory") == NEAR_LIMITS]
        t = tk.get(s, {})
        if not (loop and have_loop) and not t:
            continue
        cells = [s, _mean_ci(loop) if have_loop else "–"]
        for tr in (NEAR_LIMITS, "circular"):
            d = t.get(tr)
            if not d:
                cells += ["–", "–"]
                continue
            extra = np.asarray(d["reversals"], float) - np.asarray(d["reversals_exact"], float)
            cells += [_mean_ci(d["d2_rms_deg"]), _mean_ci(extra, "", ".2g")]
        rows.append(cells)
    if not rows:
        return []
    return _table(("solver", "closed loop, near_limits: RMS Δ² of the LOS error",
                   "IK only, near_limits: RMS Δ² of the deviation",
                   "near_limits: joint-increment reversals beyond the exact solution's",
                   "IK only, circular: RMS Δ² of the deviation",
                   "circular: reversals beyond the exact solution's"), rows)


def section(paper_rows, three_rows, revlim_rows, ik_ws: Mapping | None) -> list[str]:
    """The report's markdown for claims 2–4: what ran, the claim rows' comparisons,
    two against three axes, the IK-only spread and the oscillation tables (lines)."""
    n = {k: len(v or ()) for k, v in (("two-axis paper", paper_rows), ("three-axis",
                                                                        three_rows),
                                      ("reversal and joint-limit", revlim_rows))}
    md = ["### Continuous and abrupt trajectories, two and three axes, the workspace "
          "(claims 2–4)", "",
          "Closed-loop runs: " + ", ".join(f"{v} {k}" for k, v in n.items()) + "."]
    if ik_ws:
        st = ik_ws.get("settings", {})
        md.append(f"IK only: {st.get('seeds')} runs of {st.get('grid_targets')} workspace "
                  f"and {st.get('near_limit_targets')} near-limit targets (within "
                  f"{_near_text(st)} of a stop), {st.get('track_duration_s')} s of "
                  f"warm-started tracking at {st.get('ik_rate_hz')} Hz per run and "
                  f"trajectory; {ik_ws.get('cost_s', math.nan):.0f} s of wall time.")
    md += ["", "Each comparison is the paired relative change of the means with its 95 % "
           "interval; a claim of the form \"X beats every other\" holds when every one of "
           "its comparisons reads lower (verdicts.ordering).  \"Consistent ranking\" means "
           "that every pair of solvers reads the same on three axes as on two (lower, "
           "higher or no difference shown; verdicts.consistent).", ""]
    for part, title in ((_comparison_table(paper_rows, three_rows, revlim_rows),
                         "**Comparisons.**"),
                        (_dof_table(paper_rows, three_rows, ik_ws),
                         "**Two against three axes** (closed loop: mean LOS error, deg; "
                         "IK only: time per cold solve, one solve after another)."),
                        (_spread_table(ik_ws),
                         "**IK precision across the workspace** (IK only, two-axis; "
                         "pointing error of the returned angles, deg; mean over runs of "
                         "each run's figure over its targets)."),
                        (_osc_table(revlim_rows, ik_ws),
                         "**Oscillation near the limits** (RMS second difference, deg per "
                         "sample²: closed loop at the 100 Hz trace, IK only at 50 Hz; "
                         "reversals: sign changes of the joint increments, per run).")):
        if part:
            md += [title, ""] + part + [""]
    return md
