"""Statistics on sweep results: summaries, paired tests, relative change, best setting.

Pure NumPy (no JAX, no pandas, no scipy).  Every random step draws from
``numpy.random.default_rng(seed)``, so a result depends only on its inputs and
``seed``.  Bootstraps are vectorised: the indices of all resamples are drawn as
one ``(n_boot, n)`` integer array (memory ``8 * n_boot * n`` bytes).

Conventions shared by every function here:

* Non-finite values (NaN, ±inf) are data that is missing: they are dropped and
  counted (``n_missing``); for paired data a pair is dropped when either member
  is non-finite.
* Degenerate inputs (no values, one value, all values tied) give NaN in the
  fields that cannot be estimated and never raise; wrong *types* of input
  (a 2-D array, an unknown option, a row without the metric) raise ``ValueError``
  with a message naming the problem.
* Confidence intervals are bootstrap BCa intervals (bias-corrected and
  accelerated, Efron 1987): an interval that, over repeated experiments with new
  seeds, would contain the population value in about ``ci`` of them.  They
  describe the spread of the *seeds*, not the variation that a different
  scenario or model would add.
* Paired comparisons use common random numbers: run ``i`` of one solver and run
  ``i`` of the other share a seed (and scenario), so the per-seed differences
  cancel the noise they share.
"""
from __future__ import annotations

import itertools
import math
from statistics import NormalDist
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

_NORMAL = NormalDist()
_NAN = float("nan")

#: largest number of non-zero differences for which the exact null distribution
#: of the signed-rank statistic is used (when there are no ties)
EXACT_MAX_N = 25
#: with ties (or Pratt zeros) and at most this many non-zero differences, the
#: null distribution is enumerated over all 2^n sign patterns of the midranks
ENUMERATE_MAX_N = 13
#: the most non-zero differences ``method="exact"`` will enumerate (2^20 patterns)
_ENUMERATE_LIMIT = 20

CI_METHOD = "BCa bootstrap (Efron 1987)"


# --------------------------------------------------------------------------- helpers

def _as_1d(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {a.shape}")
    return a


def _paired(x, y) -> tuple[np.ndarray, np.ndarray, int]:
    """Finite pairs of ``x`` and ``y`` and the number of pairs dropped."""
    x = _as_1d(x, "x")
    y = _as_1d(y, "y")
    if x.shape != y.shape:
        raise ValueError(f"paired samples need equal lengths, got {x.size} and {y.size}")
    ok = np.isfinite(x) & np.isfinite(y)
    return x[ok], y[ok], int(x.size - ok.sum())


def _check_ci(ci: float) -> float:
    ci = float(ci)
    if not 0.0 < ci < 1.0:
        raise ValueError(f"ci must lie in (0, 1), got {ci}")
    return ci


def _check_n_boot(n_boot: int) -> int:
    if int(n_boot) != n_boot or n_boot < 1:
        raise ValueError(f"n_boot must be a positive integer, got {n_boot}")
    return int(n_boot)


def _bca_interval(boot: np.ndarray, estimate: float, jack: np.ndarray,
                  ci: float) -> tuple[float, float]:
    """BCa interval (Efron 1987) from bootstrap replicates and jackknife values.

    ``boot``: (n_boot,) replicates of the statistic; ``jack``: (n,) leave-one-out
    values.  Bias correction z0 = Phi^-1(P*(theta* < theta_hat)), counting ties
    as one half; acceleration a = sum(d^3) / (6 (sum d^2)^1.5) with
    d = mean(jack) - jack.  Endpoints are the bootstrap quantiles at
    Phi(z0 + (z0 + z_alpha) / (1 - a (z0 + z_alpha))).
    """
    boot = boot[np.isfinite(boot)]
    if boot.size == 0 or not math.isfinite(estimate):
        return _NAN, _NAN
    lo, hi = float(boot.min()), float(boot.max())
    if lo == hi:  # every resample gives the same value (e.g. all data tied)
        return lo, hi
    b = boot.size
    prop = (np.count_nonzero(boot < estimate) + 0.5 * np.count_nonzero(boot == estimate)) / b
    prop = min(max(prop, 0.5 / b), 1.0 - 0.5 / b)  # keep z0 finite
    z0 = _NORMAL.inv_cdf(prop)
    d = jack.mean() - jack
    ss = float(np.sum(d * d))
    a = float(np.sum(d ** 3)) / (6.0 * ss ** 1.5) if ss > 0 else 0.0
    levels = []
    for q in ((1.0 - ci) / 2.0, (1.0 + ci) / 2.0):
        t = z0 + _NORMAL.inv_cdf(q)
        den = 1.0 - a * t
        if den <= 0:  # acceleration so large the mapping folds: take the extreme
            levels.append(1.0 if q > 0.5 else 0.0)
        else:
            levels.append(_NORMAL.cdf(z0 + t / den))
    low, high = np.quantile(boot, levels)
    return float(low), float(high)


def _resample_indices(n: int, n_boot: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, n, size=(n_boot, n))


def _rank_average(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ranks 1..n of ``a`` with ties given their average rank, and the tie sizes."""
    _, inverse, counts = np.unique(a, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts).astype(np.float64)
    average = ends - (counts - 1) / 2.0
    return average[inverse.reshape(-1)], counts


# --------------------------------------------------------------------------- describe

def describe(x, *, n_boot: int = 2000, seed: int = 0, ci: float = 0.95) -> dict:
    """Summary of one sample (one metric of one cell across seeds).

    Args:
      x: (n,) values; non-finite ones are dropped and counted in ``n_missing``.
      n_boot: bootstrap resamples for the CI of the mean.
      seed: seed of the bootstrap generator (``numpy.random.default_rng``).
      ci: confidence level of the interval, e.g. 0.95.

    Returns:
      dict with ``n`` (finite values), ``n_missing``, ``mean``, ``sd`` (ddof = 1),
      ``median``, ``p95`` (linear interpolation), ``min``, ``max``, and
      ``ci_low``/``ci_high``: a BCa bootstrap interval of the mean (Efron 1987)
      at level ``ci_level`` — over repeated experiments with fresh seeds such an
      interval contains the population mean in about ``ci`` of them (a little
      less for very small or very skewed samples).  ``sd`` is NaN for n < 2 and
      the interval is NaN for n < 2; for n = 0 everything but the counts is NaN.
      When all values are equal the interval collapses to that value.
    """
    ci = _check_ci(ci)
    n_boot = _check_n_boot(n_boot)
    a = _as_1d(x, "x")
    finite = a[np.isfinite(a)]
    n = int(finite.size)
    out = {"n": n, "n_missing": int(a.size - n), "mean": _NAN, "sd": _NAN,
           "median": _NAN, "p95": _NAN, "min": _NAN, "max": _NAN,
           "ci_low": _NAN, "ci_high": _NAN, "ci_level": ci, "ci_method": CI_METHOD}
    if n == 0:
        return out
    mean = float(finite.mean())
    out.update(mean=mean, median=float(np.median(finite)),
               p95=float(np.percentile(finite, 95)),
               min=float(finite.min()), max=float(finite.max()))
    if n < 2:
        return out
    out["sd"] = float(finite.std(ddof=1))
    boot = finite[_resample_indices(n, n_boot, seed)].mean(axis=1)
    jack = (finite.sum() - finite) / (n - 1)  # leave-one-out means
    out["ci_low"], out["ci_high"] = _bca_interval(boot, mean, jack, ci)
    return out


# --------------------------------------------------------------------------- Wilcoxon

def _exact_counts(n: int) -> np.ndarray:
    """Number of sign patterns of ranks 1..n giving each W+ = 0..n(n+1)/2.

    Null distribution of Wilcoxon's (1945) signed-rank statistic without ties:
    each rank is positive with probability 1/2 independently, so the counts are
    the coefficients of prod_k (1 + t^k), built one rank at a time.
    """
    total = n * (n + 1) // 2
    counts = np.zeros(total + 1, dtype=np.int64)
    counts[0] = 1
    for k in range(1, n + 1):
        counts[k:] = counts[k:] + counts[:-k].copy()
    return counts


def _enumerated_w_plus(ranks: np.ndarray) -> np.ndarray:
    """W+ under every one of the 2^n sign patterns of ``ranks`` (permutation null).

    Conditional on the observed (mid)ranks, each sign is + or - with probability
    1/2 under H0, so this is the exact null distribution with ties or zeros.
    """
    n = ranks.size
    codes = np.arange(2 ** n, dtype=np.int64)[:, None]
    bits = ((codes >> np.arange(n, dtype=np.int64)) & 1).astype(np.float64)
    return bits @ ranks


def wilcoxon_signed_rank(x, y, *, zero_method: str = "wilcox",
                         method: str = "auto") -> dict:
    """Paired two-sided Wilcoxon (1945) signed-rank test of x against y.

    Meant for common random numbers: ``x[i]`` and ``y[i]`` come from the same
    seed.  The differences are ``d = x - y``; pairs with a non-finite member are
    dropped (``n_missing``).

    Args:
      x, y: (n,) paired samples.
      zero_method: ``"wilcox"`` (Wilcoxon 1945: zero differences are dropped
        before ranking) or ``"pratt"`` (Pratt 1959: zeros are ranked with the
        rest, then their ranks are dropped).
      method: ``"auto"`` picks, in this order: ``"exact"`` — the exact null
        distribution of W+ when there are at most ``EXACT_MAX_N`` (25) non-zero
        differences, no ties among ``|d|`` and (for Pratt) no zeros;
        ``"exact-enumeration"`` — with ties or Pratt zeros and at most
        ``ENUMERATE_MAX_N`` (13) non-zero differences, the exact permutation
        distribution over all 2^n sign patterns of the observed midranks (the
        normal approximation is poor there); otherwise ``"normal"`` — the
        normal approximation with tie correction (and Cureton's 1967 zero
        correction for Pratt) and a continuity correction that moves
        |W+ - mean| half a unit towards zero but never past it (scipy's can
        overshoot when |W+ - mean| < 0.5; otherwise the two agree).  ``"exact"`` forces
        an exact method (enumeration up to 20 non-zero differences when tied;
        beyond that ``ValueError``), ``"approx"`` forces the normal one.

    Returns:
      dict with ``statistic`` (min(W+, W-), the classical two-sided W),
      ``w_plus``/``w_minus`` (rank sums of positive/negative d), ``p`` (two-sided),
      ``method`` (``"exact"``, ``"exact-enumeration"`` or ``"normal"``), ``z`` (normal method, else NaN),
      ``p_min`` (smallest p the exact test can reach with this n, else NaN),
      ``zero_method``, ``n_pairs`` (finite pairs), ``n_missing``, ``n_zero``,
      ``n_effective`` (non-zero differences), ``ties`` (any ties among the
      non-zero |d|), and ``effect_size``: the matched-pairs rank-biserial
      correlation r = (W+ - W-) / (W+ + W-) (Kerby 2014), in [-1, 1], positive
      when x tends to exceed y.  With no pairs, ``p`` and ``effect_size`` are
      NaN; with pairs that are all equal, W = 0, ``p`` = 1 and ``effect_size``
      = 0 (no evidence of any difference).
    """
    if zero_method not in ("wilcox", "pratt"):
        raise ValueError(f"zero_method must be 'wilcox' or 'pratt', got {zero_method!r}")
    if method not in ("auto", "exact", "approx"):
        raise ValueError(f"method must be 'auto', 'exact' or 'approx', got {method!r}")
    xf, yf, n_missing = _paired(x, y)
    d = xf - yf
    nz = d != 0
    n_pairs, n_eff = int(d.size), int(nz.sum())
    out = {"statistic": _NAN, "w_plus": _NAN, "w_minus": _NAN, "p": _NAN,
           "method": "none", "z": _NAN, "p_min": _NAN, "zero_method": zero_method,
           "n_pairs": n_pairs, "n_missing": n_missing, "n_zero": n_pairs - n_eff,
           "n_effective": n_eff, "ties": False, "effect_size": _NAN}
    if n_pairs == 0:
        return out
    if n_eff == 0:  # the null distribution is a point mass at W = 0
        out.update(statistic=0.0, w_plus=0.0, w_minus=0.0, p=1.0, method="exact",
                   effect_size=0.0)
        return out

    if zero_method == "wilcox":
        ranked = d[nz]
        ranks, _ = _rank_average(np.abs(ranked))
        n_rank, n_zero_ranked = n_eff, 0
    else:  # Pratt 1959: rank all |d| (zeros get the lowest ranks), keep non-zero ranks
        ranks_all, _ = _rank_average(np.abs(d))
        ranked, ranks = d[nz], ranks_all[nz]
        n_rank, n_zero_ranked = n_pairs, n_pairs - n_eff
    _, tie_counts = np.unique(np.abs(d[nz]), return_counts=True)
    ties = bool(np.any(tie_counts > 1))
    w_plus = float(ranks[ranked > 0].sum())
    w_minus = float(ranks[ranked < 0].sum())
    out.update(statistic=min(w_plus, w_minus), w_plus=w_plus, w_minus=w_minus,
               ties=ties, effect_size=(w_plus - w_minus) / (w_plus + w_minus))

    exact_ok = not ties and n_zero_ranked == 0
    if method == "exact" and not exact_ok and n_eff > _ENUMERATE_LIMIT:
        raise ValueError(f"the exact signed-rank test with ties (or Pratt zeros) is "
                         f"enumerated only up to {_ENUMERATE_LIMIT} non-zero differences, "
                         f"got {n_eff}; use method='approx'")
    use_exact = exact_ok and (method == "exact"
                              or (method == "auto" and n_eff <= EXACT_MAX_N))
    use_enum = not exact_ok and (method == "exact"
                                 or (method == "auto" and n_eff <= ENUMERATE_MAX_N))

    if use_enum:
        null = _enumerated_w_plus(ranks)  # midranks are multiples of 1/2: sums exact
        p = 2.0 * min(np.mean(null <= w_plus), np.mean(null >= w_plus))
        out.update(p=float(min(1.0, p)), method="exact-enumeration",
                   p_min=float(min(1.0, 2.0 / 2 ** n_eff)))
        return out
    if use_exact:
        counts = _exact_counts(n_eff)
        total = float(2 ** n_eff)
        w = int(round(w_plus))
        cdf = counts[: w + 1].sum() / total   # P(W+ <= w)
        sf = counts[w:].sum() / total         # P(W+ >= w)
        out.update(p=float(min(1.0, 2.0 * min(cdf, sf))), method="exact",
                   p_min=float(min(1.0, 2.0 / total)))
        return out

    # Normal approximation.  Null mean and variance of W+ over the ranked set,
    # minus the zero ranks for Pratt (Cureton 1967); tie correction sum(t^3 - t)/48
    # over tie groups of the non-zero |d|.
    m, m0 = n_rank, n_zero_ranked
    mean = (m * (m + 1) - m0 * (m0 + 1)) / 4.0
    var = ((m * (m + 1) * (2 * m + 1) - m0 * (m0 + 1) * (2 * m0 + 1)) / 24.0
           - float(np.sum(tie_counts ** 3 - tie_counts)) / 48.0)
    if var <= 0:
        return out
    # continuity correction: move |W+ - mean| half a unit towards 0, never past it
    dev = max(abs(w_plus - mean) - 0.5, 0.0)
    z = math.copysign(dev, w_plus - mean) / math.sqrt(var)
    out.update(z=z, p=float(min(1.0, 2.0 * _NORMAL.cdf(-abs(z)))), method="normal")
    return out


# --------------------------------------------------------------------------- Holm

def holm(pvalues) -> np.ndarray:
    """Holm (1979) step-down adjusted p-values, controlling the family-wise error.

    ``p_adj(i) = max_{j <= i} min(1, (m - j + 1) p(j))`` over the p-values sorted
    ascending; the result is monotone in the raw p-values and capped at 1.  NaN
    entries (tests that could not be run) stay NaN and are not counted in the
    family size m.  Same shape as the input.
    """
    p = np.asarray(pvalues, dtype=np.float64)
    out = np.full(p.shape, np.nan)
    flat = p.reshape(-1)
    ok = np.flatnonzero(np.isfinite(flat))
    if ok.size == 0:
        return out
    if np.any((flat[ok] < 0) | (flat[ok] > 1)):
        raise ValueError("p-values must lie in [0, 1]")
    m = ok.size
    order = ok[np.argsort(flat[ok], kind="stable")]
    scaled = np.minimum(1.0, (m - np.arange(m)) * flat[order])
    adjusted = np.maximum.accumulate(scaled)
    out_flat = out.reshape(-1)
    out_flat[order] = adjusted
    return out_flat.reshape(p.shape)


# --------------------------------------------------------------------------- relative change

def relative_change(x, y, *, n_boot: int = 2000, seed: int = 0, ci: float = 0.95) -> dict:
    """Paired relative change of mean(y) against mean(x): (mean(y) - mean(x)) / mean(x).

    ``relative_change(pso_error, hybrid_error)`` = -0.40 reads "hybrid error 40 %
    below PSO".  The interval is a BCa bootstrap (Efron 1987) that resamples
    *pairs* (seeds), so the correlation that common random numbers create is
    kept: over repeated experiments with new seeds it contains the population
    ratio in about ``ci`` of them.  Meaningful for metrics with a positive mean
    (errors, times, energies).

    Returns:
      dict with ``estimate`` (a fraction; ×100 for percent), ``ci_low``,
      ``ci_high``, ``ci_level``, ``ci_method``, ``n_pairs``, ``n_missing``,
      ``mean_x``, ``mean_y``.  ``estimate`` is NaN when mean(x) = 0 or there are
      no pairs; the interval is NaN for fewer than 2 pairs.  Resamples whose
      mean(x) is 0 are left out of the interval.
    """
    ci = _check_ci(ci)
    n_boot = _check_n_boot(n_boot)
    xf, yf, n_missing = _paired(x, y)
    n = int(xf.size)
    out = {"estimate": _NAN, "ci_low": _NAN, "ci_high": _NAN, "ci_level": ci,
           "ci_method": CI_METHOD + ", resampling pairs", "n_pairs": n,
           "n_missing": n_missing, "mean_x": _NAN, "mean_y": _NAN}
    if n == 0:
        return out
    mx, my = float(xf.mean()), float(yf.mean())
    out.update(mean_x=mx, mean_y=my)
    if mx == 0:
        return out
    estimate = my / mx - 1.0
    out["estimate"] = estimate
    if n < 2:
        return out
    idx = _resample_indices(n, n_boot, seed)
    with np.errstate(divide="ignore", invalid="ignore"):
        boot = yf[idx].mean(axis=1) / xf[idx].mean(axis=1) - 1.0
        jack = ((yf.sum() - yf) / (n - 1)) / ((xf.sum() - xf) / (n - 1)) - 1.0
    jack = jack[np.isfinite(jack)]
    out["ci_low"], out["ci_high"] = _bca_interval(boot, estimate, jack, ci)
    return out


# --------------------------------------------------------------------------- tables

def _value(row: Mapping, key: str) -> float:
    if key not in row:
        raise ValueError(f"row has no metric {key!r} (keys: {sorted(row)})")
    v = row[key]
    if v is None:
        return _NAN
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ValueError(f"metric {key!r} must be numeric, got {v!r}") from None


def _default_match(rows: Sequence[Mapping], exclude: Iterable[str]) -> tuple[str, ...]:
    """Keys present in every row whose values are never floats (names, ints, flags)."""
    exclude = set(exclude)
    keys = [k for k in rows[0] if k not in exclude and all(k in r for r in rows)]
    return tuple(k for k in keys
                 if all(v is None or isinstance(v, (str, bool, int, np.integer, np.bool_))
                        for v in (r[k] for r in rows)))


def _index_by(rows: Sequence[Mapping], match: Sequence[str], metric: str,
              what: str) -> dict:
    out: dict = {}
    for r in rows:
        key = tuple(r.get(k) for k in match)
        if key in out:
            raise ValueError(
                f"several rows of {what} share the matching key "
                f"{dict(zip(match, key))}; add the key that tells them apart to `match`")
        out[key] = _value(r, metric)
    return out


def _pairs(a_rows, b_rows, match, metric, a_name, b_name):
    ia = _index_by(a_rows, match, metric, a_name)
    ib = _index_by(b_rows, match, metric, b_name)
    common = [k for k in ia if k in ib]
    return (np.array([ia[k] for k in common], dtype=np.float64),
            np.array([ib[k] for k in common], dtype=np.float64))


def _fmt(p: float) -> str:
    return "nan" if not math.isfinite(p) else f"{p:.3g}"


def _levels(rows: Sequence[Mapping], key: str) -> list:
    seen: list = []
    for r in rows:
        v = r.get(key)
        if v not in seen:
            seen.append(v)
    return seen


def compare_paired(table: Sequence[Mapping[str, Any]], by: str, metric: str,
                   baseline=None, *, match: Sequence[str] | None = None,
                   within: Sequence[str] = (), alpha: float = 0.05,
                   n_boot: int = 2000, seed: int = 0, ci: float = 0.95) -> list[dict]:
    """Paired comparisons between the levels of ``by`` on matched runs.

    Args:
      table: rows, one per run, e.g. ``{"solver": "hybrid", "scenario": "S1",
        "seed": 3, "los_error_deg": 0.05, ...}``.
      by: the key whose levels are compared (e.g. ``"solver"``).
      metric: the numeric column compared.
      baseline: compare each other level against this one; ``None`` compares
        every pair of levels (in order of first appearance).
      match: keys on which runs are paired (common random numbers), e.g.
        ``("scenario", "trajectory", "seed")``.  Default: every key present in
        all rows, other than ``by``, ``metric`` and ``within``, whose values are
        never floats (strings, ints, flags).  Pass it explicitly when the table
        carries integer metrics (iterations, counts) — those would otherwise be
        taken as matching keys.
      within: keys to split the table by first (e.g. ``("scenario",)``): the
        comparisons are made inside each group.  All comparisons returned form
        one Holm family.
      alpha: family-wise error rate for the verdicts.
      n_boot, seed, ci: bootstrap of the relative-change interval.

    Returns:
      one dict per comparison of level ``a`` against level ``b`` (``b`` is the
      baseline when given): the ``within`` values, ``a``, ``b``, ``metric``,
      ``match``, ``n_pairs``, ``mean_a``, ``mean_b``, ``mean_diff`` (mean of
      a - b over pairs), ``rel_change`` ((mean_a - mean_b) / mean_b) with
      ``rel_ci_low``/``rel_ci_high`` (paired BCa bootstrap), ``p`` (two-sided
      Wilcoxon signed-rank) and ``test_method``, ``p_holm`` (Holm 1979 across
      all rows returned), ``effect_size`` (rank-biserial r, Kerby 2014; > 0 when
      a tends to be higher) and ``verdict`` in plain words, e.g. ``"hybrid lower
      than pso (p_holm = 0.0012)"`` or ``"no detectable difference
      (p_holm = 0.41)"``.
    """
    rows = list(table)
    within = tuple(within)
    if not rows:
        return []
    for r in rows:
        if by not in r:
            raise ValueError(f"row has no key {by!r} to compare by (keys: {sorted(r)})")
    if match is None:
        match = _default_match(rows, exclude={by, metric, *within})
    match = tuple(match)
    if by in match or metric in match:
        raise ValueError("`match` must not contain `by` or `metric`")

    groups: dict = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in within), []).append(r)

    results: list[dict] = []
    for gkey, grows in groups.items():
        levels = _levels(grows, by)
        if baseline is not None:
            if baseline not in levels:
                raise ValueError(f"baseline {baseline!r} is not a level of {by!r} "
                                 f"(levels: {levels})")
            pairs = [(lv, baseline) for lv in levels if lv != baseline]
        else:
            pairs = list(itertools.combinations(levels, 2))
        for a, b in pairs:
            xa, xb = _pairs([r for r in grows if r.get(by) == a],
                            [r for r in grows if r.get(by) == b], match, metric,
                            f"{by}={a}", f"{by}={b}")
            w = wilcoxon_signed_rank(xa, xb)
            rc = relative_change(xb, xa, n_boot=n_boot, seed=seed, ci=ci)
            ok = np.isfinite(xa) & np.isfinite(xb)
            row = dict(zip(within, gkey))
            row.update(
                a=a, b=b, metric=metric, match=match, n_pairs=w["n_pairs"],
                mean_a=rc["mean_y"], mean_b=rc["mean_x"],
                mean_diff=float(np.mean(xa[ok] - xb[ok])) if ok.any() else _NAN,
                rel_change=rc["estimate"], rel_ci_low=rc["ci_low"],
                rel_ci_high=rc["ci_high"], ci_level=ci, p=w["p"],
                test_method=w["method"], p_min=w["p_min"],
                effect_size=w["effect_size"])
            results.append(row)

    for row, ph in zip(results, holm([r["p"] for r in results])):
        row["p_holm"] = float(ph)
        row["verdict"] = _verdict(row, alpha)
    return results


def _verdict(row: dict, alpha: float) -> str:
    a, b, n = row["a"], row["b"], row["n_pairs"]
    ph = row["p_holm"]
    if n == 0:
        return f"not comparable: no matched runs of {a} and {b}"
    if not math.isfinite(ph):
        return f"not testable (n_pairs = {n})"
    if ph < alpha:
        r = row["effect_size"]
        direction = "lower" if (r < 0 or (r == 0 and row["mean_diff"] < 0)) else "higher"
        return f"{a} {direction} than {b} (p_holm = {_fmt(ph)})"
    text = f"no detectable difference (p_holm = {_fmt(ph)})"
    if math.isfinite(row["p_min"]) and row["p_min"] >= alpha:
        text += f"; with {n} pairs p cannot go below {_fmt(row['p_min'])}"
    return text


# --------------------------------------------------------------------------- best setting

def _setting_label(params: Sequence[str], values: tuple) -> str:
    return ", ".join(f"{p}={v}" for p, v in zip(params, values))


def best_setting(rows: Sequence[Mapping[str, Any]], params: Sequence[str], metric: str, *,
                 lower_is_better: bool = True, n_boot: int = 2000, seed: int = 0,
                 ci: float = 0.95, match: Sequence[str] | None = None,
                 alpha: float = 0.05) -> dict:
    """The best parameter setting by mean metric, with its CI and the runner-up test.

    Rows are runs of one cell (e.g. one solver in one scenario) over a parameter
    grid and seeds.  Settings are the distinct value tuples of ``params``; they
    are ranked by the mean of ``metric`` over their finite runs (settings with no
    finite run are ranked last).  The best is then compared with the runner-up on
    runs matched by ``match`` (default: every non-float key other than
    ``params`` and ``metric``, see :func:`compare_paired`) with a two-sided
    Wilcoxon signed-rank test; the best "beats" the runner-up when p < alpha and
    the paired differences favour the best.  Caveat: the two settings were
    chosen *because* they rank first and second, so the observed gap is biased
    upwards (winner's curse); with many settings and few seeds, treat a narrow
    win as tentative.

    Returns:
      dict with ``best`` and ``runner_up`` (``None`` with a single setting):
      ``{"params": {...}, "label", **describe(...)}`` — the mean with its BCa
      bootstrap interval across seeds; ``n_pairs``, ``p``, ``test_method``,
      ``effect_size`` (rank-biserial r of best - runner-up, Kerby 2014),
      ``beats_runner_up`` (bool), ``verdict`` (plain words), ``ranking`` (every
      setting's params, mean, CI and n, best first), ``metric``,
      ``lower_is_better``, ``alpha``.
    """
    params = tuple(params)
    rows = list(rows)
    if not params:
        raise ValueError("params must name at least one parameter key")
    out = {"best": None, "runner_up": None, "n_pairs": 0, "p": _NAN,
           "test_method": "none", "effect_size": _NAN, "beats_runner_up": False,
           "verdict": "no settings", "ranking": [], "metric": metric,
           "lower_is_better": bool(lower_is_better), "alpha": alpha}
    if not rows:
        return out
    if match is None:
        match = _default_match(rows, exclude={*params, metric})
    match = tuple(match)

    groups: dict = {}
    for r in rows:
        groups.setdefault(tuple(r.get(p) for p in params), []).append(r)
    summaries = []
    for values, grows in groups.items():
        s = describe([_value(r, metric) for r in grows], n_boot=n_boot, seed=seed, ci=ci)
        s = {"params": dict(zip(params, values)), "label": _setting_label(params, values), **s}
        summaries.append((values, grows, s))

    sign = 1.0 if lower_is_better else -1.0
    # stable sort: equal means keep the order of first appearance; NaN means last
    summaries.sort(key=lambda t: (not math.isfinite(t[2]["mean"]),
                                  sign * t[2]["mean"] if math.isfinite(t[2]["mean"]) else 0.0))
    out["ranking"] = [{k: s[k] for k in ("params", "label", "mean", "ci_low", "ci_high", "n")}
                      for _, _, s in summaries]
    best_values, best_rows, best = summaries[0]
    out["best"] = best
    if not math.isfinite(best["mean"]):
        out["verdict"] = "no setting has a finite value of " + metric
        return out
    head = (f"best {best['label']}: mean {best['mean']:.4g} "
            f"[{best['ci_low']:.4g}, {best['ci_high']:.4g}] (n = {best['n']})")
    if len(summaries) < 2:
        out["verdict"] = head + "; no runner-up (one setting)"
        return out
    _, ru_rows, runner = summaries[1]
    out["runner_up"] = runner
    xb, xr = _pairs(best_rows, ru_rows, match, metric, best["label"], runner["label"])
    w = wilcoxon_signed_rank(xb, xr)
    favours_best = (sign * w["effect_size"]) < 0 if math.isfinite(w["effect_size"]) else False
    beats = bool(math.isfinite(w["p"]) and w["p"] < alpha and favours_best)
    out.update(n_pairs=w["n_pairs"], p=w["p"], test_method=w["method"],
               effect_size=w["effect_size"], beats_runner_up=beats)
    if w["n_pairs"] == 0:
        tail = f"runner-up {runner['label']} not comparable (no matched runs)"
    elif beats:
        tail = f"beats runner-up {runner['label']} (p = {_fmt(w['p'])}, {w['n_pairs']} pairs)"
    else:
        tail = (f"does not beat runner-up {runner['label']} (p = {_fmt(w['p'])}, "
                f"{w['n_pairs']} pairs): indistinguishable at alpha = {alpha:g}")
    out["verdict"] = head + "; " + tail
    return out


__all__ = ["ENUMERATE_MAX_N", "EXACT_MAX_N", "best_setting", "compare_paired", "describe", "holm",
           "relative_change", "wilcoxon_signed_rank"]
