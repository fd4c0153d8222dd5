"""Motion of the platform the gimbal is mounted on, once for NumPy and ``jax.numpy``.

The base's angular rate ω_b(t) (rad/s) and linear acceleration a_b(t) (m/s²), both in
base axes, are sums of sinusoids, per base axis c and component k:

    ω_b,c(t) = Σ_k A_ck sin(2π f_ck t + φ_ck),   ω̇_b,c(t) = Σ_k 2π f_ck A_ck cos(…)   (B1)

which is evaluable at any time (the plant's sub-step midpoints) and at any control rate.
A single sinusoid (config ``base_motion: sinusoid``, the ``base`` scenario) is K = 1.

Stochastic profiles are one-sided power spectral densities S(f), given as tables and
interpolated log-log; one case's sample is the random-phase spectral representation
(Shinozuka & Jan, J. Sound Vib. 25(1), 1972): the table's range [f_lo, f_hi] is cut
into K log-spaced bands; band k (width Δf_k, geometric centre f_c) contributes one
sinusoid at a frequency drawn uniformly in the log of the band, with amplitude and phase

    A_k = √(2 S(f_c) Δf_k),   φ_k ~ U[0, 2π)                                      (B2)

so that the variance Σ A_k²/2 = Σ S(f_c) Δf_k ≈ ∫ S df (the midpoint rule on the
bands; tests/test_base_motion.py checks it against the exact integral of the log-log
table), and the process tends to a Gaussian as K grows (central limit).  Draws come from the case's hash stream (components/rng.py),
so NumPy and JAX give the same sample.  Linear acceleration acts on the payload through
its mass imbalance: in the base frame the bodies feel the effective gravity
g_eff = R_bᵀ g − a_b (model/plant.py).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import rng
from .xp import resolve

__all__ = ["BaseArrays", "Profile", "accel", "band_arrays", "band_variance", "rate",
           "profile_arrays", "realise", "sinusoid", "still", "COMPONENTS", "RATE_STREAM", "ACCEL_STREAM"]

#: sinusoids per base axis (B2): 32 bands over the profile's range (≈ 9 per decade over
#: 3.5 decades); every config's base motion has this many (a sinusoid pads with zeros), so
#: cases of different profiles share one compiled program
COMPONENTS = 32
#: hash-RNG streams of the per-case draws (frequency inside the band, phase)
RATE_STREAM, ACCEL_STREAM = 1 << 24, (1 << 24) + 8


class BaseArrays(NamedTuple):
    """A base motion as the plant holds it (B1, B2): each (3, K), base axes x, y, z.

    rate_amp (rad/s); rate_freq (Hz: a sinusoid's frequency, or a band's lower edge);
    rate_band (–: the band's upper/lower edge ratio, 1 for a fixed frequency);
    rate_phase (rad: 0 until a case draws it, :func:`realise`); accel_* likewise for
    the linear acceleration (m/s²); random () 1.0 where the case draws frequencies and
    phases from its seed (a PSD profile), 0.0 for a deterministic sinusoid."""

    rate_amp: np.ndarray
    rate_freq: np.ndarray
    rate_band: np.ndarray
    rate_phase: np.ndarray
    accel_amp: np.ndarray
    accel_freq: np.ndarray
    accel_band: np.ndarray
    accel_phase: np.ndarray
    random: np.ndarray


class Profile(NamedTuple):
    """A base-motion PSD profile (gimbal_jax/data/base_profiles/*.yaml, config/base_profile.py).

    rate_f (m,) Hz, rate_psd (3, m) (rad/s)²/Hz one-sided per base axis; accel_f (p,)
    Hz, accel_psd (3, p) (m/s²)²/Hz; either may be empty (no such motion)."""

    name: str
    rate_f: np.ndarray
    rate_psd: np.ndarray
    accel_f: np.ndarray
    accel_psd: np.ndarray


def _sum_sines(amp, freq, phase, t, xp):
    """(Σ_k A sin(2πft + φ), Σ_k 2πf A cos(2πft + φ)) per axis: (3,) each, (B1).
    Accepts (3,) arrays as K = 1."""
    w = 2.0 * math.pi * freq
    arg = w * t + phase
    s, c = amp * xp.sin(arg), amp * w * xp.cos(arg)
    if xp.ndim(amp) == 2:
        s, c = xp.sum(s, axis=-1), xp.sum(c, axis=-1)
    return s, c


def rate(amp, freq, phase, t, xp=None):
    """(ω_b, ω̇_b): (3,) rad/s and rad/s², base axes, at t (s), (B1)."""
    xp = resolve(xp, amp, t)
    return _sum_sines(amp, freq, phase, t, xp)


def accel(amp, freq, phase, t, xp=None):
    """a_b (3,) m/s², base axes, at t (s), (B1)."""
    xp = resolve(xp, amp, t)
    return _sum_sines(amp, freq, phase, t, xp)[0]


def still(k: int = COMPONENTS) -> BaseArrays:
    """A base at rest, K = k components (every amplitude 0)."""
    z, one = (lambda: np.zeros((3, k))), (lambda: np.ones((3, k)))   # distinct arrays
    return BaseArrays(z(), one(), one(), z(), z(), one(), one(), z(), np.array(0.0))


def sinusoid(amplitude_rad_s, frequency_hz, k: int = COMPONENTS) -> BaseArrays:
    """ω_b,c = A_c sin(2π f_c t) (the config's ``sinusoid`` and the ``base`` scenario),
    padded with zero-amplitude components to K = k."""
    out = still(k)
    out.rate_amp[:, 0] = np.asarray(amplitude_rad_s, float)
    out.rate_freq[:, 0] = np.asarray(frequency_hz, float)
    return out


def _loglog(f, f_tab, s_tab):
    """S(f) interpolated log-log in the table (f_tab increasing, s_tab ≥ 0; 0 outside)."""
    f = np.asarray(f, float)
    pos = np.maximum(s_tab, 1e-300)
    out = np.exp(np.interp(np.log(f), np.log(f_tab), np.log(pos)))
    out[(f < f_tab[0] * (1 - 1e-12)) | (f > f_tab[-1] * (1 + 1e-12))] = 0.0
    return np.where(out < 1e-290, 0.0, out)


def _edges(f_tab, k):
    """K log-spaced band edges over the table's range: (k + 1,) Hz."""
    return np.geomspace(f_tab[0], f_tab[-1], k + 1)


def band_arrays(f_tab, s_tab, k: int = COMPONENTS):
    """(amp, f_lo, band) (3, k) of (B2) for a PSD table (3, m) over frequencies (m,):
    band k's power S(f_c) Δf at its geometric centre f_c, as an amplitude √(2 S Δf)."""
    f_tab, s_tab = np.asarray(f_tab, float), np.asarray(s_tab, float)
    if f_tab.size == 0:
        return np.zeros((3, k)), np.ones((3, k)), np.ones((3, k))
    e = _edges(f_tab, k)
    centre, width = np.sqrt(e[:-1] * e[1:]), np.diff(e)
    amp = np.stack([np.sqrt(2.0 * _loglog(centre, f_tab, s) * width) for s in s_tab])
    lo = np.broadcast_to(e[:-1], (3, k)).copy()
    return amp, lo, np.broadcast_to(e[1:] / e[:-1], (3, k)).copy()


def band_variance(f_tab, s_tab, k: int = COMPONENTS) -> np.ndarray:
    """Σ_k S(f_k) Δf_k (3,): the variance of the synthesised process per axis, the (B2)
    estimate of ∫ S df of a table (3, m)."""
    amp = band_arrays(f_tab, s_tab, k)[0]
    return np.sum(amp ** 2 / 2.0, axis=-1)


def profile_arrays(profile: Profile, k: int = COMPONENTS) -> BaseArrays:
    """A profile's band arrays (B2), phases still 0 (:func:`realise` draws them)."""
    ra, rf, rb = band_arrays(profile.rate_f, profile.rate_psd, k)
    aa, af, ab = band_arrays(profile.accel_f, profile.accel_psd, k)
    z = np.zeros((3, k))
    return BaseArrays(ra, rf, rb, z, aa, af, ab, z.copy(), np.array(1.0))


def realise(f_lo, band, random, seed, stream, xp=None):
    """(freq, phase) (3, K) of one case (B2): the frequency uniform in the log of its band
    f_lo·band^u₁ and the phase 2π u₂, from the seed's hash stream; ``random`` 0 gives
    the band's lower edge and phase 0 (a deterministic sinusoid)."""
    xp = resolve(xp, f_lo, seed)
    ft = xp.asarray(f_lo).dtype
    u = rng.uniform(seed, stream, (2,) + tuple(xp.shape(f_lo)), ft, xp)
    return f_lo * band ** (random * u[0]), (2.0 * math.pi) * random * u[1]
