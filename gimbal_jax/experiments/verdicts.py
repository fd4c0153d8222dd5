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
  reason;
* a bootstrap bound that lies within Monte-Carlo error of "no change" even after the
  resamples were raised (``stats.relative_change_resolved`` flags it with
  ``ci_low_unresolved`` / ``ci_high_unresolved``) counts as "no change": a verdict never
  rests on the resampling noise of the bootstrap, so it does not flip with its seed.

The signed-rank p-values stay in the tables as information; where Holm's adjustment over
a table cannot reach α whatever the effect (the exact test's smallest p, 2/2ⁿ over the
n non-zero differences of the table's best-supplied test, times the family size, is
≥ α), :func:`holm_floor_note` says so.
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
        "setting not run here *not tested* (with the reason).  A bootstrap bound that stays "
        "within Monte-Carlo error of no change (3 standard errors, averaged over 11 "
        "bootstrap runs of up to 20,000 resamples each) counts as no change, so no verdict "
        "depends on the bootstrap's seed.  "
        "Signed-rank p-values (Holm over each table) are shown for information and never "
        "change a verdict.")


def _finite(*xs) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


def _defined(*xs) -> bool:
    """Interval bounds that exist: numbers, not NaN (±inf is an unbounded side, which
    a bootstrap-t interval can have)."""
    return all(isinstance(x, (int, float)) and not math.isnan(x) for x in xs)


def not_tested(reason: str) -> str:
    """A claim whose setting is not run here."""
    return f"not tested ({reason})"


def not_testable(what: str = "runs", reason: str | None = None) -> str:
    """An undefined interval (fewer than 2 finite values), or ``reason`` when it is
    undefined for another cause (e.g. a relative change against a mean of 0)."""
    if reason:
        return f"not testable ({reason})"
    return f"not testable (no interval: too few finite {what})"


def _no_pairs(rc: Mapping) -> bool:
    """No paired runs at all (``n_pairs`` 0, or no estimate where ``n_pairs`` is absent)."""
    if "n_pairs" in rc:
        return not rc["n_pairs"]
    return not _finite(rc.get("estimate", math.nan))


def _bounds(rc: Mapping, none: float = 0.0) -> tuple[float, float]:
    """(low, high) of ``rc``'s interval, a bound flagged ``ci_*_unresolved`` (within
    Monte-Carlo error of no change, stats.relative_change_resolved) read as ``none``."""
    lo, hi = rc.get("ci_low", math.nan), rc.get("ci_high", math.nan)
    if _defined(lo) and rc.get("ci_low_unresolved"):
        lo = min(lo, none)
    if _defined(hi) and rc.get("ci_high_unresolved"):
        hi = max(hi, none)
    return lo, hi


def absolute(paper: float, d: Mapping) -> str:
    """Verdict on an absolute figure ``paper`` from ``d`` = stats.describe(ours)."""
    if d.get("n", 0) == 0:
        return not_tested("no runs")
    lo, hi, m = d.get("ci_low"), d.get("ci_high"), d.get("mean")
    if not (_defined(lo, hi) and _finite(m)):
        return not_testable("runs")
    if lo <= paper <= hi:
        return "holds"
    if paper == 0:
        return "does not hold"
    k = m / paper   # two digits, three where two would round to 1× (25.8 against 25)
    return f"does not hold (ours {k:.2g}× the paper's)" if abs(k - 1) > 0.05 else \
        f"does not hold (ours {k:.3g}× the paper's)"


def relative(paper_pct: float, rc: Mapping) -> str:
    """Verdict on "x % change" from ``rc`` = stats.relative_change (fractions) or
    stats.relative_change_resolved (whose unresolved bounds count as no change)."""
    if _no_pairs(rc):
        return not_tested("no paired runs")
    if not _finite(rc.get("estimate", math.nan)):
        return not_testable(reason="relative change undefined: baseline mean 0")
    lo, hi = _bounds(rc)
    lo, hi = 100 * lo, 100 * hi
    if not _defined(lo, hi):
        return not_testable("pairs")
    return _interval_vs_paper(paper_pct, lo, hi, none=0.0)


def ratio(paper_ratio: float, est: float, lo: float, hi: float) -> str:
    """Verdict on "k times" from our ratio ``est`` [lo, hi] (no change = 1)."""
    if not _finite(est):
        return not_tested("no paired runs")
    if not _defined(lo, hi):
        return not_testable("pairs")
    return _interval_vs_paper(paper_ratio, lo, hi, none=1.0)


def _interval_vs_paper(paper: float, lo: float, hi: float, none: float) -> str:
    if lo <= paper <= hi:
        return "holds"
    if (paper < none and hi < none) or (paper > none and lo > none):
        return "holds only in direction (magnitude differs)"
    if lo <= none <= hi:
        return "does not hold (no difference shown)"
    if paper == none:      # the paper claims no change; ours excludes it
        return "does not hold (ours shows a change)"
    return "does not hold (the opposite direction)"


def direction(rc: Mapping) -> str | None:
    """"lower" / "higher" when the paired interval of the relative change excludes 0,
    "none" when it does not (a bound on 0 included, and a bound flagged unresolved
    counted as 0), None when it is undefined."""
    lo, hi = _bounds(rc)
    if not _defined(lo, hi):
        return None
    return "higher" if lo > 0 else "lower" if hi < 0 else "none"


def comparison(a: str, b: str, rc: Mapping, lower: str = "lower",
               higher: str = "higher") -> str:
    """"a lower than b" / "a higher than b" / "no difference shown" / "not testable",
    from the same paired interval of the relative change (a against b) printed beside
    it.  ``lower``/``higher`` name the directions (e.g. "faster"/"slower")."""
    if _no_pairs(rc):
        return not_tested("no paired runs")
    if not _finite(rc.get("estimate", math.nan)):
        return not_testable(reason="relative change undefined: baseline mean 0")
    d = direction(rc)
    if d is None:
        return not_testable("pairs")
    if d == "none":
        return "no difference shown"
    return f"{a} {lower if d == 'lower' else higher} than {b}"


def ordering(best: str, rcs: Mapping[str, Mapping], better: str = "lower") -> str:
    """"best beats every other": ``rcs`` maps each other level to the relative change
    of ``best`` against it.  ``better``: which direction is better ("lower" for errors).
    One level shown better than ``best`` settles "does not hold" even where another
    comparison is not testable; otherwise an undefined one gives "not testable"."""
    worse = "higher" if better == "lower" else "lower"
    dirs = {k: direction(v) for k, v in rcs.items()}
    if not dirs:
        return not_tested("nothing to compare with")
    against = [k for k, d in dirs.items() if d == worse]
    if against:
        return f"does not hold ({', '.join(against)} better)"
    if any(d is None for d in dirs.values()):
        return not_testable("pairs")
    tied = [k for k, d in dirs.items() if d == "none"]
    if tied:
        return f"not shown (no difference shown against {', '.join(tied)})"
    return "holds"


def holm_floor(n_nonzero: int, n_tests: int) -> float:
    """min(1, n_tests · 2/2ⁿ), n = ``n_nonzero``: the smallest Holm-adjusted p of a family
    of ``n_tests`` exact two-sided signed-rank tests each with at most ``n_nonzero``
    non-zero paired differences.  The exact test's smallest p is 2/2ⁿ (every difference
    of one sign; zero differences are dropped, so they do not count), and Holm
    multiplies the smallest p of the family by ``n_tests``; every adjusted p is at least
    that product (Holm 1979)."""
    if n_nonzero <= 0:
        return 1.0
    return min(1.0, n_tests * 2.0 / 2.0 ** n_nonzero)


def holm_floor_note(n_nonzero: Sequence[int], alpha: float = ALPHA) -> str:
    """One sentence on whether the table's Holm-adjusted signed-rank tests can reach
    ``alpha`` at all.  ``n_nonzero``: the non-zero paired differences of each test of
    the Holm family (those with a p-value).  The family's floor is set by its test with
    the most non-zero differences (:func:`holm_floor`); where the tests differ, the
    floor of the one with the fewest is added."""
    ns = [int(n) for n in n_nonzero]
    if not ns:
        return ""
    m, lo, hi = len(ns), min(ns), max(ns)
    floor = holm_floor(hi, m)
    counts = (f"{hi} non-zero differences per test" if lo == hi else
              f"at most {hi} non-zero differences per test")
    if floor >= alpha:
        return (f"The signed-rank tests cannot reach significance here: with {counts} "
                f"and {m} tests, the smallest attainable Holm-adjusted p is "
                f"{m} × 2/2^{hi} = {floor:.2g} ≥ {alpha:g}.")
    text = (f"The signed-rank tests can reach significance: with {counts} and {m} "
            f"tests, the smallest attainable Holm-adjusted p is {m} × 2/2^{hi} = "
            f"{floor:.2g} < {alpha:g}")
    if lo < hi and holm_floor(lo, m) >= alpha:
        text += (f" (a test with fewer non-zero differences has a higher floor: with "
                 f"{lo}, {holm_floor(lo, m):.2g} where its p is the family's smallest)")
    return text + "."


def claim(id: str, claim: str, setting: str, paper: str, ours: str, verdict: str,
          design: str = "paper") -> dict:
    """One row of the claims registry (experiments/claims.py)."""
    return {"id": id, "claim": claim, "setting": setting, "paper": paper, "ours": ours,
            "verdict": verdict, "design": design}


__all__ = ["ALPHA", "RULE", "absolute", "claim", "comparison", "consistent", "direction", "holm_floor",
           "holm_floor_note", "lower_bound", "not_testable", "not_tested", "ordering", "ratio", "relative"]


def lower_bound(paper: float, ours_lo: float, ours_hi: float, what: str) -> str:
    """Verdict on a figure of which ours measures only a lower bound (e.g. an SD over
    runs of per-run means, against the paper's SD over single solves: the law of total
    variance makes the latter at least as large).  It can fail, never hold: "does not
    hold" when even our interval's low end exceeds the paper's figure; "not testable"
    otherwise, naming ``what`` the bound misses."""
    if not _finite(ours_lo, ours_hi):
        return not_testable("runs")
    if ours_lo > paper:
        return "does not hold (our lower bound already exceeds it)"
    return f"not testable (ours is a lower bound only: {what})"


def consistent(pairs: Mapping[str, tuple[Mapping, Mapping]]) -> str:
    """"relative performances remain consistent" between two settings: ``pairs`` maps a
    comparison's label to its paired relative changes (rc_first, rc_second).  Holds when
    every comparison reads the same (:func:`direction`: lower, higher or no difference
    shown) in both; does not hold when any reading changes, naming them — a tie that
    becomes a difference is a change too; not testable when a reading is undefined."""
    if not pairs:
        return not_tested("nothing to compare")
    changed = []
    for label, (a, b) in pairs.items():
        da, db = direction(a), direction(b)
        if da is None or db is None:
            return not_testable("pairs")
        if da != db:
            word = {"lower": "lower", "higher": "higher", "none": "no difference"}
            changed.append(f"{label}: {word[da]} → {word[db]}")
    if not changed:
        return "holds"
    return f"does not hold ({len(changed)} of {len(pairs)} comparisons change: " \
           + "; ".join(changed) + ")"
