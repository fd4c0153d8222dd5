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
* Confidence intervals (of a mean, and of a paired ratio of means) are chosen
  by n: t intervals for n < 5, studentised bootstrap (bootstrap-t) intervals
  for n >= 5 (see "intervals" below).  Their coverage — how often, over
  repeated experiments with new seeds, the interval contains the population
  value — is *measured* (``MEASURED_COVERAGE``, checked by the test suite): a
  nominal 95 % interval covers 94-96 % of normal samples at every n from 2
  to 72, but only 89-94 % of lognormal (skewed) samples, so every result
  carries its measured coverage (``ci_coverage_normal``,
  ``ci_coverage_lognormal``, ``ci_label``).  The intervals describe the
  spread of the *seeds*, not the variation that a different scenario or
  model would add.
* Paired comparisons use common random numbers: run ``i`` of one solver and run
  ``i`` of the other share a seed (and scenario), so the per-seed differences
  cancel the noise they share.
"""
from __future__ import annotations

import functools
import itertools
import math
from statistics import NormalDist
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from . import verdicts as _verdicts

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

CI_METHOD = "t interval (n < 5) or bootstrap-t (n >= 5), by n"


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


def _resample_indices(n: int, n_boot: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, n, size=(n_boot, n))


def _rank_average(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ranks 1..n of ``a`` with ties given their average rank, and the tie sizes."""
    _, inverse, counts = np.unique(a, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts).astype(np.float64)
    average = ends - (counts - 1) / 2.0
    return average[inverse.reshape(-1)], counts


# --------------------------------------------------------------------------- intervals
#
# Which interval, by n (the number of finite values, or of finite pairs):
#
# * n < BOOT_T_MIN_N: a t interval, theta_hat ± t_{n-1} se.  For the mean of values
#   that are all >= 0 (errors, energies, times) theta = log(mean) with the
#   delta-method se = s / (mean sqrt n), i.e. mean × exp(± t se): it stays positive
#   and stretches upwards, where the mean of a skewed positive sample strays (at
#   n = 3 it covers 91 % of lognormal samples where Student's mean ± t s/sqrt(n)
#   covers 84 %, and 94 % of normal ones); otherwise Student's t (exact for normal
#   samples).  For the ratio of two means, theta = log(my/mx) (positive data) or
#   my/mx, se from the linearised values (Efron & Tibshirani 1993, ch. 21.1).
#   A bootstrap of 3 values has 10 distinct resamples, and one resample in nine
#   has zero spread: no resampling interval is usable there.
# * n >= BOOT_T_MIN_N: the studentised bootstrap ("bootstrap-t", Efron &
#   Tibshirani 1993, ch. 12.5; Hall 1988) of the same statistics (the mean on its
#   own scale: the log scale gained nothing there): T* = (theta* - theta_hat) / se*,
#   the interval theta_hat - t*(1-a) se .. theta_hat - t*(a) se, t*(a) the
#   floor((B + 1) a)-th ordered T*.  It corrects for skewness to second order,
#   which a t interval does not (n = 8, lognormal: 90 % against 88 % for the
#   t interval of log(mean); for the ratio 93 % against 90 %).  Hall's (1992)
#   skewness-removing transformation of t covered the same as the bootstrap-t
#   for the mean and less for the ratio.
#
# Why not BCa (the method before): measured with the same samples (4,000 per n,
# 2,000 resamples) the BCa interval of a mean covered 72 % / 63 % (normal /
# lognormal) at n = 3, 88 % / 80 % at n = 8, 89 % / 84 % at n = 9, 91 % / 84 % at
# n = 12 and 93 % / 89 % at n = 36, and that of the ratio 72 % / 69 %, 89 % / 84 %,
# 89 % / 84 %, 91 % / 87 % and 94 % / 89 % (paired normal / lognormal samples);
# the intervals above cover more at every n (MEASURED_COVERAGE).  No method can
# promise coverage for the mean of every distribution (Bahadur & Savage 1956): the
# figures are measured on normal and lognormal (sigma = 1, skewness 6.2) samples.
# For the lognormal ones no interval tried here reaches 93 % at n = 3 to 24 (the
# ratio's bootstrap-t does at n = 36, the mean's at n = 48).

#: smallest n for which the intervals are bootstrap-t intervals (t intervals below)
BOOT_T_MIN_N = 5

def _abs_t_prob(theta: float, df: int) -> float:
    """P(|T| <= sqrt(df) tan(theta)) for Student's T with integer ``df`` degrees of freedom.

    The finite series of Abramowitz & Stegun (1964) 26.7.3 (df odd) and 26.7.4
    (df even) in theta = arctan(t / sqrt(df)); exact up to rounding for any df.
    """
    c, s = math.cos(theta), math.sin(theta)
    c2 = c * c
    if df % 2 == 0:   # sin(theta) (1 + 1/2 c^2 + 1*3/(2*4) c^4 + ... up to c^(df-2))
        k = np.arange(1, df // 2, dtype=np.float64)
        return s * (1.0 + float(np.sum(np.cumprod((2 * k - 1) / (2 * k) * c2))))
    if df == 1:
        return 2.0 * theta / math.pi
    # 2/pi (theta + sin(theta) (c + 2/3 c^3 + 2*4/(3*5) c^5 + ... up to c^(df-2)))
    k = np.arange(1, (df - 1) // 2, dtype=np.float64)
    series = c * (1.0 + float(np.sum(np.cumprod(2 * k / (2 * k + 1) * c2))))
    return 2.0 / math.pi * (theta + s * series)


@functools.lru_cache(maxsize=512)
def t_quantile(p: float, df: int) -> float:
    """The ``p`` quantile of Student's t with ``df`` (a positive integer) degrees of freedom.

    Bisection in theta = arctan(t / sqrt(df)) on the exact series of
    :func:`_abs_t_prob`; agrees with ``scipy.stats.t.ppf`` to ~1e-12 relative.
    """
    p, df = float(p), int(df)
    if df < 1 or not 0.0 < p < 1.0:
        raise ValueError(f"t_quantile needs 0 < p < 1 and df >= 1, got p = {p}, df = {df}")
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    target, lo, hi = 2.0 * p - 1.0, 0.0, math.pi / 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if _abs_t_prob(mid, df) < target:
            lo = mid
        else:
            hi = mid
    return math.sqrt(df) * math.tan(0.5 * (lo + hi))


def _studentise(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """T* = num / den; a resample with no spread (den 0 or not finite) gives ±inf by
    the sign of num (0 when num is 0); NaN num (statistic undefined) stays NaN."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / den
    flat = ~(den > 0) | ~np.isfinite(den)
    if flat.any():
        v = num[flat]
        t[flat] = np.where(v > 0, np.inf, np.where(v < 0, -np.inf, np.where(v == 0, 0.0, np.nan)))
    return t


def _boot_t_quantiles(t: np.ndarray, ci: float) -> tuple[np.ndarray, np.ndarray]:
    """t*(a) and t*(1-a), a = (1 - ci)/2, per row of ``t`` (rows, B), NaN left out:
    the k-th and (B' + 1 - k)-th ordered values, k = max(1, floor(a (B' + 1))),
    B' the finite-or-infinite count (Efron & Tibshirani 1993, ch. 12.5)."""
    a = (1.0 - ci) / 2.0
    srt = np.sort(t, axis=1)                      # NaN last
    count = np.count_nonzero(~np.isnan(t), axis=1)
    k = np.clip(np.floor(a * (count + 1)).astype(np.int64), 1, np.maximum(count, 1))
    lo = np.take_along_axis(srt, (k - 1)[:, None], 1)[:, 0]
    hi = np.take_along_axis(srt, np.maximum(count - k, 0)[:, None], 1)[:, 0]
    none = count == 0
    return np.where(none, np.nan, lo), np.where(none, np.nan, hi)


def _resample_counts(idx: np.ndarray, n: int) -> np.ndarray:
    """(B, n) counts: how often resample b draws value j (the bootstrap weights)."""
    b = idx.shape[0]
    flat = (np.arange(b, dtype=np.int64)[:, None] * n + idx).reshape(-1)
    return np.bincount(flat, minlength=b * n).reshape(b, n).astype(np.float64)


def _wsum(a: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(rows, n) x (n, B) -> (rows, B): the weighted sums of every resample.  einsum's
    own loop, not BLAS: the products are small, and BLAS threads on a shared machine
    cost more than they save."""
    return np.einsum("rn,nb->rb", a, w)


def _no_spread(counts: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(B,) True where a resample draws only copies of one value (tie group ``labels``,
    (n,) ints): its standard error is exactly 0, whatever the rounding says."""
    groups = np.zeros((labels.size, int(labels.max()) + 1))
    groups[np.arange(labels.size), labels] = 1.0
    return (counts @ groups).max(axis=1) == labels.size


def _zero_spread_rows(counts: np.ndarray, *cols: np.ndarray) -> np.ndarray:
    """(rows, B) mask of the resamples that draw copies of a single value (or pair) of
    each row of ``cols`` (rows, n): their standard error is exactly 0."""
    first = cols[0]
    rows, n = first.shape
    out = np.broadcast_to(counts.max(axis=1) == n, (rows, counts.shape[0])).copy()
    tied = np.any(np.diff(np.sort(first, axis=1), axis=1) == 0, axis=1)
    for r in np.flatnonzero(tied):    # a tied pair needs a tied first member
        _, labels = np.unique(np.stack([c[r] for c in cols], axis=-1), axis=0,
                              return_inverse=True)
        out[r] = _no_spread(counts, labels.reshape(-1))
    return out


def mean_ci_rows(x: np.ndarray, ci: float = 0.95, idx: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Intervals of the mean of each row of ``x`` (rows, n): the method of :func:`describe`.

    ``x`` must be finite with n >= 2.  ``idx`` (B, n): the resample indices of the
    bootstrap-t, shared by every row; ``None`` (or n < ``BOOT_T_MIN_N``) gives
    the t interval: of log(mean) for a row of values >= 0 with a positive mean
    (mean × exp(± t se/mean)), else Student's (mean ± t se).  A row whose
    bootstrap-t is unbounded (zero-spread resamples in the tail: heavily tied
    values) gets the t interval.  Returns
    ``(low, high, bootstrap_t)``: arrays (rows,), the last one True where the
    bootstrap-t was used.  The resample means and variances are weighted sums
    (resample counts times the centred values), so no (rows, B, n) array is built.
    """
    x = np.asarray(x, dtype=np.float64)
    rows, n = x.shape
    mean = x.mean(axis=1)
    xc = x - mean[:, None]
    se = np.sqrt(np.sum(xc * xc, axis=1) / (n - 1) / n)
    q = t_quantile((1.0 + ci) / 2.0, n - 1)
    low, high = mean - q * se, mean + q * se
    # positive data: the t interval of log(mean), delta-method SE se/mean; it stays
    # above 0 and stretches upwards, where a skewed positive sample's mean strays
    pos = np.all(x >= 0, axis=1) & (mean > 0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        stretch = np.exp(q * se / mean)
        low = np.where(pos, mean / stretch, low)
        high = np.where(pos, mean * stretch, high)
    used = np.zeros(rows, dtype=bool)
    if idx is None or n < BOOT_T_MIN_N:
        return low, high, used
    w = _resample_counts(idx, n).T                            # (n, B)
    dm = _wsum(xc, w) / n                                     # mean* - mean
    var = np.maximum((_wsum(xc * xc, w) - n * dm * dm) / (n - 1), 0.0)
    var[_zero_spread_rows(w.T, x)] = 0.0
    t_lo, t_hi = _boot_t_quantiles(_studentise(dm, np.sqrt(var / n)), ci)
    used = np.isfinite(t_lo) & np.isfinite(t_hi) & (se > 0)
    with np.errstate(invalid="ignore"):       # inf * 0 in the rows not used
        return (np.where(used, mean - t_hi * se, low),
                np.where(used, mean - t_lo * se, high), used)


def _ratio_theta_se(mx, my, vx, vy, cxy, n: int, log: bool):
    """theta = log(my/mx) (``log``) or my/mx and its delta-method (linearised) standard
    error from the means, variances and covariance of x and y."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if log:   # d log(my/mx) = dy/my - dx/mx
            theta = np.log(my) - np.log(mx)
            var = vy / (my * my) + vx / (mx * mx) - 2.0 * cxy / (mx * my)
        else:     # d(my/mx) = (dy - R dx)/mx
            theta = np.where(mx != 0, my / mx, np.nan)
            var = (vy - 2.0 * theta * cxy + theta * theta * vx) / (mx * mx)
        return theta, np.sqrt(np.maximum(var, 0.0) / n)


def ratio_ci_rows(x: np.ndarray, y: np.ndarray, ci: float = 0.95,
                  idx: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Intervals of mean(y)/mean(x) for each row of paired ``x``, ``y`` (rows, n):
    the method of :func:`relative_change` (the ratio, not the ratio - 1).

    Rows whose values are all >= 0 with both means > 0 are handled on the log
    scale (the interval stays positive); the rest on the ratio's own scale.
    ``idx`` (B, n) resamples *pairs*; ``None`` or n < ``BOOT_T_MIN_N``: the
    delta-method t interval.  Returns ``(low, high, bootstrap_t, log_scale)``.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    rows, n = x.shape
    mx, my = x.mean(axis=1), y.mean(axis=1)
    xc, yc = x - mx[:, None], y - my[:, None]
    log_rows = np.all(x >= 0, axis=1) & np.all(y >= 0, axis=1) & (mx > 0) & (my > 0)
    q = t_quantile((1.0 + ci) / 2.0, n - 1)
    theta = np.empty(rows)
    se = np.empty(rows)
    for log in (True, False):
        r = log_rows == log
        if not r.any():
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            if log:   # the linearised values themselves (exactly 0 for y = c x)
                z = y[r] / my[r, None] - x[r] / mx[r, None]
                theta[r] = np.log(my[r]) - np.log(mx[r])
            else:
                theta[r] = np.where(mx[r] != 0, my[r] / mx[r], np.nan)
                z = (y[r] - theta[r, None] * x[r]) / mx[r, None]
            se[r] = z.std(axis=1, ddof=1) / math.sqrt(n)
    low, high = theta - q * se, theta + q * se
    used = np.zeros(rows, dtype=bool)
    if idx is not None and n >= BOOT_T_MIN_N:
        w = _resample_counts(idx, n).T                        # (n, B), pairs resampled
        dx, dy = _wsum(xc, w) / n, _wsum(yc, w) / n
        vx = (_wsum(xc * xc, w) - n * dx * dx) / (n - 1)
        vy = (_wsum(yc * yc, w) - n * dy * dy) / (n - 1)
        cxy = (_wsum(xc * yc, w) - n * dx * dy) / (n - 1)
        none = _zero_spread_rows(w.T, x, y)    # copies of one pair
        t = np.empty_like(dx)
        for log in (True, False):
            r = log_rows == log
            if r.any():
                tb, sb = _ratio_theta_se(mx[r, None] + dx[r], my[r, None] + dy[r],
                                         vx[r], vy[r], cxy[r], n, log)
                t[r] = _studentise(tb - theta[r, None], np.where(none[r], 0.0, sb))
        t_lo, t_hi = _boot_t_quantiles(t, ci)
        used = np.isfinite(t_lo) & np.isfinite(t_hi) & (se > 0)
        with np.errstate(invalid="ignore"):   # inf * 0 in the rows not used
            low = np.where(used, theta - t_hi * se, low)
            high = np.where(used, theta - t_lo * se, high)
    with np.errstate(over="ignore"):
        low = np.where(log_rows, np.exp(low), low)
        high = np.where(log_rows, np.exp(high), high)
    return low, high, used, log_rows


# Measured coverage of the nominal 95 % intervals: ``simulate_coverage(kind, dist, n,
# reps=4000, n_boot=2000, seed=n)`` for each n below (Monte-Carlo SD about 0.4 %;
# the bootstrap-t from n = BOOT_T_MIN_N).  ``"mean"``: samples from N(1, 0.3^2)
# and from exp(N(0, 1)); ``"ratio"``: paired normal samples (coefficient of
# variation 0.3, correlation 0.5) and paired lognormal samples (log-SD 1, log
# correlation 0.5), see :func:`simulate_coverage`.  Normal samples reach 93 % at
# every n; lognormal ones do not at the reports' n (3, 8, 9, 12, 36): the mean's
# interval covers 90-92 % there, the ratio's 89 % at n = 3 and 92-93.5 % above.
#: {kind: {n: (normal, lognormal)}}; an n between entries uses the entry below it
MEASURED_COVERAGE: dict[str, dict[int, tuple[float, float]]] = {
    "mean": {
        2: (0.952, 0.939), 3: (0.941, 0.912), 4: (0.949, 0.904), 5: (0.949, 0.896),
        6: (0.946, 0.888), 8: (0.950, 0.904), 9: (0.950, 0.912), 12: (0.952, 0.917),
        16: (0.954, 0.916), 24: (0.951, 0.925), 36: (0.946, 0.921), 48: (0.952, 0.932),
        72: (0.956, 0.934),
    },
    "ratio": {
        2: (0.951, 0.923), 3: (0.953, 0.891), 4: (0.952, 0.887), 5: (0.942, 0.926),
        6: (0.940, 0.921), 8: (0.945, 0.927), 9: (0.939, 0.921), 12: (0.942, 0.924),
        16: (0.946, 0.922), 24: (0.953, 0.929), 36: (0.947, 0.935), 48: (0.943, 0.927),
        72: (0.953, 0.935),
    },
}
COVERAGE_LEVEL = 0.95


def measured_coverage(n: int, kind: str = "mean", ci: float = 0.95
                      ) -> tuple[float, float, int]:
    """(normal, lognormal, n measured) coverage of the interval ``kind`` at ``n``:
    the entry of MEASURED_COVERAGE at the largest measured n <= ``n``; NaN for a
    level other than 95 % or n < 2."""
    table = MEASURED_COVERAGE[kind]
    below = [m for m in table if m <= n]
    if abs(ci - COVERAGE_LEVEL) > 1e-12 or not below:
        return _NAN, _NAN, 0
    m = max(below)
    return table[m][0], table[m][1], m


def coverage_note(n: int, kind: str = "mean", ci: float = 0.95) -> str:
    """One line a report can print beside an interval: its method and its measured
    coverage, e.g. ``"t interval, n = 3: a nominal 95 % interval covers 94.1 % of
    normal, 91.2 % of lognormal samples (measured)"``."""
    method = "bootstrap-t" if n >= BOOT_T_MIN_N else (
        "t interval" if kind == "mean" else "delta-method t interval")
    normal, lognormal, at = measured_coverage(n, kind, ci)
    if not math.isfinite(normal):
        return f"{method}, n = {n}: coverage of a {100 * ci:g} % interval not measured"
    what = "samples" if kind == "mean" else "paired samples"
    where = f"n = {n}" if at == n else f"n = {n} (measured at n = {at})"
    return (f"{method}, {where}: a nominal {100 * ci:g} % interval covers "
            f"{100 * normal:.1f} % of normal, {100 * lognormal:.1f} % of lognormal "
            f"{what} (measured)")


#: how the intervals are built, in the words a report prints beside them
INTERVAL_METHOD = ("t interval (on the log scale for positive data) below 5 runs, "
                   "studentised bootstrap (bootstrap-t) from 5 runs")


def coverage_sentence(ns, kind: str = "mean", ci: float = 0.95) -> str:
    """One sentence for a report: the measured coverage of its nominal intervals at each
    sample size ``ns`` it prints (MEASURED_COVERAGE), e.g. ``"Measured coverage of the
    nominal 95 % intervals: n = 3: 94.1 % (normal) / 91.2 % (lognormal); …"``."""
    parts = []
    for n in sorted({int(n) for n in ns if int(n) >= 2}):
        normal, lognormal, _ = measured_coverage(n, kind, ci)
        if math.isfinite(normal):
            parts.append(f"n = {n}: {100 * normal:.1f} % (normal) / {100 * lognormal:.1f} % "
                         f"(lognormal)")
    if not parts:
        return ""
    what = "intervals of the mean" if kind == "mean" else "paired intervals"
    return (f"Measured coverage of the nominal {100 * ci:g} % {what} ({INTERVAL_METHOD}): "
            + "; ".join(parts) + ".")


def _coverage_samples(kind: str, dist: str, n: int, reps: int, rng
                      ) -> tuple[np.ndarray, np.ndarray | None, float]:
    if kind == "mean":
        if dist == "normal":
            return rng.normal(1.0, 0.3, (reps, n)), None, 1.0
        return rng.lognormal(0.0, 1.0, (reps, n)), None, math.exp(0.5)
    z, u, v = (rng.standard_normal((reps, n)) for _ in range(3))
    c = math.sqrt(0.5)                     # correlation 0.5 through a shared z
    if dist == "normal":
        return 1.0 + 0.3 * c * (z + u), 0.6 * (1.0 + 0.3 * c * (z + v)), 0.6
    return np.exp(c * (z + u)), 0.6 * np.exp(c * (z + v)), 0.6


def simulate_coverage(kind: str, dist: str, n: int, *, reps: int = 2000,
                      n_boot: int = 2000, seed: int = 0, ci: float = 0.95,
                      blocks: int = 20) -> float:
    """Fraction of ``reps`` simulated experiments whose interval contains the truth.

    ``kind``: ``"mean"`` (the interval of :func:`describe`) or ``"ratio"`` (of
    :func:`relative_change`); ``dist``: ``"normal"`` or ``"lognormal"``.  Mean:
    n values from N(1, 0.3^2), or from exp(N(0, 1)) (mean e^0.5, skewness 6.2).
    Ratio: pairs (x, y) with a shared seed effect z: x = 1 + 0.3 (z + u)/sqrt 2,
    y = 0.6 (1 + 0.3 (z + v)/sqrt 2), or x = exp((z + u)/sqrt 2),
    y = 0.6 exp((z + v)/sqrt 2), u, v, z independent N(0, 1): the true ratio of
    means is 0.6 (a relative change of -40 %).  Vectorised; each of ``blocks``
    blocks of experiments draws its own resample indices.  Deterministic given
    ``seed``.
    """
    if kind not in ("mean", "ratio") or dist not in ("normal", "lognormal"):
        raise ValueError(f"kind must be 'mean' or 'ratio' and dist 'normal' or "
                         f"'lognormal', got {kind!r}, {dist!r}")
    rng = np.random.default_rng(seed)
    x, y, truth = _coverage_samples(kind, dist, n, reps, rng)
    hits = 0
    for rows in np.array_split(np.arange(reps), max(1, min(blocks, reps))):
        idx = rng.integers(0, n, size=(n_boot, n)) if n >= BOOT_T_MIN_N else None
        if kind == "mean":
            lo, hi, _ = mean_ci_rows(x[rows], ci, idx)
        else:
            lo, hi, _, _ = ratio_ci_rows(x[rows], y[rows], ci, idx)
        hits += int(np.count_nonzero((lo <= truth) & (truth <= hi)))
    return hits / reps


# --------------------------------------------------------------------------- describe

def _method(kind: str, n: int, boot: bool, log: bool, n_boot: int) -> str:
    scale = ", log scale" if log else ""
    if boot:
        return (f"bootstrap-t (studentised bootstrap, Efron & Tibshirani 1993 ch. 12.5; "
                f"{n_boot} resamples{', of pairs' if kind == 'ratio' else ''}{scale})")
    name = ("t interval of log(mean)" if log else "Student t") if kind == "mean" else \
        f"delta-method t{scale}"
    return name if n < BOOT_T_MIN_N else name + " (bootstrap-t degenerate: tied values)"


def _coverage_fields(kind: str, n: int, boot: bool, ci: float) -> dict:
    """ci_coverage_normal/_lognormal (measured, MEASURED_COVERAGE) and ci_label."""
    if n >= BOOT_T_MIN_N and not boot:     # tied-data fallback: not what was measured
        normal = lognormal = _NAN
    else:
        normal, lognormal, _ = measured_coverage(n, kind, ci)
    label = (f"{100 * ci:g} % CI (measured coverage {100 * normal:.1f} % normal, "
             f"{100 * lognormal:.1f} % lognormal)" if math.isfinite(normal)
             else f"{100 * ci:g} % CI (coverage not measured)")
    return {"ci_coverage_normal": normal, "ci_coverage_lognormal": lognormal,
            "ci_label": label}


def describe(x, *, n_boot: int = 2000, seed: int = 0, ci: float = 0.95) -> dict:
    """Summary of one sample (one metric of one cell across seeds).

    Args:
      x: (n,) values; non-finite ones are dropped and counted in ``n_missing``.
      n_boot: bootstrap resamples for the CI of the mean (used for n >= 5).
      seed: seed of the bootstrap generator (``numpy.random.default_rng``).
      ci: confidence level of the interval, e.g. 0.95.

    Returns:
      dict with ``n`` (finite values), ``n_missing``, ``mean``, ``sd`` (ddof = 1),
      ``median``, ``p95`` (linear interpolation), ``min``, ``max``, and
      ``ci_low``/``ci_high``: an interval of the mean at nominal level
      ``ci_level``, by n (see "intervals" above and :func:`mean_ci_rows`):

      * n = 2..4: the t interval, of log(mean) for values >= 0 with a positive
        mean (mean × exp(± t_{n-1} s / (mean sqrt n))), else Student's
        (mean ± t_{n-1} s / sqrt n);
      * n >= 5: the studentised bootstrap (bootstrap-t, Efron & Tibshirani 1993,
        ch. 12.5) with ``n_boot`` resamples.

      Measured coverage of the nominal 95 % interval (normal / lognormal
      samples, MEASURED_COVERAGE): n = 3: 94.1 % / 91.2 %; n = 8: 95.0 % /
      90.4 %; n = 9: 95.0 % / 91.2 %; n = 12: 95.2 % / 91.7 %; n = 36: 94.6 % /
      92.1 %; n = 72: 95.6 % / 93.4 % (the BCa interval used before: 72 % /
      63 %, 88 % / 80 %, 89 % / 84 %, 91 % / 84 %, 93 % / 89 % at n = 3, 8, 9,
      12, 36).  For skewed samples it is *less* than the nominal level:
      ``ci_coverage_normal``, ``ci_coverage_lognormal`` carry the measured
      figures at this n and ``ci_label`` says them in words (e.g. "95 % CI
      (measured coverage 94.1 % normal, 91.2 % lognormal)"); NaN / "not measured"
      at a level other than 95 %.  ``ci_method`` names the method used.
      ``sd`` and the interval are NaN for n < 2; for n = 0 everything but the
      counts is NaN.  When all values are equal the interval collapses to that
      value.
    """
    ci = _check_ci(ci)
    n_boot = _check_n_boot(n_boot)
    a = _as_1d(x, "x")
    finite = a[np.isfinite(a)]
    n = int(finite.size)
    out = {"n": n, "n_missing": int(a.size - n), "mean": _NAN, "sd": _NAN,
           "median": _NAN, "p95": _NAN, "min": _NAN, "max": _NAN,
           "ci_low": _NAN, "ci_high": _NAN, "ci_level": ci, "ci_method": CI_METHOD,
           "ci_coverage_normal": _NAN, "ci_coverage_lognormal": _NAN,
           "ci_label": "no interval (n < 2)"}
    if n == 0:
        return out
    mean = float(finite.mean())
    out.update(mean=mean, median=float(np.median(finite)),
               p95=float(np.percentile(finite, 95)),
               min=float(finite.min()), max=float(finite.max()))
    if n < 2:
        return out
    out["sd"] = float(finite.std(ddof=1))
    idx = _resample_indices(n, n_boot, seed) if n >= BOOT_T_MIN_N else None
    lo, hi, boot = mean_ci_rows(finite[None, :], ci, idx)
    log = bool(np.all(finite >= 0) and mean > 0)
    out.update(ci_low=float(lo[0]), ci_high=float(hi[0]),
               ci_method=_method("mean", n, bool(boot[0]), log and not boot[0], n_boot),
               **_coverage_fields("mean", n, bool(boot[0]), ci))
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

def seeds_for_holm(n_tests: int, alpha: float = 0.05) -> int:
    """The fewest pairs n for which the exact two-sided signed-rank test over ``n_tests``
    Holm-adjusted comparisons can reach ``alpha``: its smallest p is 2/2ⁿ (every
    difference of one sign, no ties), adjusted by at most ``n_tests``, so the smallest
    n with n_tests · 2^(1−n) < alpha."""
    if n_tests < 1 or not 0 < alpha < 1:
        raise ValueError(f"expected n_tests >= 1 and alpha in (0, 1), got {n_tests}, {alpha}")
    n = 1
    while n_tests * 2.0 ** (1 - n) >= alpha:
        n += 1
    return n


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
    below PSO".  The interval is one of the ratio mean(y)/mean(x), minus 1, with
    the pairs (seeds) kept together, so the correlation that common random
    numbers create is kept; on the log scale when every value is >= 0 and both
    means are positive (then the change stays above -100 %), else on the
    ratio's own scale.  By n (pairs), see :func:`ratio_ci_rows`:

    * n = 2..4: the delta-method t interval: theta_hat ± t_{n-1} se, se the
      standard error of the linearised values (y/mean y - x/mean x on the log
      scale), Efron & Tibshirani 1993 ch. 21.1;
    * n >= 5: the studentised bootstrap (bootstrap-t, ch. 12.5) of the same
      statistic, ``n_boot`` resamples of pairs.

    Measured coverage of the nominal 95 % interval (paired normal / paired
    lognormal samples, :func:`simulate_coverage`, MEASURED_COVERAGE): n = 3:
    95.3 % / 89.1 %; n = 8: 94.5 % / 92.7 %; n = 9: 93.9 % / 92.1 %; n = 12:
    94.2 % / 92.4 %; n = 36: 94.7 % / 93.5 % (the BCa interval used before:
    72 % / 69 %, 89 % / 84 %, 89 % / 84 %, 91 % / 87 %, 94 % / 89 %);
    ``ci_coverage_normal``, ``ci_coverage_lognormal`` and ``ci_label`` carry
    them for this n.  Meaningful for metrics with a
    positive mean (errors, times, energies).

    Returns:
      dict with ``estimate`` (a fraction; ×100 for percent), ``ci_low``,
      ``ci_high``, ``ci_level``, ``ci_method``, ``ci_coverage_normal``,
      ``ci_coverage_lognormal``, ``ci_label``, ``n_pairs``, ``n_missing``,
      ``mean_x``, ``mean_y``.  ``estimate`` is NaN when mean(x) = 0 or there are
      no pairs; the interval is NaN for fewer than 2 pairs.  Resamples whose
      statistic is undefined (mean(x) = 0 on the ratio's scale, both means 0 on
      the log scale) are left out of the bootstrap.
    """
    ci = _check_ci(ci)
    n_boot = _check_n_boot(n_boot)
    xf, yf, n_missing = _paired(x, y)
    n = int(xf.size)
    out = {"estimate": _NAN, "ci_low": _NAN, "ci_high": _NAN, "ci_level": ci,
           "ci_method": CI_METHOD + ", resampling pairs", "ci_coverage_normal": _NAN,
           "ci_coverage_lognormal": _NAN, "ci_label": "no interval (n < 2)",
           "n_pairs": n, "n_missing": n_missing, "mean_x": _NAN, "mean_y": _NAN}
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
    idx = _resample_indices(n, n_boot, seed) if n >= BOOT_T_MIN_N else None
    lo, hi, boot, log = ratio_ci_rows(xf[None, :], yf[None, :], ci, idx)
    out.update(ci_low=float(lo[0]) - 1.0, ci_high=float(hi[0]) - 1.0,
               ci_method=_method("ratio", n, bool(boot[0]), bool(log[0]), n_boot),
               **_coverage_fields("ratio", n, bool(boot[0]), ci))
    return out


# --------------------------------------------------------------------------- resolved bounds
#
# A verdict reads the signs of an interval's bounds (experiments/verdicts.py).  A
# bootstrap-t bound is a Monte-Carlo estimate: with 2,000 resamples its standard error
# was measured at 0.7-4 % of the interval's width on the stabilised solver comparison
# (11 pairs; 20 bootstrap seeds per cell), so a bound that lies closer than that to 0
# takes its sign from the bootstrap seed (issue 29: one verdict flipped in 65 of 100
# seeds).  relative_change_resolved averages each bound over independent bootstrap runs,
# which gives the Monte-Carlo SE of the average without any assumption on how it falls
# with the resamples, and raises the resamples until the sign is resolved or a cap is
# reached; a bound still unresolved at the cap is flagged, and the verdicts read it as
# "no change".

#: resamples per run tried in turn after the first (each ×10), up to this many
RESOLVE_MAX_BOOT = 20_000
#: a bound is resolved when it lies more than this many Monte-Carlo SEs from 0
RESOLVE_Z = 3.0
#: independent bootstrap runs (other seeds, same resamples) whose bounds are averaged
RESOLVE_RUNS = 11
#: bounds farther from 0 than this fraction of the interval's width are resolved
#: by the first run alone (≥ 6 measured Monte-Carlo SEs at 2,000 resamples)
RESOLVE_SCREEN = 0.25


def _replicate_seed(seed: int, level: int, k: int) -> int:
    """The seed of run ``k`` at raise ``level`` for bootstrap seed ``seed`` (run 0 of
    level 0 is ``seed`` itself)."""
    if level == 0 and k == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 0x5EED, level, k]
                                      ).generate_state(1)[0])


def relative_change_resolved(x, y, *, n_boot: int = 2000, seed: int = 0, ci: float = 0.95,
                             max_boot: int = RESOLVE_MAX_BOOT, z: float = RESOLVE_Z,
                             runs: int = RESOLVE_RUNS, screen: float = RESOLVE_SCREEN
                             ) -> dict:
    """:func:`relative_change` whose bounds' signs do not depend on the bootstrap seed.

    The interval is first computed as :func:`relative_change` does (``n_boot``
    resamples, ``seed``).  A t interval (n < 5 pairs) is deterministic and is returned
    as is, and so is a bootstrap-t interval whose bounds both lie farther than
    ``screen`` × its width from 0.  Otherwise each bound is the mean over ``runs``
    independent bootstrap-t runs (seeds drawn from ``seed``), with Monte-Carlo standard
    error SD/sqrt(``runs``) over them; while a bound near 0 lies within ``z`` such SEs
    of 0, the runs are repeated with ten times the resamples, up to ``max_boot`` per
    run.  Averaging estimates the same (infinite-resample) bootstrap-t bound as one
    run does, with less Monte-Carlo noise.  Cost: for 11 pairs, ~0.03 s per level at
    2,000 resamples and ~0.2 s at 20,000, only for intervals with a bound near 0.

    Returns:
      :func:`relative_change`'s dict (fractions; ``ci_low``/``ci_high`` averaged where
      runs were averaged, ``ci_method`` saying so) and ``ci_n_boot`` (resamples per
      run of the interval returned; 0 for a t interval), ``ci_runs`` (runs averaged),
      ``ci_mc_se_low`` / ``ci_mc_se_high`` (Monte-Carlo SE of each bound; NaN where
      not estimated), ``ci_low_unresolved`` / ``ci_high_unresolved`` (True where a
      bound near 0 is still within ``z`` SEs of it at ``max_boot``: its sign is noise,
      and experiments/verdicts reads it as no change).
    """
    n_boot = _check_n_boot(n_boot)
    max_boot = max(_check_n_boot(max_boot), n_boot)
    rc = relative_change(x, y, n_boot=n_boot, seed=seed, ci=ci)
    boot = str(rc["ci_method"]).startswith("bootstrap-t")
    rc.update(ci_n_boot=n_boot if boot else 0, ci_runs=1 if boot else 0,
              ci_mc_se_low=_NAN, ci_mc_se_high=_NAN,
              ci_low_unresolved=False, ci_high_unresolved=False)
    lo, hi = rc["ci_low"], rc["ci_high"]
    if not (boot and not math.isnan(lo) and not math.isnan(hi) and hi > lo) or runs < 2:
        return rc
    # (an unbounded side, ±inf, is never near 0 and makes the other side "near")
    near = [k for k, b in (("low", lo), ("high", hi))
            if math.isfinite(b) and abs(b) <= screen * (hi - lo)]
    if not near:
        return rc
    b, level, first = n_boot, 0, rc
    while True:
        got = [first] + [relative_change(x, y, n_boot=b, seed=_replicate_seed(seed, level, k),
                                         ci=ci) for k in range(1, int(runs))]
        bounds = {k: np.array([r[f"ci_{k}"] for r in got]) for k in ("low", "high")}
        with np.errstate(invalid="ignore"):      # an unbounded side: inf mean, NaN SE
            mean = {k: float(v.mean()) for k, v in bounds.items()}
            se = {k: float(v.std(ddof=1)) / math.sqrt(len(got)) for k, v in bounds.items()}
        left = [k for k in near if abs(mean[k]) <= z * se[k]]
        if not left or b >= max_boot:
            break
        b, level = min(10 * b, max_boot), level + 1
        first = relative_change(x, y, n_boot=b, seed=_replicate_seed(seed, level, 0), ci=ci)
    out = dict(got[0])
    out.update(ci_low=mean["low"], ci_high=mean["high"], ci_n_boot=b, ci_runs=len(got),
               ci_method=f"{got[0]['ci_method']}; bounds averaged over {len(got)} "
                         f"independent runs",
               ci_mc_se_low=se["low"], ci_mc_se_high=se["high"],
               ci_low_unresolved="low" in left, ci_high_unresolved="high" in left)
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
                   n_boot: int = 2000, seed: int = 0, ci: float = 0.95,
                   resolve: bool = False) -> list[dict]:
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
      resolve: take the interval from :func:`relative_change_resolved` (more
        resamples where a bound is within Monte-Carlo error of 0, so that
        ``ci_verdict`` does not depend on ``seed``); default: :func:`relative_change`.

    Returns:
      one dict per comparison of level ``a`` against level ``b`` (``b`` is the
      baseline when given): the ``within`` values, ``a``, ``b``, ``metric``,
      ``match``, ``n_pairs``, ``mean_a``, ``mean_b``, ``mean_diff`` (mean of
      a - b over pairs), ``rel_change`` ((mean_a - mean_b) / mean_b) with
      ``rel_ci_low``/``rel_ci_high`` (the interval of :func:`relative_change`:
      t for n < 5 pairs, paired bootstrap-t above) with ``rel_ci_method`` and
      ``rel_ci_label`` (its measured coverage in words), ``p`` (two-sided
      Wilcoxon signed-rank) and ``test_method``, ``p_holm`` (Holm 1979 across
      all rows returned), ``effect_size`` (rank-biserial r, Kerby 2014; > 0 when
      a tends to be higher), ``n_nonzero`` (non-zero paired differences: what the
      exact test's smallest p, 2/2ⁿ, counts), ``holm_floor`` (the smallest Holm-
      adjusted p the family can reach, verdicts.holm_floor over its most non-zero
      differences), ``rel_ci_n_boot``, ``rel_ci_runs``, ``rel_ci_low_unresolved``,
      ``rel_ci_high_unresolved`` (see :func:`relative_change_resolved`; 0 / False
      without ``resolve``), and two verdicts:

      * ``ci_verdict`` — the report's one rule (verdicts.comparison): "a lower than
        b" / "a higher than b" when the paired interval of the relative change
        excludes 0, "no difference shown" when it does not, "not testable" when it
        is undefined;
      * ``verdict`` — the signed-rank test's reading, for information: "a lower than
        b (p_holm = 0.0012)" when Holm-significant, the direction that of
        mean_a − mean_b (the relative change printed beside it); where the ranks
        point the other way it says so instead of naming a direction; "no
        detectable difference (p_holm = 0.41)", with "; p_holm cannot go below …"
        when the family's floor is ≥ alpha; "not testable (…)" for a NaN p or
        interval.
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
            rc = (relative_change_resolved if resolve else relative_change)(
                xb, xa, n_boot=n_boot, seed=seed, ci=ci)
            ok = np.isfinite(xa) & np.isfinite(xb)
            row = dict(zip(within, gkey))
            row.update(
                a=a, b=b, metric=metric, match=match, n_pairs=w["n_pairs"],
                mean_a=rc["mean_y"], mean_b=rc["mean_x"],
                mean_diff=float(np.mean(xa[ok] - xb[ok])) if ok.any() else _NAN,
                rel_change=rc["estimate"], rel_ci_low=rc["ci_low"],
                rel_ci_high=rc["ci_high"], rel_ci_method=rc["ci_method"],
                rel_ci_label=rc["ci_label"], ci_level=ci, p=w["p"],
                test_method=w["method"], p_min=w["p_min"],
                effect_size=w["effect_size"], n_nonzero=w["n_effective"],
                rel_ci_n_boot=rc.get("ci_n_boot", 0), rel_ci_runs=rc.get("ci_runs", 0),
                rel_ci_low_unresolved=bool(rc.get("ci_low_unresolved", False)),
                rel_ci_high_unresolved=bool(rc.get("ci_high_unresolved", False)))
            row["ci_verdict"] = _verdicts.comparison(a, b, row_interval(row))
            results.append(row)

    # the family's floor: Holm multiplies its smallest p by the family size, and no test
    # goes below 2/2^n (n its non-zero differences), verdicts.holm_floor
    tested = [r["n_nonzero"] for r in results if math.isfinite(r["p"])]
    m, n_max = len(tested), max(tested, default=0)
    floor = _verdicts.holm_floor(n_max, m) if tested else _NAN
    for row, ph in zip(results, holm([r["p"] for r in results])):
        row["p_holm"] = float(ph)
        row["holm_floor"] = floor
        row["verdict"] = _verdict(row, alpha, m, n_max)
    return results


def row_interval(row: Mapping) -> dict:
    """A compare_paired row's relative change in relative_change's keys (verdicts)."""
    return {"estimate": row["rel_change"], "ci_low": row["rel_ci_low"],
            "ci_high": row["rel_ci_high"], "n_pairs": row["n_pairs"],
            "ci_low_unresolved": row.get("rel_ci_low_unresolved", False),
            "ci_high_unresolved": row.get("rel_ci_high_unresolved", False)}


def _verdict(row: dict, alpha: float, n_tests: int = 1, n_max: int = 0) -> str:
    """The signed-rank reading of a compare_paired row (see compare_paired); the Holm
    family has ``n_tests`` tests with at most ``n_max`` non-zero differences."""
    floor = _verdicts.holm_floor(n_max, n_tests) if n_tests else _NAN
    a, b, n = row["a"], row["b"], row["n_pairs"]
    ph = row["p_holm"]
    if n == 0:
        return _verdicts.not_testable(reason=f"no matched runs of {a} and {b}")
    if not math.isfinite(ph):
        return _verdicts.not_testable(reason=f"no p-value with {n} pairs")
    if math.isnan(row["rel_ci_low"]) or math.isnan(row["rel_ci_high"]):
        why = (f"relative change undefined: mean of {b} is 0" if row["mean_b"] == 0
               else f"no interval with {n} pair{'s' * (n != 1)}")
        return _verdicts.not_testable(reason=f"{why}; p_holm = {_fmt(ph)}")
    if ph < alpha:
        # the direction of mean_a - mean_b: the numerator of the relative change printed
        # beside it; the rank-biserial r says which way most ranked differences point
        diff, r = row["mean_diff"], row["effect_size"]
        word = "lower" if diff < 0 else "higher" if diff > 0 else None
        ranks = "lower" if r < 0 else "higher" if r > 0 else None
        if word is not None and word == ranks:
            return f"{a} {word} than {b} (p_holm = {_fmt(ph)})"
        means = (f"the mean of {a} is {word} ({100 * row['rel_change']:+.3g} %)" if word
                 else f"the means of {a} and {b} are equal")
        return (f"{a} and {b} differ by the signed-rank test (p_holm = {_fmt(ph)}), but "
                f"in no one direction: the ranks put {a} {ranks or 'level'} "
                f"(r = {row['effect_size']:+.2f}) while {means}")
    text = f"no detectable difference (p_holm = {_fmt(ph)})"
    if math.isfinite(floor) and floor >= alpha:
        text += (f"; p_holm cannot go below {_fmt(floor)} here ({n_tests} test"
                 f"{'s' * (n_tests != 1)} × 2/2^{n_max}, {n_max} the most non-zero "
                 f"differences of a test)")
    if row["n_nonzero"] == 0:
        text += f"; all {n} paired differences are zero"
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
    the paired differences favour the best; when p < alpha and they favour the
    runner-up, the verdict says that the runner-up is better on the paired test (the
    two readings disagree), never "indistinguishable".  Caveat: the two settings were
    chosen *because* they rank first and second, so the observed gap is biased
    upwards (winner's curse); with many settings and few seeds, treat a narrow
    win as tentative.

    Returns:
      dict with ``best`` and ``runner_up`` (``None`` with a single setting):
      ``{"params": {...}, "label", **describe(...)}`` — the mean with its
      interval across seeds (see :func:`describe`); ``n_pairs``, ``p``, ``test_method``,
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
    test = f"p = {_fmt(w['p'])}, {w['n_pairs']} pairs"
    if w["n_pairs"] == 0:
        tail = _verdicts.not_testable(reason=f"no matched runs of the runner-up "
                                             f"{runner['label']}")
    elif not math.isfinite(w["p"]):
        tail = _verdicts.not_testable(reason=f"no p-value against the runner-up "
                                             f"{runner['label']} ({w['n_pairs']} pairs)")
    elif beats:
        tail = f"beats runner-up {runner['label']} ({test})"
    elif w["p"] < alpha:
        # significant, but the paired differences favour the runner-up: the mean's
        # ranking and the signed-rank test disagree (a few large differences against
        # many small ones), so neither is "best" on both readings
        tail = (f"but the runner-up {runner['label']} is better on the paired signed-rank "
                f"test ({test}, r = {w['effect_size']:+.2f}): the ranking by mean and the "
                f"paired test disagree")
    else:
        tail = (f"does not beat runner-up {runner['label']} ({test}): no difference "
                f"detected at alpha = {alpha:g}")
    out["verdict"] = head + "; " + tail
    return out


__all__ = ["ENUMERATE_MAX_N", "EXACT_MAX_N", "best_setting", "compare_paired", "describe", "holm",
           "relative_change", "relative_change_resolved", "row_interval",
           "wilcoxon_signed_rank"]
