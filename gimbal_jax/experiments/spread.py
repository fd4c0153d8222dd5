"""The spread of a sample: an interval of its standard deviation (issue 29, the paper's
SD claims), deterministic so that no verdict depends on a resampling seed.  No JAX."""
from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

from .stats import _as_1d, _check_ci

_NAN = float("nan")
_NORMAL = NormalDist()

#: measured coverage (%) of sd_interval's nominal 95 % interval: n → (normal, lognormal)
SD_COVERAGE = {11: (95.7, 90.4), 36: (94.3, 88.6)}


def sd_interval(x, ci: float = 0.95) -> dict:
    """Interval of a standard deviation that does not assume normal data: Bonett's
    (2006) kurtosis-adjusted log interval of σ², deterministic (no resampling).

    With s² the sample variance (ddof = 1), m the mean trimmed by 1/(2√(n−4)) of each
    tail, γ = n Σ(xᵢ−m)⁴ / (Σ(xᵢ−x̄)²)² the kurtosis estimate, z the normal quantile
    and c = n/(n−z):  σ² ∈ exp(ln(c s²) ± z c √((γ − (n−3)/n)/(n−1))); the square
    roots bound σ.  Measured coverage of the nominal 95 % interval
    (tests/test_claims.py checks it; :data:`SD_COVERAGE`):
    normal 95.7 % at n = 11, 94.3 % at n = 36; lognormal (σ_log = 0.5) 90.4 % and
    88.6 % (20,000 samples each) — less for skewed data, so the reports print it.

    Args:
      x: (n,) values; non-finite ones are dropped.
    Returns:
      dict with ``n``, ``sd``, ``ci_low``, ``ci_high`` (NaN for n < 5), ``ci_method``.
    """
    ci = _check_ci(ci)
    a = _as_1d(x, "x")
    a = a[np.isfinite(a)]
    n = int(a.size)
    out = {"n": n, "sd": _NAN, "ci_low": _NAN, "ci_high": _NAN,
           "ci_method": "Bonett 2006 (kurtosis-adjusted log interval of the variance)"}
    if n >= 2:
        out["sd"] = float(a.std(ddof=1))
    if n < 5:
        return out
    s2 = float(a.var(ddof=1))
    if s2 == 0.0:
        out.update(ci_low=0.0, ci_high=0.0)
        return out
    z = _NORMAL.inv_cdf(0.5 + ci / 2.0)
    trim = 1.0 / (2.0 * math.sqrt(n - 4))
    k = int(math.floor(trim * n))
    srt = np.sort(a)
    m = float(srt[k:n - k].mean()) if n - 2 * k > 0 else float(a.mean())
    dev2 = float(((a - a.mean()) ** 2).sum())
    gamma = n * float(((a - m) ** 4).sum()) / dev2 ** 2
    c = n / (n - z)
    se = c * math.sqrt(max(gamma - (n - 3.0) / n, 0.0) / (n - 1.0))
    centre = math.log(c * s2)
    out.update(ci_low=math.sqrt(math.exp(centre - z * se)),
               ci_high=math.sqrt(math.exp(centre + z * se)))
    return out


__all__ = ["SD_COVERAGE", "sd_interval"]
