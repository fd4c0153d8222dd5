"""experiments/verdicts.py: each verdict follows from the interval beside it by the
report's one rule (issue 29, "One verdict rule per report"), on synthetic figures.

No JAX, no sweeps: every figure here is written down, so each expected verdict can be
read off the rule in verdicts.py's module docstring."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gimbal_jax.experiments import stats
from gimbal_jax.experiments import verdicts as V

NAN = float("nan")


def _d(lo, hi, n=8, mean=None):
    """A describe()-like summary with interval [lo, hi]."""
    return {"n": n, "mean": (lo + hi) / 2 if mean is None else mean, "ci_low": lo,
            "ci_high": hi}


def _rc(lo, hi, est=None, n_pairs=8, **flags):
    """A relative_change()-like dict (fractions) with interval [lo, hi]."""
    if est is None:
        est = (lo + hi) / 2 if math.isfinite(lo) and math.isfinite(hi) else 0.1
    return {"estimate": est, "ci_low": lo, "ci_high": hi, "n_pairs": n_pairs, **flags}


# --------------------------------------------------------------------------- absolute

@pytest.mark.parametrize("paper, verdict", [
    (0.10, "holds"),                 # inside
    (0.09, "holds"),                 # on the low edge: the interval is closed
    (0.11, "holds"),                 # on the high edge
    (0.05, "does not hold (ours 2× the paper's)"),      # below the interval
    (0.20, "does not hold (ours 0.5× the paper's)"),    # above it
    (0.0, "does not hold"),          # a ratio to 0 is not printed
])
def test_absolute_inside_edges_and_either_side(paper, verdict):
    assert V.absolute(paper, _d(0.09, 0.11, mean=0.10)) == verdict


def test_absolute_undefined_and_untested():
    assert V.absolute(0.1, {"n": 0}) == V.not_tested("no runs")
    assert V.absolute(0.1, _d(NAN, NAN, n=1, mean=0.1)).startswith("not testable")
    assert "does not hold" not in V.absolute(0.1, _d(NAN, NAN, n=1, mean=0.1))


# --------------------------------------------------------------------------- relative

@pytest.mark.parametrize("paper_pct, lo, hi, verdict", [
    (-40, -0.50, -0.30, "holds"),
    (-50, -0.50, -0.30, "holds"),                       # the edge
    (-40, -0.30, -0.10, "holds only in direction (magnitude differs)"),   # smaller drop
    (-40, -0.80, -0.60, "holds only in direction (magnitude differs)"),   # larger drop
    (+40, +0.10, +0.30, "holds only in direction (magnitude differs)"),
    (-40, -0.20, +0.10, "does not hold (no difference shown)"),
    (-40, 0.00, +0.10, "does not hold (no difference shown)"),   # a bound on 0
    (-40, +0.10, +0.30, "does not hold (the opposite direction)"),
    (+40, -0.30, -0.10, "does not hold (the opposite direction)"),
    (0, -0.10, +0.10, "holds"),                          # "no change" claimed and shown
    (0, +0.10, +0.30, "does not hold (ours shows a change)"),
])
def test_relative_reads_the_paired_interval(paper_pct, lo, hi, verdict):
    assert V.relative(paper_pct, _rc(lo, hi)) == verdict


def test_relative_undefined_and_untested():
    assert V.relative(-40, _rc(NAN, NAN, est=NAN, n_pairs=0)) == V.not_tested("no paired runs")
    one = V.relative(-40, _rc(NAN, NAN, est=-0.4, n_pairs=1))
    assert one.startswith("not testable") and "does not hold" not in one
    zero_mean = V.relative(-40, _rc(NAN, NAN, est=NAN, n_pairs=8))   # baseline mean 0
    assert zero_mean.startswith("not testable") and "mean 0" in zero_mean


def test_relative_from_stats_relative_change_end_to_end():
    """A planted 40 % drop on paired runs: the paper's -40 % holds, -10 % only in
    direction, +40 % does not; a clone shows no difference."""
    rng = np.random.default_rng(3)
    x = rng.lognormal(0.0, 0.3, 12)
    y = 0.6 * x * (1 + rng.normal(0, 0.02, 12))
    rc = stats.relative_change(x, y)
    assert V.relative(-40, rc) == "holds"
    assert V.relative(-10, rc) == "holds only in direction (magnitude differs)"
    assert V.relative(+40, rc) == "does not hold (the opposite direction)"
    clone = stats.relative_change(x, x * (1 + rng.normal(0, 0.02, 12)))
    assert V.relative(-40, clone) == "does not hold (no difference shown)"


# --------------------------------------------------------------------------- ratio

@pytest.mark.parametrize("paper, lo, hi, verdict", [
    (3.0, 2.5, 3.5, "holds"),
    (3.0, 1.5, 2.0, "holds only in direction (magnitude differs)"),
    (3.0, 0.8, 1.2, "does not hold (no difference shown)"),
    (3.0, 0.3, 0.6, "does not hold (the opposite direction)"),
    (0.5, 0.3, 0.6, "holds"),
    (0.5, 0.7, 0.9, "holds only in direction (magnitude differs)"),
])
def test_ratio_reads_the_interval_of_the_ratio(paper, lo, hi, verdict):
    assert V.ratio(paper, (lo + hi) / 2, lo, hi) == verdict


def test_ratio_undefined_and_untested():
    assert V.ratio(3.0, NAN, NAN, NAN) == V.not_tested("no paired runs")
    assert V.ratio(3.0, 2.0, NAN, NAN).startswith("not testable")


# --------------------------------------------------------------------------- comparison

@pytest.mark.parametrize("lo, hi, verdict", [
    (-0.5, -0.1, "pso lower than hybrid"),
    (+0.1, +0.5, "pso higher than hybrid"),
    (-0.5, +0.1, "no difference shown"),
    (-0.5, 0.0, "no difference shown"),      # a bound on 0 does not exclude it
    (0.0, +0.3, "no difference shown"),
])
def test_comparison_from_the_sign_of_the_interval(lo, hi, verdict):
    assert V.comparison("pso", "hybrid", _rc(lo, hi)) == verdict


def test_comparison_is_grammatical_and_names_directions():
    text = V.comparison("pso", "hybrid", _rc(-0.2, 0.3))
    assert text == "no difference shown" and "than" not in text
    assert V.comparison("de", "ga", _rc(-0.7, -0.6), lower="faster",
                        higher="slower") == "de faster than ga"


def test_comparison_direction_is_the_intervals_not_the_estimate():
    """Issue 29: "pso lower than hybrid" beside +19.5 % [−6.7, +97.2] — the word must
    come from the interval printed beside it, whatever else points the other way."""
    assert V.comparison("pso", "hybrid", _rc(-0.067, 0.972, est=0.195)) == \
        "no difference shown"
    assert V.comparison("pso", "hybrid", _rc(0.05, 0.972, est=0.195)) == \
        "pso higher than hybrid"


def test_an_unbounded_side_is_an_interval_not_an_undefined_one():
    """A bootstrap-t interval can have an infinite side (tied resamples); it still
    includes or excludes 0, where a NaN one is "not testable"."""
    inf = float("inf")
    assert V.comparison("a", "b", _rc(0.1, inf, est=0.3)) == "a higher than b"
    assert V.comparison("a", "b", _rc(-0.1, inf, est=0.3)) == "no difference shown"
    assert V.relative(+20, _rc(0.1, inf, est=0.3)) == "holds"
    assert V.absolute(5.0, _d(1.0, inf, mean=2.0)) == "holds"


def test_comparison_undefined_and_untested():
    assert V.comparison("a", "b", _rc(NAN, NAN, est=NAN, n_pairs=0)) == \
        V.not_tested("no paired runs")
    assert V.comparison("a", "b", _rc(NAN, NAN, est=0.2, n_pairs=1)).startswith(
        "not testable")
    assert V.direction(_rc(NAN, NAN)) is None


def test_unresolved_bound_counts_as_no_change():
    """A bound flagged within Monte-Carlo error of 0 (stats.relative_change_resolved)
    reads as 0: the interval no longer excludes no change."""
    assert V.comparison("a", "b", _rc(-0.3, -1e-7)) == "a lower than b"
    assert V.comparison("a", "b", _rc(-0.3, -1e-7, ci_high_unresolved=True)) == \
        "no difference shown"
    assert V.comparison("a", "b", _rc(1e-7, 0.3, ci_low_unresolved=True)) == \
        "no difference shown"
    # a flag on the far bound changes nothing
    assert V.comparison("a", "b", _rc(-0.3, -0.1, ci_low_unresolved=True)) == "a lower than b"
    assert V.relative(-20, _rc(-0.3, -1e-7, ci_high_unresolved=True)) == "holds"
    assert V.relative(-50, _rc(-0.3, -1e-7, ci_high_unresolved=True)) == \
        "does not hold (no difference shown)"


# --------------------------------------------------------------------------- ordering

def test_ordering_better_tied_worse():
    better = _rc(-0.5, -0.2)
    tied = _rc(-0.2, 0.2)
    worse = _rc(0.2, 0.5)
    assert V.ordering("fabrik", {"de": better, "pso": better}) == "holds"
    assert V.ordering("fabrik", {"de": better, "pso": tied}) == \
        "not shown (no difference shown against pso)"
    assert V.ordering("fabrik", {"de": better, "pso": worse, "ga": tied}) == \
        "does not hold (pso better)"
    # higher is better (e.g. success rates): the roles swap
    assert V.ordering("fabrik", {"de": worse}, better="higher") == "holds"
    assert V.ordering("fabrik", {"de": better}, better="higher") == "does not hold (de better)"


def test_ordering_undefined_and_untested():
    assert V.ordering("fabrik", {}) == V.not_tested("nothing to compare with")
    nan = _rc(NAN, NAN)
    assert V.ordering("fabrik", {"de": _rc(-0.5, -0.2), "pso": nan}).startswith("not testable")
    # one level shown better settles it, whatever the undefined one would say
    assert V.ordering("fabrik", {"de": _rc(0.2, 0.5), "pso": nan}) == "does not hold (de better)"


# --------------------------------------------------------------------------- Holm floor

@pytest.mark.parametrize("n, m, floor", [
    (11, 32, 32 * 2 / 2 ** 11),      # the stabilised comparison: 0.03125
    (8, 32, 0.25),                   # the stabilised table at 8 seeds
    (3, 1, 0.25),
    (4, 1, 0.125),
    (3, 20, 1.0),                    # capped at 1
    (0, 5, 1.0),                     # no non-zero difference: p = 1
    (20, 1, 2 / 2 ** 20),
])
def test_holm_floor_arithmetic(n, m, floor):
    assert V.holm_floor(n, m) == pytest.approx(floor, rel=1e-12)


def test_holm_floor_matches_holm_on_the_extreme_outcome():
    """The floor is what holm() gives when every test reaches the exact test's smallest
    p (all differences of one sign): stats.holm of m copies of 2/2^n."""
    for n, m in ((5, 3), (8, 32), (11, 32), (6, 2)):
        p_min = stats.wilcoxon_signed_rank(np.arange(1.0, n + 1) + 10, np.zeros(n))["p"]
        assert p_min == pytest.approx(2 / 2 ** n)
        assert stats.holm([p_min] * m).min() == pytest.approx(V.holm_floor(n, m))


def test_holm_floor_note_counts_non_zero_differences_and_the_family():
    cannot = V.holm_floor_note([8] * 32)
    assert cannot.startswith("The signed-rank tests cannot reach significance")
    assert "32 × 2/2^8 = 0.25 ≥ 0.05" in cannot
    can = V.holm_floor_note([11] * 32)
    assert can.startswith("The signed-rank tests can reach significance")
    assert "0.031 < 0.05" in can
    # the family's floor is set by its best-supplied test: one test with 11 non-zero
    # differences can reach significance even beside tests with 3
    mixed = V.holm_floor_note([3, 3, 11])
    assert mixed.startswith("The signed-rank tests can reach") and "at most 11" in mixed
    assert "with 3, 0.75" in mixed
    assert V.holm_floor_note([]) == ""
    assert V.holm_floor_note([6, 6], alpha=0.1).startswith("The signed-rank tests can")
    assert V.holm_floor_note([6, 6]).startswith("The signed-rank tests cannot")   # 2·2/64


# --------------------------------------------------------------------------- words

def test_not_tested_and_not_testable_words():
    assert V.not_tested("three-axis setting not run") == "not tested (three-axis setting not run)"
    assert V.not_testable() == "not testable (no interval: too few finite runs)"
    assert V.not_testable("pairs") == "not testable (no interval: too few finite pairs)"
    assert V.not_testable(reason="mean of b is 0") == "not testable (mean of b is 0)"


def test_claim_row_and_rule_text():
    row = V.claim("c1", "FABRIK surpasses all", "S2 circular", "—", "0.1 [0.09, 0.11]",
                  "holds", design="stabilised")
    assert row == {"id": "c1", "claim": "FABRIK surpasses all", "setting": "S2 circular",
                   "paper": "—", "ours": "0.1 [0.09, 0.11]", "verdict": "holds",
                   "design": "stabilised"}
    assert V.claim("c", "q", "s", "p", "o", "v")["design"] == "paper"
    for word in ("holds", "holds only in direction", "does not hold", "no difference shown",
                 "not testable", "not tested", "never change a verdict", "Monte-Carlo"):
        assert word in V.RULE
