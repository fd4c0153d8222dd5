"""One verdict rule for the paper report (issue 29): every table that says "holds",
"lower than", "no difference shown" or "not testable" says it by these functions, and
the report states :data:`RULE` at its top.

The rule reads intervals, never p-values, so that the word beside a figure is decided by
the interval printed beside it (docs/conventions.md#statistics):

* an **absolute** figure of the paper holds when it lies inside our nominal 95 %
  interval of the mean over distinct runs (:func:`absolute`);
* a **relative** figure ("x % below") holds when the paper's percentage lies inside our
  paired 95 % interval of the relative change; "holds only in direction" when that
  interval excludes 0 on the paper's side but not the paper's magnitude; "does not hold"
  otherwise, saying whether ours shows no difference or the opposite (:func:`relative`);
* a **ratio** ("three times faster") likewise with the interval of the ratio
  (:func:`ratio`);
* a **comparison** with no paper figure ("a lower than b") is read from the sign of the
  same paired interval of the relative change: lower / higher when it excludes 0, "no
  difference shown" when it does not (:func:`comparison`);
* an **ordering** ("a beats every other") holds when each comparison shows a lower,
  does not hold when any shows the opposite, and is "not shown" otherwise
  (:func:`ordering`);
* an interval that is undefined (too few finite runs or pairs) gives "not testable",
  never "does not hold"; a claim whose setting is not run here is "not tested" with the
  reason.

The signed-rank p-values stay in the tables as information; where Holm's adjustment over
a table cannot reach α whatever the effect (the exact test's smallest p, 2/2ⁿ over the
n non-zero differences, times the family size, is ≥ α), :func:`holm_floor_note` says so.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

ALPHA = 0.05

#: the rule as the report states it at its top
RULE = ("**Verdict rule (one for the whole report).**  Every verdict reads a nominal 95 % "
        "interval over distinct runs (t interval below 5 runs, bootstrap-t from 5; its "
        "measured coverage is printed with each table): an absolute figure of the paper "
        "*holds* when it lies inside our interval of the mean; a relative figure or ratio "
        "*holds* when it lies inside our paired interval of the relative change (or ratio), "
        "*holds only in direction* when that interval excludes no change on the paper's side "
        "but not the paper's magnitude, and *does not hold* otherwise; a comparison without "
        "a paper figure reads *lower* / *higher* when the paired interval excludes zero and "
        "*no difference shown* when it does not; an undefined interval is *not testable*, a "
        "setting not run here *not tested* (with the reason).  Signed-rank p-values (Holm "
        "over each table) are shown for information and never change a verdict.")


def _finite(*xs) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


def not_tested(reason: str) -> str:
    """A claim whose setting is not run here."""
    return f"not tested ({reason})"


def not_testable(what: str = "runs") -> str:
    """An undefined interval (fewer than 2 finite values)."""
    return f"not testable (no interval: too few finite {what})"


def absolute(paper: float, d: Mapping) -> str:
    """Verdict on an absolute figure ``paper`` from ``d`` = stats.describe(ours)."""
    if d.get("n", 0) == 0:
        return not_tested("no runs")
    lo, hi, m = d.get("ci_low"), d.get("ci_high"), d.get("mean")
    if not _finite(lo, hi, m):
        return not_testable("runs")
    if lo <= paper <= hi:
        return "holds"
    if paper == 0:
        return "does not hold"
    return f"does not hold (ours {m / paper:.2g}× the paper's)"


def relative(paper_pct: float, rc: Mapping) -> str:
    """Verdict on "x % change" from ``rc`` = stats.relative_change (fractions)."""
    est = rc.get("estimate", math.nan)
    if not _finite(est):
        return not_tested("no paired runs")
    lo, hi = 100 * rc.get("ci_low", math.nan), 100 * rc.get("ci_high", math.nan)
    if not _finite(lo, hi):
        return not_testable("pairs")
    return _interval_vs_paper(paper_pct, lo, hi, none=0.0)


def ratio(paper_ratio: float, est: float, lo: float, hi: float) -> str:
    """Verdict on "k times" from our ratio ``est`` [lo, hi] (no change = 1)."""
    if not _finite(est):
        return not_tested("no paired runs")
    if not _finite(lo, hi):
        return not_testable("pairs")
    return _interval_vs_paper(paper_ratio, lo, hi, none=1.0)


def _interval_vs_paper(paper: float, lo: float, hi: float, none: float) -> str:
    if lo <= paper <= hi:
        return "holds"
    if (paper < none and hi < none) or (paper > none and lo > none):
        return "holds only in direction (magnitude differs)"
    if lo <= none <= hi:
        return "does not hold (no difference shown)"
    return "does not hold (the opposite direction)"


def direction(rc: Mapping) -> str | None:
    """"lower" / "higher" when the paired interval of the relative change excludes 0,
    "none" when it does not, None when it is undefined."""
    lo, hi = rc.get("ci_low", math.nan), rc.get("ci_high", math.nan)
    if not _finite(lo, hi):
        return None
    return "higher" if lo > 0 else "lower" if hi < 0 else "none"


def comparison(a: str, b: str, rc: Mapping, lower: str = "lower",
               higher: str = "higher") -> str:
    """"a lower than b" / "a higher than b" / "no difference shown" / "not testable",
    from the same paired interval of the relative change (a against b) printed beside
    it.  ``lower``/``higher`` name the directions (e.g. "faster"/"slower")."""
    if not _finite(rc.get("estimate", math.nan)):
        return not_tested("no paired runs")
    d = direction(rc)
    if d is None:
        return not_testable("pairs")
    if d == "none":
        return "no difference shown"
    return f"{a} {lower if d == 'lower' else higher} than {b}"


def ordering(best: str, rcs: Mapping[str, Mapping], better: str = "lower") -> str:
    """"best beats every other": ``rcs`` maps each other level to the relative change
    of ``best`` against it.  ``better``: which direction is better ("lower" for errors)."""
    worse = "higher" if better == "lower" else "lower"
    dirs = {k: direction(v) for k, v in rcs.items()}
    if not dirs:
        return not_tested("nothing to compare with")
    if any(d is None for d in dirs.values()):
        return not_testable("pairs")
    against = [k for k, d in dirs.items() if d == worse]
    if against:
        return f"does not hold ({', '.join(against)} better)"
    tied = [k for k, d in dirs.items() if d == "none"]
    if tied:
        return f"not shown (no difference shown against {', '.join(tied)})"
    return "holds"


def holm_floor(n_nonzero: int, n_tests: int) -> float:
    """The smallest Holm-adjusted p a family of ``n_tests`` exact two-sided signed-rank
    tests can give when the smallest test has ``n_nonzero`` non-zero differences:
    min(1, n_tests · 2/2ⁿ)."""
    if n_nonzero <= 0:
        return 1.0
    return min(1.0, n_tests * 2.0 / 2.0 ** n_nonzero)


def holm_floor_note(n_nonzero: Sequence[int], alpha: float = ALPHA) -> str:
    """One sentence on whether the table's Holm-adjusted signed-rank test can reach
    ``alpha`` at all (``n_nonzero``: non-zero paired differences per test)."""
    ns = [int(n) for n in n_nonzero]
    if not ns:
        return ""
    floor = holm_floor(min(ns), len(ns))
    if floor >= alpha:
        return (f"The signed-rank tests cannot reach significance here: with {min(ns)} "
                f"non-zero differences in the smallest test and {len(ns)} tests, the "
                f"smallest attainable Holm-adjusted p is {floor:.2g} ≥ {alpha:g}.")
    return (f"The signed-rank tests can reach significance: the smallest attainable "
            f"Holm-adjusted p is {floor:.2g} ({min(ns)} non-zero differences, "
            f"{len(ns)} tests).")


def claim(id: str, claim: str, setting: str, paper: str, ours: str, verdict: str,
          design: str = "paper") -> dict:
    """One row of the claims registry (experiments/claims.py)."""
    return {"id": id, "claim": claim, "setting": setting, "paper": paper, "ours": ours,
            "verdict": verdict, "design": design}


__all__ = ["ALPHA", "RULE", "absolute", "claim", "comparison", "direction", "holm_floor",
           "holm_floor_note", "not_testable", "not_tested", "ordering", "ratio", "relative"]
