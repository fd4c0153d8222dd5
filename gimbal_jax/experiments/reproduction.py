"""Does ``gimbal-jax reproduce`` reproduce?  (issue 29 item 9, no JAX)

reproduce computes every run fresh by default and then sets its figures beside the ones
the report folder held before (the committed report, in a checkout):

* :class:`Ledger`: what each section computed (runs, wall time) and whether it was
  recomputed or resumed, for the screen and the report's cost table;
* :func:`figures_of`: every figure of the sweep folders: per folder, per cell (solver,
  scenario, trajectory and any swept parameter), the mean of each reported metric with
  its nominal 95 % interval over seeds (stats.describe) — written to ``figures.json``;
* :func:`compare`: committed against fresh.  A figure *agrees* when it is within 0.1 %
  (relative; 1e-12 absolute) of the committed value where the code is unchanged (the same
  source digest), and inside the committed interval otherwise; NaN agrees with NaN.
"""
from __future__ import annotations

import json
import math
import os
import time

from .stats import describe

#: the metrics whose means the comparison covers (timings are left out: they are this
#: machine's, not the code's)
METRICS = ("los_error_deg", "encoder_los_error_deg", "los_error_p99_deg", "window_error_deg",
           "los_jitter_33ms_urad", "energy_pos_J", "ik_iterations", "ik_error_rad",
           "reversal_peak_deg", "s3_peak_deg")
#: the row keys that name a cell (besides swept parameters, which contain a dot)
CELL_KEYS = ("solver", "scenario", "trajectory")
FIGURES = "figures.json"
REL_TOL, ABS_TOL = 1e-3, 1e-12


class Ledger:
    """Runs and wall time of each part of a reproduce run."""

    def __init__(self, resume: bool):
        self.resume = resume
        self.entries: list[dict] = []
        self.t0 = time.perf_counter()

    def add(self, section: str, what: str, runs: int, seconds: float, resumed: bool = False,
            unit: str = "runs"):
        """``unit``: "runs" (closed-loop simulations and hardware-loop runs, what the
        report's run count counts) or "IK solves" (the IK-only studies)."""
        self.entries.append({"section": section, "what": what, "runs": int(runs),
                             "seconds": float(seconds), "resumed": bool(resumed),
                             "unit": unit})
        print(f"reproduce: {section}: {what}: {runs} {unit} in {seconds:.0f} s"
              + (" (resumed)" if resumed else ""))

    @property
    def runs(self) -> int:
        """Closed-loop runs (simulator and hardware loop)."""
        return sum(e["runs"] for e in self.entries if e.get("unit", "runs") == "runs")

    @property
    def solves(self) -> int:
        """IK solves of the IK-only studies."""
        return sum(e["runs"] for e in self.entries if e.get("unit") == "IK solves")

    def table(self) -> list[str]:
        """Markdown: the cost of each part, and the total."""
        md = ["| section | what | runs | IK solves | wall time (s) |", "|---|---|---|---|---|"]
        for e in self.entries:
            n = f"{e['runs']}"
            cells = (n, "") if e.get("unit", "runs") == "runs" else ("", n)
            md.append(f"| {e['section']} | {e['what']}{' (resumed)' if e['resumed'] else ''} | "
                      f"{cells[0]} | {cells[1]} | {e['seconds']:.0f} |")
        total = time.perf_counter() - self.t0
        md.append(f"| **total** | | **{self.runs}** | **{self.solves}** | **{total:.0f}** |")
        return md


def _cell(r: dict) -> str:
    keys = [k for k in CELL_KEYS if k in r] + sorted(k for k in r if "." in k)
    return "/".join(f"{r[k]}" for k in keys)


def figures_of(folders: dict[str, list[dict]]) -> dict:
    """{"folder/cell/metric": {"value", "ci_low", "ci_high", "n"}} over ``folders``
    ({folder name: load_results rows})."""
    out = {}
    for folder, rows in folders.items():
        cells: dict[str, list[dict]] = {}
        for r in rows:
            cells.setdefault(_cell(r), []).append(r)
        for cell, rs in sorted(cells.items()):
            for m in METRICS:
                x = [float(r[m]) for r in rs if isinstance(r.get(m), (int, float))]
                if not x:
                    continue
                d = describe(x)
                out[f"{folder}/{cell}/{m}"] = {k: _clean(d[k2]) for k, k2 in (
                    ("value", "mean"), ("ci_low", "ci_low"), ("ci_high", "ci_high"))}
                out[f"{folder}/{cell}/{m}"]["n"] = d["n"]
    return out


def _clean(x):
    return None if x is None or not math.isfinite(x) else float(x)


def write(path: str, source: str, runs: int, figures: dict) -> None:
    from .store import atomic_write_json
    atomic_write_json(path, {"source": source, "runs": runs, "figures": figures})


def read(path: str):
    """The figures a folder held before this run, or None (absent or unreadable)."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("figures"), dict):
        return None
    return data


def agrees(old: dict, new: dict, same_source: bool) -> bool:
    a, b = old.get("value"), new.get("value")
    if a is None or b is None:
        return a is None and b is None
    if abs(a - b) <= max(REL_TOL * abs(a), ABS_TOL):
        return True
    if same_source:
        return False
    lo, hi = old.get("ci_low"), old.get("ci_high")
    return lo is not None and hi is not None and lo <= b <= hi


def compare(committed, fresh: dict, source: str) -> tuple[list[str], list[str]]:
    """(summary lines for the report, the full table) of committed against fresh."""
    if committed is None:
        return (["No figures were stored in this folder before (no figures.json): nothing to "
                 "compare with.  This run's are stored for the next one."], [])
    same = committed.get("source") == source
    old = committed["figures"]
    rule = ("within 0.1 % (the same source digest: the code path is unchanged)" if same else
            f"inside the committed 95 % interval (source {committed.get('source', '?')} → "
            f"{source})")
    rows, differ, missing, agree = [], [], [], 0
    for k in sorted(set(old) | set(fresh)):
        if k not in fresh:
            missing.append(k)
            rows.append(f"| {k} | {_v(old[k])} | – | not computed now |")
            continue
        if k not in old:
            rows.append(f"| {k} | – | {_v(fresh[k])} | new |")
            continue
        ok = agrees(old[k], fresh[k], same)
        agree += ok
        if not ok:
            differ.append(k)
        rows.append(f"| {k} | {_v(old[k])} | {_v(fresh[k])} | {'agrees' if ok else '**differs**'} |")
    both = len(set(old) & set(fresh))
    summary = [f"{both} figures of the {committed.get('runs', '?')}-run report this folder held "
               f"were recomputed: **{agree} agree, {len(differ)} differ** (rule: {rule}); "
               f"{len(missing)} were not computed now, "
               f"{len(set(fresh) - set(old))} are new.  The full table: `reproduction.md`."]
    if differ:
        summary += ["", "Figures that differ:", ""] + [
            f"- `{k}`: {_v(old[k])} → {_v(fresh[k])}" for k in differ[:40]]
        if len(differ) > 40:
            summary.append(f"- … and {len(differ) - 40} more (reproduction.md)")
    table = ["| figure (folder/cell/metric) | committed | fresh | |", "|---|---|---|---|"] + rows
    return summary, table


def _v(d: dict) -> str:
    v = d.get("value")
    if v is None:
        return "NaN"
    lo, hi = d.get("ci_low"), d.get("ci_high")
    return f"{v:.6g}" + (f" [{lo:.4g}, {hi:.4g}]" if lo is not None and hi is not None else "")


def folder_rows(out: str, names) -> dict:
    """{name: rows} of the sweep folders under ``out`` that exist."""
    from .store import load_results
    return {n: load_results(os.path.join(out, n)) for n in names
            if os.path.isfile(os.path.join(out, n, "manifest.json"))}
