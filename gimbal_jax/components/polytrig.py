"""sin and cos together as polynomials, once for NumPy and ``jax.numpy``.

Why: XLA on CPU calls scalar libm for ``sin`` and ``cos`` (about 19 ns per
element each here, against ~0.5 ns for a multiply), so in the DE population
objective — two sines and two cosines per evaluation — they were most of the
cost.  Written as multiplies, adds and one ``round``, they vectorise and fuse
into the population loop: DE 1.3× faster (``gimbal-jax bench ik``).  Used by
``geometry.pointing_error_soa`` (the population path of DE, PSO, GA and the
evaluation floor); every other path keeps ``jnp.sin``/``jnp.cos``.  (The same
treatment of the objective's ``atan2`` — half-angle steps and an atan series —
was measured slower: its square roots and divides cost more than libm's call.)

Accuracy (tests/test_polytrig.py, against NumPy in float64): an absolute error
within one ulp of 1.0 in the input dtype for |x| ≤ 1e3 rad (joint limits are a
few rad), and near the zeros of sin and cos within 16 ulps of the value for
|x| ≤ 20 rad.  The reduction is
the three-part Cody–Waite split of π/2, exact for |x| < 6e3 rad in float32 and
1.6e6 rad in float64; beyond, the error grows with |x|.  Non-finite input gives
NaN, as libm does.

The series are Taylor's, with exact coefficients 1/k!; the number of terms is
chosen per dtype so that the truncation error stays below half an ulp on the
reduced interval.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from .xp import resolve

__all__ = ["sincos"]

# π/2 = p1 + p2 + p3 (Cody & Waite, 1980): p1 and p2 carry few enough mantissa bits
# that k·p1 and k·p2 are exact — for |k| < 2²⁰ in float64 (33-bit parts), |k| < 2¹²
# in float32 (12-bit parts) — so x − k·p1 − k·p2 loses nothing; p3 is the rest.
_HALF_PI = math.pi / 2


def _split(bits: int):
    """π/2 as three float64 parts, the first two rounded to ``bits`` mantissa bits."""
    def chop(v):
        m, e = math.frexp(v)
        return math.ldexp(math.floor(m * 2.0 ** bits) / 2.0 ** bits, e)
    p1 = chop(_HALF_PI)
    half_pi = Fraction("1.57079632679489661923132169163975144209858469968755291048747")
    p2 = chop(float(half_pi - Fraction(p1)))
    p3 = float(half_pi - Fraction(p1) - Fraction(p2))
    return p1, p2, p3


_SPLIT = {np.dtype(np.float64): _split(33), np.dtype(np.float32): _split(12)}
# Taylor terms (sin to x^(2·n−1), cos to x^(2·n−2)) on |r| ≤ π/4: truncation < ulp/2
# (float32: the first omitted cos term, r¹²/12! ≈ 1e-10; float64: r¹⁸/18! ≈ 2e-18)
_SINCOS_TERMS = {np.dtype(np.float64): 9, np.dtype(np.float32): 6}
# sin r = r Σ (−z)^j/(2j+1)!,  cos r = Σ (−z)^j/(2j)!,  z = r²  (coefficients low → high)
_SIN_COEFFS = {dt: [(-1) ** j / math.factorial(2 * j + 1) for j in range(n)]
               for dt, n in _SINCOS_TERMS.items()}
_COS_COEFFS = {dt: [(-1) ** j / math.factorial(2 * j) for j in range(n)]
               for dt, n in _SINCOS_TERMS.items()}


def _float_dtype(x):
    dt = np.dtype(getattr(x, "dtype", np.float64))
    if dt not in _SPLIT:
        raise TypeError(f"polytrig: expected float32 or float64 input, got {dt}")
    return dt


def _poly(z, coeffs, xp):
    """Σ coeffs[k] z^k by Horner's rule (coeffs low → high)."""
    acc = xp.asarray(coeffs[-1], dtype=z.dtype)
    for c in coeffs[-2::-1]:
        acc = acc * z + xp.asarray(c, dtype=z.dtype)
    return acc


def sincos(x, xp=None):
    """(sin x, cos x) for x (any shape) rad, float32 or float64."""
    xp = resolve(xp, x)
    x = xp.asarray(x)
    dt = _float_dtype(x)
    p1, p2, p3 = (xp.asarray(p, dtype=dt) for p in _SPLIT[dt])
    bad = ~xp.isfinite(x)
    with np.errstate(invalid="ignore"):  # a non-finite x: NaN, masked at the end
        k = xp.round(x * xp.asarray(1.0 / _HALF_PI, dtype=dt))
        r = ((x - k * p1) - k * p2) - k * p3          # r ∈ [−π/4, π/4] (Cody–Waite)
        q = xp.where(bad, xp.zeros_like(k), k).astype(xp.int32) & 3  # quadrant, mod 4
    z = r * r
    s = r * _poly(z, _SIN_COEFFS[dt], xp)
    c = _poly(z, _COS_COEFFS[dt], xp)
    # x = r + q·π/2:  sin x = (s, c, −s, −c)[q],  cos x = (c, −s, −c, s)[q]
    swap = (q & 1) == 1
    sin_x = xp.where(swap, c, s)
    cos_x = xp.where(swap, s, c)
    sin_x = xp.where(q >= 2, -sin_x, sin_x)
    cos_x = xp.where((q == 1) | (q == 2), -cos_x, cos_x)
    nan = xp.asarray(np.nan, dtype=dt)
    return xp.where(bad, nan, sin_x), xp.where(bad, nan, cos_x)
