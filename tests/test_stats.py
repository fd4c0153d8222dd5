"""Tests of ``gimbal_jax.experiments.stats``: known cases, properties, scipy cross-checks.

Everything runs at fixed seeds, so the statistical checks (coverage, detection)
are deterministic: their tolerances are wide enough that a correct
implementation passes for any seed, and a wrong one (a percentile of the wrong
tail, a missing tie correction, an unpaired bootstrap) fails.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gimbal_jax.experiments import stats

try:
    import scipy.stats as sps
except ImportError:  # scipy is only in the test/bench extras
    sps = None

needs_scipy = pytest.mark.skipif(sps is None, reason="scipy not installed")


# --------------------------------------------------------------------------- describe

@pytest.mark.parametrize("dist", ["normal", "exponential"])
def test_bootstrap_ci_covers_true_mean_at_nominal_rate(dist):
    rng = np.random.default_rng(2024)
    reps, n, true_mean = 400, 25, 1.0
    hits = 0
    for i in range(reps):
        x = (rng.normal(true_mean, 0.5, n) if dist == "normal"
             else rng.exponential(true_mean, n))
        d = stats.describe(x, n_boot=1000, seed=i)
        hits += d["ci_low"] <= true_mean <= d["ci_high"]
    assert 0.90 <= hits / reps <= 0.98, hits / reps


def test_describe_matches_numpy_and_drops_non_finite():
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 1.0, 50)
    xm = np.concatenate([x, [np.nan, np.inf, -np.inf]])
    d = stats.describe(xm, n_boot=500, seed=1)
    assert d["n"] == 50 and d["n_missing"] == 3
    assert d["mean"] == pytest.approx(x.mean())
    assert d["sd"] == pytest.approx(x.std(ddof=1))
    assert d["median"] == pytest.approx(np.median(x))
    assert d["p95"] == pytest.approx(np.percentile(x, 95))
    assert (d["min"], d["max"]) == (x.min(), x.max())
    assert d["ci_low"] < d["mean"] < d["ci_high"]
    # the interval is about mean ± 1.96 SE for a symmetric sample
    se = x.std(ddof=1) / math.sqrt(50)
    assert d["ci_high"] - d["ci_low"] == pytest.approx(2 * 1.96 * se, rel=0.2)
    assert d["ci_level"] == 0.95 and "bootstrap-t" in d["ci_method"]


def test_describe_is_deterministic_given_seed():
    x = np.random.default_rng(5).exponential(size=30)
    a = stats.describe(x, seed=7)
    b = stats.describe(x, seed=7)
    c = stats.describe(x, seed=8)
    assert a == b
    assert (a["ci_low"], a["ci_high"]) != (c["ci_low"], c["ci_high"])


def test_describe_ci_level_orders_intervals():
    x = np.random.default_rng(6).normal(size=40)
    d90 = stats.describe(x, ci=0.90)
    d99 = stats.describe(x, ci=0.99)
    assert d99["ci_low"] < d90["ci_low"] < d90["ci_high"] < d99["ci_high"]


def test_describe_degenerate_inputs():
    empty = stats.describe([])
    assert empty["n"] == 0 and all(math.isnan(empty[k]) for k in
                                   ("mean", "sd", "median", "p95", "min", "max",
                                    "ci_low", "ci_high"))
    nans = stats.describe([np.nan, np.nan])
    assert nans["n"] == 0 and nans["n_missing"] == 2 and math.isnan(nans["mean"])
    one = stats.describe([2.5])
    assert one["mean"] == 2.5 and one["median"] == 2.5 and one["p95"] == 2.5
    assert math.isnan(one["sd"]) and math.isnan(one["ci_low"])
    scalar = stats.describe(4.0)
    assert scalar["n"] == 1 and scalar["mean"] == 4.0
    two = stats.describe([1.0, 3.0])
    assert two["sd"] == pytest.approx(math.sqrt(2.0))
    # n = 2, positive: the t interval of log(mean), 2 exp(± t_1 se/2), se = 1
    stretch = math.exp(12.706204736174698 / 2.0)
    assert two["ci_low"] == pytest.approx(2.0 / stretch)
    assert two["ci_high"] == pytest.approx(2.0 * stretch)
    ties = stats.describe([0.7] * 12)
    assert ties["sd"] == pytest.approx(0.0, abs=1e-12)
    assert ties["ci_low"] == pytest.approx(0.7) and ties["ci_high"] == pytest.approx(0.7)


# --------------------------------------------------------------------------- intervals

REPORT_N = (3, 8, 9, 12, 36)   # cells of the reports: 3 seeds, 8 seeds, 3 x 3, 4 x 3, 12 x 3


@pytest.mark.parametrize("kind", ["mean", "ratio"])
@pytest.mark.parametrize("dist", ["normal", "lognormal"])
def test_interval_coverage_at_the_reports_n(kind, dist):
    """A nominal 95 % interval covers >= 93 % of normal samples at every n the reports
    use; for lognormal samples (skewness 6.2) it covers what MEASURED_COVERAGE (and
    so the reports' labels) says, within Monte-Carlo error.  2,000 experiments per
    n (Monte-Carlo SD about 0.6 %), 400 resamples (the reports use 2,000; the table
    was measured with 2,000), a seed of its own (not the table's)."""
    col = 0 if dist == "normal" else 1
    for n in REPORT_N:
        cov = stats.simulate_coverage(kind, dist, n, reps=2000, n_boot=400, seed=1000 + n)
        documented = stats.MEASURED_COVERAGE[kind][n][col]
        assert cov >= min(0.93, documented - 0.02), (kind, dist, n, cov, documented)
        assert abs(cov - documented) <= 0.025, (kind, dist, n, cov, documented)
        if dist == "normal":
            assert cov >= 0.93, (kind, n, cov)


def test_measured_coverage_table_and_labels():
    for kind in ("mean", "ratio"):
        table = stats.MEASURED_COVERAGE[kind]
        assert set(REPORT_N) <= set(table)
        assert all(v[0] >= 0.93 for v in table.values())       # normal: every n
    d = stats.describe([1.0, 2.0, 4.0])
    normal, lognormal = stats.MEASURED_COVERAGE["mean"][3]
    assert (d["ci_coverage_normal"], d["ci_coverage_lognormal"]) == (normal, lognormal)
    assert d["ci_label"] == (f"95 % CI (measured coverage {100 * normal:.1f} % normal, "
                             f"{100 * lognormal:.1f} % lognormal)")
    assert d["ci_method"] == "t interval of log(mean)"
    r = stats.relative_change(np.arange(1.0, 9.0), np.arange(1.0, 9.0) * 0.9 + 0.05)
    assert r["ci_coverage_lognormal"] == stats.MEASURED_COVERAGE["ratio"][8][1]
    assert "bootstrap-t" in r["ci_method"] and "log scale" in r["ci_method"]
    # an n between measured ones takes the entry below it; another level: not measured
    assert stats.measured_coverage(40, "mean")[2] == 36
    assert math.isnan(stats.describe(np.arange(1.0, 9.0), ci=0.9)["ci_coverage_normal"])
    assert "not measured" in stats.describe(np.arange(1.0, 9.0), ci=0.9)["ci_label"]
    note = stats.coverage_note(3)
    assert note.startswith("t interval, n = 3: a nominal 95 % interval covers")
    assert "(measured at n = 36)" in stats.coverage_note(40, "ratio")


@needs_scipy
def test_t_quantile_matches_scipy():
    for df in (1, 2, 3, 4, 7, 8, 11, 35, 200, 5001):
        for p in (0.025, 0.5, 0.9, 0.975, 0.995, 0.9995):
            assert stats.t_quantile(p, df) == pytest.approx(sps.t.ppf(p, df),
                                                            rel=1e-10, abs=1e-12)
    with pytest.raises(ValueError, match="t_quantile"):
        stats.t_quantile(1.0, 3)


@needs_scipy
def test_small_n_intervals_are_the_t_intervals():
    # values of both signs: Student's t, mean ± t s/sqrt(n), as scipy gives it
    x = np.array([-0.4, 1.3, 2.9])
    d = stats.describe(x)
    lo, hi = sps.t.interval(0.95, 2, loc=x.mean(), scale=x.std(ddof=1) / math.sqrt(3))
    assert (d["ci_low"], d["ci_high"]) == (pytest.approx(lo), pytest.approx(hi))
    assert d["ci_method"] == "Student t"
    # positive values: the t interval of log(mean), delta-method SE se/mean
    x = np.array([0.8, 1.1, 2.6, 1.4])
    d = stats.describe(x)
    h = sps.t.ppf(0.975, 3) * x.std(ddof=1) / math.sqrt(4) / x.mean()
    assert d["ci_low"] == pytest.approx(x.mean() * math.exp(-h))
    assert d["ci_high"] == pytest.approx(x.mean() * math.exp(h))
    # ratio at n = 3, positive: log(my/mx) ± t se, se of z = y/my - x/mx
    xs, ys = np.array([1.0, 2.0, 1.5]), np.array([0.7, 1.1, 1.0])
    r = stats.relative_change(xs, ys)
    z = ys / ys.mean() - xs / xs.mean()
    h = sps.t.ppf(0.975, 2) * z.std(ddof=1) / math.sqrt(3)
    L = math.log(ys.mean() / xs.mean())
    assert r["ci_low"] == pytest.approx(math.exp(L - h) - 1)
    assert r["ci_high"] == pytest.approx(math.exp(L + h) - 1)
    assert r["ci_method"] == "delta-method t, log scale"


def _textbook_boot_t(theta_se, cols, n_boot, seed, ci=0.95):
    """Bootstrap-t by the book (Efron & Tibshirani 1993, 12.5): resample, recompute,
    studentise, take the (B+1)a-th ordered values; one resample at a time."""
    n = cols[0].size
    idx = np.random.default_rng(seed).integers(0, n, size=(n_boot, n))
    theta, se = theta_se(*cols)
    t = np.sort([(lambda th, s: (th - theta) / s)(*theta_se(*(c[i] for c in cols)))
                 for i in idx])
    k = int(math.floor((1 - ci) / 2 * (n_boot + 1)))
    return theta - t[n_boot - k] * se, theta - t[k - 1] * se


def test_bootstrap_t_matches_the_textbook_computation():
    rng = np.random.default_rng(31)
    x = rng.lognormal(0.0, 1.0, 10)
    lo, hi = _textbook_boot_t(lambda v: (v.mean(), v.std(ddof=1) / math.sqrt(v.size)),
                              (x,), 2000, 5)
    d = stats.describe(x, n_boot=2000, seed=5)
    assert (d["ci_low"], d["ci_high"]) == (pytest.approx(lo, rel=1e-9),
                                           pytest.approx(hi, rel=1e-9))
    y = 0.7 * x * rng.lognormal(0.0, 0.3, 10)

    def log_ratio(a, b):
        z = b / b.mean() - a / a.mean()
        return math.log(b.mean() / a.mean()), z.std(ddof=1) / math.sqrt(a.size)
    lo, hi = _textbook_boot_t(log_ratio, (x, y), 2000, 6)
    r = stats.relative_change(x, y, n_boot=2000, seed=6)
    assert r["ci_low"] == pytest.approx(math.exp(lo) - 1, rel=1e-9)
    assert r["ci_high"] == pytest.approx(math.exp(hi) - 1, rel=1e-9)


def test_tied_values_fall_back_to_the_t_interval():
    # 7 of 8 values equal: a third of the resamples have no spread, so the
    # bootstrap-t is unbounded; the t interval stands in, and says so
    d = stats.describe([5.0] * 7 + [6.0])
    assert "tied" in d["ci_method"] and math.isfinite(d["ci_high"])
    assert d["ci_low"] < d["mean"] < d["ci_high"]
    assert math.isnan(d["ci_coverage_normal"]) and "not measured" in d["ci_label"]
    r = stats.relative_change([2.0] * 7 + [3.0], [1.0] * 7 + [1.0])
    assert "tied" in r["ci_method"] and math.isfinite(r["ci_low"])


def test_describe_rejects_bad_arguments_clearly():
    with pytest.raises(ValueError, match="one-dimensional"):
        stats.describe(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="ci"):
        stats.describe([1.0, 2.0], ci=95)
    with pytest.raises(ValueError, match="n_boot"):
        stats.describe([1.0, 2.0], n_boot=0)


# --------------------------------------------------------------------------- Wilcoxon

@needs_scipy
@pytest.mark.parametrize("n", [1, 2, 5, 9, 16, 25])
def test_wilcoxon_exact_matches_scipy(n):
    rng = np.random.default_rng(n)
    x = rng.normal(size=n)
    y = x + rng.normal(0.4, 1.0, size=n)
    ours = stats.wilcoxon_signed_rank(x, y)
    ref = sps.wilcoxon(x, y, method="exact")
    assert ours["method"] == "exact"
    assert ours["statistic"] == ref.statistic
    assert ours["p"] == pytest.approx(ref.pvalue, rel=1e-12)


@needs_scipy
@pytest.mark.parametrize("zero_method", ["wilcox", "pratt"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wilcoxon_normal_approximation_matches_scipy_with_ties_and_zeros(zero_method, seed):
    rng = np.random.default_rng(100 + seed)
    x = np.round(rng.normal(size=60), 1)          # rounding makes ties and zeros
    y = np.round(x + rng.normal(0.15, 0.4, size=60), 1)
    ours = stats.wilcoxon_signed_rank(x, y, zero_method=zero_method)
    assert ours["ties"] and ours["n_zero"] > 0 and ours["method"] == "normal"
    ref = sps.wilcoxon(x, y, zero_method=zero_method, method="asymptotic",
                       correction=True)
    assert ours["statistic"] == pytest.approx(ref.statistic)
    assert ours["p"] == pytest.approx(ref.pvalue, rel=1e-9)


@needs_scipy
@pytest.mark.parametrize("zero_method", ["wilcox", "pratt"])
@pytest.mark.parametrize("seed", [0, 1])
def test_wilcoxon_small_tied_sample_matches_scipy_permutation(zero_method, seed):
    # scipy's method="auto" enumerates all sign patterns for n <= 13 with ties/zeros
    rng = np.random.default_rng(200 + seed)
    x = np.round(rng.normal(size=9), 1)
    y = np.round(x + rng.normal(0.3, 0.4, size=9), 1)
    ours = stats.wilcoxon_signed_rank(x, y, zero_method=zero_method)
    ref = sps.wilcoxon(x, y, zero_method=zero_method)   # slow: keep n small
    assert ours["method"] == "exact-enumeration"
    assert ours["p"] == pytest.approx(ref.pvalue, rel=1e-9)


@needs_scipy
def test_wilcoxon_forced_approx_without_ties_matches_scipy():
    rng = np.random.default_rng(11)
    x, y = rng.normal(size=40), rng.normal(0.3, 1.0, size=40)
    ours = stats.wilcoxon_signed_rank(x, y, method="approx")
    ref = sps.wilcoxon(x, y, method="asymptotic", correction=True)
    assert ours["method"] == "normal"
    assert ours["p"] == pytest.approx(ref.pvalue, rel=1e-9)
    assert ours["z"] == pytest.approx(ref.zstatistic, rel=1e-9)


def test_wilcoxon_method_selection_and_zero_handling():
    rng = np.random.default_rng(3)
    x = rng.normal(size=30)
    # 30 untied differences: above the exact limit -> normal
    assert stats.wilcoxon_signed_rank(x, x + rng.normal(size=30))["method"] == "normal"
    # ties among |d| at small n -> exact enumeration of the sign patterns
    d = np.array([1.0, 1.0, 2.0, -3.0, 4.0, 5.0])
    assert stats.wilcoxon_signed_rank(d, np.zeros(6))["method"] == "exact-enumeration"
    # ties above the enumeration limit -> normal
    d = np.tile([1.0, -2.0, 3.0], 6)
    assert stats.wilcoxon_signed_rank(d, np.zeros(18))["method"] == "normal"
    assert stats.wilcoxon_signed_rank(d, np.zeros(18), method="exact")["method"] == \
        "exact-enumeration"
    # zeros dropped (Wilcoxon 1945): the rest is untied -> exact on n_effective
    d = np.array([0.0, 0.0, 1.0, 2.0, -3.0, 4.0, 5.0])
    w = stats.wilcoxon_signed_rank(d, np.zeros(7))
    assert (w["method"], w["n_effective"], w["n_zero"]) == ("exact", 5, 2)
    assert (w["w_plus"], w["w_minus"]) == (12.0, 3.0)
    # Pratt ranks the zeros first (midrank 1.5 each), then drops them: 3..7 remain
    p = stats.wilcoxon_signed_rank(d, np.zeros(7), zero_method="pratt")
    assert (p["method"], p["w_plus"], p["w_minus"]) == ("exact-enumeration", 20.0, 5.0)
    with pytest.raises(ValueError, match="exact"):
        stats.wilcoxon_signed_rank(np.tile([1.0, 2.0], 11), np.zeros(22), method="exact")
    with pytest.raises(ValueError, match="zero_method"):
        stats.wilcoxon_signed_rank([1.0], [0.0], zero_method="zsplit")


def test_wilcoxon_exact_known_values_and_effect_size():
    # all 8 differences positive: W- = 0, P(W+ = 36) = 1/256, two-sided 2/256
    d = np.arange(1.0, 9.0)
    w = stats.wilcoxon_signed_rank(d, np.zeros(8))
    assert w["p"] == pytest.approx(2 / 256) and w["p_min"] == pytest.approx(2 / 256)
    assert w["effect_size"] == 1.0 and w["statistic"] == 0.0
    # Kerby 2014: r = (W+ - W-) / (W+ + W-); d = 1, 2, -3, 4 -> (7 - 3) / 10
    w = stats.wilcoxon_signed_rank([1.0, 2.0, -3.0, 4.0], [0.0] * 4)
    assert w["effect_size"] == pytest.approx(0.4)
    # swapping the samples negates the effect and keeps p
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=15), rng.normal(size=15)
    a, b = stats.wilcoxon_signed_rank(x, y), stats.wilcoxon_signed_rank(y, x)
    assert a["p"] == b["p"] and a["effect_size"] == -b["effect_size"]


def test_wilcoxon_false_positive_rate_under_null():
    # identical distributions, paired: rejections at alpha = 0.05 stay near 5 %
    rng = np.random.default_rng(77)
    for n in (8, 20, 40):    # exact, exact, normal
        p = np.array([stats.wilcoxon_signed_rank(rng.normal(size=n), rng.normal(size=n))["p"]
                      for _ in range(400)])
        assert 0.01 <= np.mean(p < 0.05) <= 0.09, (n, np.mean(p < 0.05))


def test_wilcoxon_degenerate_inputs():
    empty = stats.wilcoxon_signed_rank([], [])
    assert empty["n_pairs"] == 0 and math.isnan(empty["p"]) and math.isnan(empty["effect_size"])
    same = stats.wilcoxon_signed_rank([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert same["p"] == 1.0 and same["effect_size"] == 0.0 and same["n_effective"] == 0
    one = stats.wilcoxon_signed_rank([1.0], [0.0])
    assert one["p"] == 1.0 and one["method"] == "exact"
    nan = stats.wilcoxon_signed_rank([1.0, np.nan, 3.0, 5.0], [0.0, 1.0, np.inf, 1.0])
    assert nan["n_pairs"] == 2 and nan["n_missing"] == 2
    all_nan = stats.wilcoxon_signed_rank([np.nan] * 3, [1.0] * 3)
    assert all_nan["n_pairs"] == 0 and math.isnan(all_nan["p"])
    ties = stats.wilcoxon_signed_rank([1.0] * 10, [0.0] * 10)   # all |d| tied
    assert ties["method"] == "exact-enumeration" and ties["p"] == pytest.approx(2 / 1024)
    ties = stats.wilcoxon_signed_rank([1.0] * 30, [0.0] * 30)
    assert ties["method"] == "normal" and 0.0 < ties["p"] < 1e-5
    with pytest.raises(ValueError, match="equal lengths"):
        stats.wilcoxon_signed_rank([1.0, 2.0], [1.0])


# --------------------------------------------------------------------------- Holm

def test_holm_hand_computed_example():
    # sorted: 0.005*4 = 0.02, 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 = 0.04 -> 0.06
    got = stats.holm([0.01, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(got, [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(stats.holm([0.5, 0.6]), [1.0, 1.0])  # capped at 1
    np.testing.assert_allclose(stats.holm([0.02]), [0.02])


def test_holm_is_monotone_bounded_and_skips_nan():
    rng = np.random.default_rng(9)
    p = rng.uniform(0, 0.2, 30)
    adj = stats.holm(p)
    order = np.argsort(p)
    assert np.all(np.diff(adj[order]) >= 0)
    assert np.all(adj >= p) and np.all(adj <= 1.0)
    assert np.all(adj <= np.minimum(1.0, p * p.size) + 1e-15)
    withnan = stats.holm([0.01, np.nan, 0.04])
    assert math.isnan(withnan[1])
    np.testing.assert_allclose(withnan[[0, 2]], [0.02, 0.04])   # m = 2
    assert stats.holm([]).shape == (0,)
    assert stats.holm(np.full((2, 2), 0.01)).shape == (2, 2)
    with pytest.raises(ValueError, match="p-values"):
        stats.holm([0.5, 1.5])


# --------------------------------------------------------------------------- relative change

def test_relative_change_of_exact_ratio_is_minus_40_percent():
    x = np.random.default_rng(1).uniform(0.05, 0.2, 30)
    r = stats.relative_change(x, 0.6 * x)
    assert r["estimate"] == pytest.approx(-0.40)
    assert r["ci_low"] == pytest.approx(-0.40, abs=1e-9)
    assert r["ci_high"] == pytest.approx(-0.40, abs=1e-9)
    assert r["n_pairs"] == 30


def test_relative_change_noisy_ratio_has_tight_ci_around_truth():
    rng = np.random.default_rng(2)
    x = rng.uniform(0.05, 0.2, 40)
    y = 0.6 * x * (1 + rng.normal(0, 0.05, 40))
    r = stats.relative_change(x, y, n_boot=2000, seed=3)
    assert r["ci_low"] < -0.40 < r["ci_high"]
    assert r["ci_high"] - r["ci_low"] < 0.05
    # pairing matters: the unpaired spread of x is ±60 %, the paired CI is a few %
    assert r["mean_x"] == pytest.approx(x.mean()) and r["mean_y"] == pytest.approx(y.mean())


def test_relative_change_degenerate_inputs():
    assert math.isnan(stats.relative_change([], [])["estimate"])
    zero = stats.relative_change([0.0, 0.0], [1.0, 2.0])
    assert math.isnan(zero["estimate"]) and math.isnan(zero["ci_low"])
    one = stats.relative_change([2.0], [1.0])
    assert one["estimate"] == -0.5 and math.isnan(one["ci_low"])
    nan = stats.relative_change([1.0, np.nan, 2.0], [0.5, 1.0, 1.0])
    assert nan["n_pairs"] == 2 and nan["estimate"] == pytest.approx(-0.5)


# --------------------------------------------------------------------------- compare_paired

def _solver_table(n_seeds=20, seed=0):
    """pso and clone share a distribution; hybrid is 0.6 × pso on the same seeds."""
    rng = np.random.default_rng(seed)
    rows = []
    for scenario in ("S1", "S2"):
        for s in range(n_seeds):
            common = rng.lognormal(np.log(0.1), 0.3)       # what the seed shares
            pso = common * (1 + rng.normal(0, 0.1))
            clone = common * (1 + rng.normal(0, 0.1))
            hybrid = 0.6 * common * (1 + rng.normal(0, 0.1))
            for solver, v in (("pso", pso), ("clone", clone), ("hybrid", hybrid)):
                rows.append({"solver": solver, "scenario": scenario, "seed": s,
                             "los_error_deg": v, "energy_J": 1.0})
    return rows


def test_compare_paired_detects_planted_difference_and_not_identical():
    rows = _solver_table()
    out = stats.compare_paired(rows, "solver", "los_error_deg", baseline="pso")
    by = {r["a"]: r for r in out}
    assert set(by) == {"clone", "hybrid"} and all(r["b"] == "pso" for r in out)
    hyb, clone = by["hybrid"], by["clone"]
    assert hyb["match"] == ("scenario", "seed") and hyb["n_pairs"] == 40
    assert hyb["verdict"].startswith("hybrid lower than pso")
    assert hyb["p_holm"] < 1e-6 and hyb["effect_size"] < -0.9
    assert hyb["rel_ci_low"] < -0.40 < hyb["rel_ci_high"]
    assert hyb["rel_change"] == pytest.approx(hyb["mean_a"] / hyb["mean_b"] - 1)
    assert clone["verdict"].startswith("no detectable difference")
    assert clone["p_holm"] > 0.05 and clone["rel_ci_low"] < 0 < clone["rel_ci_high"]
    for r in out:
        assert r["p_holm"] >= r["p"]


def test_compare_paired_all_pairs_within_groups_one_holm_family():
    rows = _solver_table()
    out = stats.compare_paired(rows, "solver", "los_error_deg", within=("scenario",),
                               match=("seed",))
    assert len(out) == 6      # 3 pairs × 2 scenarios
    assert {(r["scenario"], r["a"], r["b"]) for r in out} >= {("S1", "pso", "clone"),
                                                              ("S2", "pso", "hybrid")}
    np.testing.assert_allclose([r["p_holm"] for r in out],
                               stats.holm([r["p"] for r in out]))
    for r in out:   # (pso vs clone may fall either way: a true null at alpha = 0.05)
        if "hybrid" in (r["a"], r["b"]):
            word = "lower" if r["a"] == "hybrid" else "higher"
            assert r["verdict"].startswith(f"{r['a']} {word} than {r['b']}")


def test_compare_paired_identical_values_and_small_n():
    rows = [{"solver": s, "seed": i, "e": float(i)} for s in ("a", "b") for i in range(4)]
    (r,) = stats.compare_paired(rows, "solver", "e")
    assert r["p"] == 1.0 and r["effect_size"] == 0.0
    assert r["verdict"].startswith("no detectable difference")
    rows = [{"solver": s, "seed": i, "e": float(i) + (s == "b")} for s in ("a", "b")
            for i in range(4)]
    (r,) = stats.compare_paired(rows, "solver", "e")
    assert r["test_method"] == "exact-enumeration" and r["p"] == 0.125
    assert "cannot go below 0.125" in r["verdict"]   # 4 pairs: exact p >= 2/16
    rows = [{"solver": "a", "seed": 0, "e": 1.0}, {"solver": "b", "seed": 1, "e": 2.0}]
    (r,) = stats.compare_paired(rows, "solver", "e")
    assert r["n_pairs"] == 0 and "no matched runs" in r["verdict"]
    rows = [{"solver": "a", "seed": 0, "e": np.nan}, {"solver": "b", "seed": 0, "e": 2.0}]
    (r,) = stats.compare_paired(rows, "solver", "e")
    assert r["n_pairs"] == 0 and math.isnan(r["p"])
    assert stats.compare_paired([], "solver", "e") == []


def test_compare_paired_errors_are_clear():
    rows = _solver_table(n_seeds=3)
    with pytest.raises(ValueError, match="share the matching key"):
        stats.compare_paired(rows, "solver", "los_error_deg", match=("seed",))
    with pytest.raises(ValueError, match="no metric 'missing'"):
        stats.compare_paired(rows, "solver", "missing")
    with pytest.raises(ValueError, match="baseline"):
        stats.compare_paired(rows, "solver", "los_error_deg", baseline="ga")
    with pytest.raises(ValueError, match="to compare by"):
        stats.compare_paired(rows, "method", "los_error_deg")


def test_compare_paired_is_deterministic():
    rows = _solver_table()
    a = stats.compare_paired(rows, "solver", "los_error_deg", seed=4)
    b = stats.compare_paired(rows, "solver", "los_error_deg", seed=4)
    assert a == b


def test_compare_paired_holm_floor_counts_non_zero_differences_and_the_family():
    """The "cannot go below" note is Holm's floor, tests × 2/2^n with n the non-zero
    differences (issue 29 item 11), not the pair count."""
    from gimbal_jax.experiments import verdicts as V
    rows = []
    for i in range(8):     # 8 pairs per level; c differs from a in 4, b in 3 of them
        rows += [{"solver": "a", "seed": i, "e": 1.0 + i},
                 {"solver": "b", "seed": i, "e": 1.0 + i + (0.1 * (i + 1) if i < 3 else 0)},
                 {"solver": "c", "seed": i, "e": 1.0 + i + (0.1 * (i + 1) if i < 4 else 0)}]
    out = stats.compare_paired(rows, "solver", "e", baseline="a")
    by = {r["a"]: r for r in out}
    assert by["b"]["n_pairs"] == by["c"]["n_pairs"] == 8
    assert (by["b"]["n_nonzero"], by["c"]["n_nonzero"]) == (3, 4)
    floor = V.holm_floor(4, 2)                      # 2 tests × 2/2^4 = 0.25
    assert floor == 0.25 and all(r["holm_floor"] == floor for r in out)
    for r in out:
        assert r["verdict"].startswith("no detectable difference")
        assert "cannot go below 0.25 here (2 tests × 2/2^4" in r["verdict"]
        assert min(r["p_holm"] for r in out) >= floor - 1e-12   # the floor is a floor
    # with enough non-zero differences the note goes away
    rows = [{"solver": s, "seed": i, "e": 1.0 + i + 0.1 * (s == "b") * (i + 1)}
            for s in ("a", "b") for i in range(8)]
    (r,) = stats.compare_paired(rows, "solver", "e")
    assert r["holm_floor"] == pytest.approx(2 / 2 ** 8) and "cannot go below" not in r["verdict"]
    assert r["verdict"].startswith("a lower than b")


def test_compare_paired_direction_is_that_of_the_relative_change():
    """Most paired differences negative, one large positive one: the signed-rank test is
    significant with the ranks pointing down while the means (and the relative change
    printed beside the verdict) point up.  The verdict says so instead of guessing, and
    ci_verdict follows the interval (verdicts.comparison)."""
    from gimbal_jax.experiments import verdicts as V
    rows = []
    for i in range(20):
        base = 1.0 + 0.05 * i
        a = base + (30.0 if i == 0 else -0.01 * (i + 1))
        rows += [{"solver": "a", "seed": i, "e": a}, {"solver": "b", "seed": i, "e": base}]
    (r,) = stats.compare_paired(rows, "solver", "e")
    assert r["p_holm"] < 0.01 and r["effect_size"] < 0 and r["rel_change"] > 0
    assert "lower than" not in r["verdict"] and "higher than" not in r["verdict"]
    assert r["verdict"].startswith("a and b differ by the signed-rank test")
    assert "the ranks put a lower" in r["verdict"] and "the mean of a is higher" in r["verdict"]
    assert r["ci_verdict"] == V.comparison("a", "b", {
        "estimate": r["rel_change"], "ci_low": r["rel_ci_low"], "ci_high": r["rel_ci_high"],
        "n_pairs": r["n_pairs"]})
    # when the two agree the word is the relative change's
    rows = [{"solver": s, "seed": i, "e": (1.0 + 0.05 * i) * (1.3 if s == "a" else 1.0)}
            for s in ("a", "b") for i in range(20)]
    (r,) = stats.compare_paired(rows, "solver", "e")
    assert r["rel_change"] > 0 and r["verdict"].startswith("a higher than b")
    assert r["ci_verdict"] == "a higher than b"


def test_compare_paired_nan_p_or_interval_is_not_testable():
    rows = [{"solver": "a", "seed": 0, "e": 1.0}, {"solver": "b", "seed": 1, "e": 2.0}]
    (r,) = stats.compare_paired(rows, "solver", "e")
    assert r["verdict"] == "not testable (no matched runs of a and b)"
    assert r["ci_verdict"].startswith("not tested")
    rows = [{"solver": "a", "seed": 0, "e": 1.0}, {"solver": "b", "seed": 0, "e": 2.0}]
    (r,) = stats.compare_paired(rows, "solver", "e")      # one pair: p = 1, no interval
    assert r["verdict"].startswith("not testable (no interval with 1 pair")
    assert r["ci_verdict"].startswith("not testable")
    rows = [{"solver": s, "seed": i, "e": float(i + 1) if s == "a" else 0.0}
            for s in ("a", "b") for i in range(12)]       # baseline mean 0
    (r,) = stats.compare_paired(rows, "solver", "e", baseline="b")
    assert r["p_holm"] < 0.05 and math.isnan(r["rel_change"])
    assert r["verdict"].startswith("not testable (relative change undefined: mean of b is 0")
    assert r["ci_verdict"].startswith("not testable")


def test_compare_paired_resolve_defaults_to_a_single_bootstrap():
    rows = _solver_table(n_seeds=8)
    plain = stats.compare_paired(rows, "solver", "los_error_deg", baseline="pso")
    assert all(r["rel_ci_runs"] == 0 and not r["rel_ci_low_unresolved"] for r in plain)
    res = stats.compare_paired(rows, "solver", "los_error_deg", baseline="pso", resolve=True)
    for a, b in zip(plain, res):
        if b["rel_ci_runs"] == 1:          # no bound near 0: the very same interval
            assert (a["rel_ci_low"], a["rel_ci_high"]) == (b["rel_ci_low"], b["rel_ci_high"])
        assert a["verdict"] == b["verdict"]


# --------------------------------------------------------------------------- best_setting

def _grid(best_gap, n_seeds=20, seed=0):
    """F × CR grid; (F=0.5, CR=0.9) is best by ``best_gap`` (relative), the rest worse."""
    rng = np.random.default_rng(seed)
    level = {(0.5, 0.9): 1.0 - best_gap, (0.7, 0.9): 1.0, (0.5, 0.5): 1.3, (0.7, 0.5): 1.5}
    rows = []
    for s in range(n_seeds):
        common = rng.lognormal(np.log(0.1), 0.3)
        for (f, cr), mult in level.items():
            rows.append({"solver": "de", "seed": s, "F": f, "CR": cr,
                         "los_error_deg": mult * common * (1 + rng.normal(0, 0.05))})
    return rows


def test_best_setting_picks_planted_best_and_beats_runner_up():
    res = stats.best_setting(_grid(best_gap=0.2), ["F", "CR"], "los_error_deg")
    assert res["best"]["params"] == {"F": 0.5, "CR": 0.9}
    assert res["runner_up"]["params"] == {"F": 0.7, "CR": 0.9}
    assert res["beats_runner_up"] and res["p"] < 1e-4 and res["n_pairs"] == 20
    assert res["best"]["ci_low"] < res["best"]["mean"] < res["best"]["ci_high"]
    assert [r["params"] for r in res["ranking"]][-1] == {"F": 0.7, "CR": 0.5}
    assert "beats runner-up F=0.7, CR=0.9" in res["verdict"]


def test_best_setting_reports_indistinguishable_runner_up():
    res = stats.best_setting(_grid(best_gap=0.0), ["F", "CR"], "los_error_deg")
    assert {frozenset(res["best"]["params"].items()),
            frozenset(res["runner_up"]["params"].items())} == {
        frozenset({"F": 0.5, "CR": 0.9}.items()), frozenset({"F": 0.7, "CR": 0.9}.items())}
    assert not res["beats_runner_up"] and res["p"] > 0.05
    assert "does not beat runner-up" in res["verdict"]


def test_best_setting_names_a_significant_opposite_result():
    """Best by mean thanks to one seed, while the runner-up is lower in the other 19:
    the paired test is significant the other way, which is not "indistinguishable"."""
    rows = []
    for i in range(20):
        base = 1.0 + 0.05 * i
        rows += [{"F": 0.5, "seed": i, "e": 0.01 if i == 0 else base * 1.05},
                 {"F": 0.7, "seed": i, "e": 30.0 if i == 0 else base}]
    rows = [r for r in rows if not (r["F"] == 0.7 and r["seed"] == 0)] + \
        [{"F": 0.7, "seed": 0, "e": 3.0}]
    res = stats.best_setting(rows, ["F"], "e")
    assert res["best"]["params"] == {"F": 0.5} and res["runner_up"]["params"] == {"F": 0.7}
    assert res["p"] < 0.05 and not res["beats_runner_up"] and res["effect_size"] > 0
    assert "indistinguishable" not in res["verdict"] and "does not beat" not in res["verdict"]
    assert "the runner-up F=0.7 is better on the paired signed-rank test" in res["verdict"]


def test_best_setting_higher_is_better_and_degenerate_cases():
    res = stats.best_setting(_grid(best_gap=0.2), ["F", "CR"], "los_error_deg",
                             lower_is_better=False)
    assert res["best"]["params"] == {"F": 0.7, "CR": 0.5} and res["beats_runner_up"]
    assert stats.best_setting([], ["F"], "e")["best"] is None
    single = stats.best_setting([{"F": 1.0, "seed": 0, "e": 2.0}], ["F"], "e")
    assert single["best"]["mean"] == 2.0 and single["runner_up"] is None
    assert not single["beats_runner_up"] and "no runner-up" in single["verdict"]
    nan_rows = [{"F": f, "seed": 0, "e": np.nan} for f in (1.0, 2.0)]
    res = stats.best_setting(nan_rows, ["F"], "e")
    assert res["best"]["n"] == 0 and not res["beats_runner_up"]
    partly = [{"F": 1.0, "seed": 0, "e": np.nan}, {"F": 2.0, "seed": 0, "e": 3.0}]
    res = stats.best_setting(partly, ["F"], "e")
    assert res["best"]["params"] == {"F": 2.0}    # NaN-only settings rank last
    with pytest.raises(ValueError, match="params"):
        stats.best_setting(nan_rows, [], "e")


def test_claim_verdicts_follow_the_rule_and_nan_is_not_testable():
    """The claims' verdicts (experiments/verdicts.py) from synthetic figures: inside the CI
    holds, outside does not, a relative CI on the paper's side only holds in direction,
    and an undefined interval (one finite run, NaN bounds) is "not testable", never
    "does not hold"."""
    from gimbal_jax.experiments.verdicts import absolute, relative
    d = dict(n=8, mean=0.10, sd=0.01, ci_low=0.09, ci_high=0.11)
    assert absolute(0.10, d) == "holds"
    assert absolute(0.20, d).startswith("does not hold")
    one = dict(d, n=1, ci_low=float("nan"), ci_high=float("nan"))
    assert absolute(0.20, one).startswith("not testable")
    rc = dict(estimate=-0.30, ci_low=-0.35, ci_high=-0.25, n_pairs=8)
    assert relative(-30, rc) == "holds"
    assert relative(-60, rc).startswith("holds only in direction")
    assert relative(+10, rc) == "does not hold (the opposite direction)"
    assert relative(-30, dict(rc, ci_low=float("nan"))).startswith("not testable")


def test_seeds_for_holm_is_the_smallest_count_that_can_reach_alpha():
    from gimbal_jax.experiments.stats import seeds_for_holm, wilcoxon_signed_rank
    for m in (1, 4, 32, 100):
        n = seeds_for_holm(m)
        assert m * 2.0 ** (1 - n) < 0.05 <= m * 2.0 ** (2 - n)
    # the floor is real: n pairs all of one sign give the exact p = 2/2^n
    n = seeds_for_holm(32)
    x = np.arange(1.0, n + 1.0)
    assert np.isclose(wilcoxon_signed_rank(x + 1.0, x)["p"], 2.0 / 2 ** n)
