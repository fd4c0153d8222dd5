"""Sensors as plant components: encoders, payload rate gyro, measurement delay.

Written once against an array namespace (NumPy or ``jax.numpy``; see
:mod:`gimbal_jax.components.xp`).  Every function acts on per-joint ``(n,)``
arrays (scalars broadcast) and makes no Python decision on array values, so it
traces under ``jit``/``vmap``/``lax.scan``.  Random draws are the caller's
business: functions take standard-normal samples ``normals`` of the right shape.

Angles in rad, rates in rad/s, times in s.  Config values in degrees are
converted at the edge (:func:`gyro_params_from_config`).

Equations (numbers cited in the docstrings below)
-------------------------------------------------
(S1) counts    c = floor(θ_shaft · CPR/2π + ε),  ε = σ_c · N(0, 1)      [counts]
(S2) estimate  θ̂ = (c + ½) · 2π/CPR / N                                 [rad at the load]
(S3) an eccentric code wheel reads θ + e sin θ of its shaft angle θ (e rad)
     Mid-count reconstruction: for θ spread over a count the error is uniform in
     [−½, ½) count, mean 0 (``c · 2π/CPR`` would be biased by −½ count).
(S3) absolute single-turn encoder of B bits: CPR = 2^B, counts wrapped into the
     signed range [−CPR/2, CPR/2), so θ̂ ∈ [−π, π).
(G1) bias      b_{k+1} = b_k + RRW · √Δt · N(0, 1)                      [rate random walk]
(G2) input     u_k = ω_k + b_0 + b_k + ND · √(1/(2Δt)) · N(0, 1)
     ND is a one-sided noise density (rad/s/√Hz): white noise of PSD ND² up to
     the Nyquist frequency 1/(2Δt) has per-sample variance ND²/(2Δt).
(G3) filter    y_{k+1} = y_k + α (u_k − y_k),  α = 1 − exp(−2π f_c Δt)
     (exact discretisation of the first-order low-pass 1/(1 + s/(2π f_c)) with the
     input held over Δt; DC gain 1.)
(G4) output    r_k = clip(LSB · round(y_{k+1} / LSB), −FS, FS)   (round half to even)
(D1) delay     z_k = x_{k−d} (d whole samples; z_k = x_0 for k < d).

``xp`` is accepted by every function for a uniform signature; functions that are
pure arithmetic (``+ − × /``) do not need it.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

from .xp import resolve

__all__ = [
    "EncoderReading", "encoder_counts", "counts_to_angle", "motor_encoder",
    "absolute_encoder", "absolute_cpr",
    "GyroParams", "GyroState", "gyro_params", "gyro_params_from_config", "gyro_init",
    "gyro_step", "gyro_alpha", "gyro_white_sd",
    "delay_samples", "delay_init", "delay_pop", "delay_push", "delay_step",
]

TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------- encoders

class EncoderReading(NamedTuple):
    """counts: (n,) whole counts held in a float array (exact up to 2^24 in
    float32, 2^53 in float64); angle: (n,) rad, the load angle inferred (S2)."""

    counts: Any
    angle: Any


def encoder_counts(shaft_angle, counts_per_rev, noise_counts=0.0, normals=None, xp=None):
    """Quantise a shaft angle into counts, eq. (S1).

    shaft_angle (n,) rad on the shaft the encoder sits on; counts_per_rev (n,) or
    scalar = C·Q (cycles × quadrature edges, or 2^B); noise_counts (n,) or scalar,
    SD σ_c of additive count noise (counts); normals (n,) standard-normal draws
    (``None``: no noise).  Returns (n,) whole counts as floats (kept in the input
    dtype so 32-bit absolute encoders do not overflow an int32).
    """
    xp = resolve(xp, shaft_angle, counts_per_rev, noise_counts, normals)
    x = shaft_angle * (counts_per_rev / TWO_PI)
    if normals is not None:
        x = x + noise_counts * normals
    return xp.floor(x)


def eccentric_shaft(shaft_angle, eccentricity, xp=None):
    """What an eccentric code wheel reads of its shaft angle θ: θ + e sin θ, a
    once-per-revolution integral nonlinearity of amplitude e (rad), eq. (S3)."""
    xp = resolve(xp, shaft_angle, eccentricity)
    return shaft_angle + eccentricity * xp.sin(shaft_angle)


def counts_to_angle(counts, counts_per_rev, reduction=1.0, xp=None):
    """Mid-count reconstruction, eq. (S2): θ̂ = (c + ½)·2π/CPR / N.

    counts (n,); counts_per_rev (n,) or scalar; reduction (n,) or scalar, the gear
    ratio N between the encoder's shaft and the load (1 on the load side).
    Returns (n,) rad at the load.
    """
    return (counts + 0.5) * (TWO_PI / counts_per_rev) / reduction


def motor_encoder(motor_angle, counts_per_rev, gear_ratio, noise_counts=0.0, normals=None,
                  xp=None) -> EncoderReading:
    """Incremental encoder on the motor shaft, eqs. (S1)–(S2).

    motor_angle (n,) rad of the motor shaft since power-on (counting starts at
    0); counts_per_rev (n,) = C·Q per motor turn (E8P: 4096 × 4); gear_ratio (n,)
    N, motor turns per load turn; noise_counts / normals as
    :func:`encoder_counts`.  Returns counts and the load angle θ̂ = (c+½)·2π/(C·Q·N)
    — one count is N× finer at the load than at the motor, but the reading sees
    the motor side of the backlash.
    """
    xp = resolve(xp, motor_angle, counts_per_rev, gear_ratio, noise_counts, normals)
    c = encoder_counts(motor_angle, counts_per_rev, noise_counts, normals, xp)
    return EncoderReading(c, counts_to_angle(c, counts_per_rev, gear_ratio, xp))


def absolute_cpr(bits):
    """Counts per revolution of a B-bit absolute encoder, CPR = 2^B (S3).
    bits: int, or an array (returned as float)."""
    return 2.0 ** bits


def absolute_encoder(load_angle, bits, noise_counts=0.0, normals=None, xp=None
                     ) -> EncoderReading:
    """Single-turn absolute encoder of ``bits`` bits on the load, eqs. (S1)–(S3).

    load_angle (n,) rad (any number of turns); bits: int or (n,) B, CPR = 2^B;
    noise_counts / normals as :func:`encoder_counts`.  Counts are wrapped into
    [−CPR/2, CPR/2), so the reading θ̂ = (c+½)·2π/CPR lies in [−π, π) (a real
    absolute encoder cannot count turns: the joint limits of the gimbal stay
    inside ±180°).
    """
    xp = resolve(xp, load_angle, bits, noise_counts, normals)
    cpr = absolute_cpr(bits)
    c = encoder_counts(load_angle, cpr, noise_counts, normals, xp)
    half = 0.5 * cpr
    c = (c + half) - cpr * xp.floor((c + half) / cpr) - half  # wrap into [−CPR/2, CPR/2)
    return EncoderReading(c, counts_to_angle(c, cpr, 1.0, xp))


# --------------------------------------------------------------------------- rate gyro

class GyroParams(NamedTuple):
    """Per-axis gyro parameters, SI units, each (n,) (or scalars that broadcast).

    noise_density    ND, rad/s/√Hz, one-sided (G2)
    bias             b_0, rad/s: the constant bias *realisation* of this run
                     (drawn per seed by the caller, e.g. SD · N(0, 1))
    bias_random_walk RRW, rad/s/√s (G1)
    bandwidth_hz     f_c, Hz, first-order −3 dB bandwidth (G3)
    full_scale       FS, rad/s, output clip (G4)
    resolution       LSB, rad/s (G4)
    """

    noise_density: Any
    bias: Any
    bias_random_walk: Any
    bandwidth_hz: Any
    full_scale: Any
    resolution: Any


class GyroState(NamedTuple):
    """walk: (n,) rad/s, the random-walk part b_k of the bias (G1); filtered: (n,)
    rad/s, the low-pass state y_k (G3)."""

    walk: Any
    filtered: Any


def gyro_params(noise_density, bias, bias_random_walk, bandwidth_hz, full_scale, resolution,
                n=None, xp=None) -> GyroParams:
    """A :class:`GyroParams` of (n,) arrays from scalars or arrays (SI units).

    With ``n`` given every field is broadcast to shape (n,) in the namespace's
    default float dtype.
    """
    vals = (noise_density, bias, bias_random_walk, bandwidth_hz, full_scale, resolution)
    xp = resolve(xp, *vals)
    if n is not None:
        vals = tuple(xp.broadcast_to(xp.asarray(v, dtype=float), (n,)) for v in vals)
    return GyroParams(*vals)


def gyro_params_from_config(gyro_cfg, bias_normals, n, xp=None) -> GyroParams:
    """Gyro parameters from a ``hardware.gyro`` config section (degrees → rad).

    gyro_cfg: any object with the attributes of
    :class:`gimbal_jax.config.hardware.Gyro` (``noise_density_deg_s_rthz``,
    ``bias_deg_s`` (SD of the constant bias), ``bias_random_walk_deg_s_rts``,
    ``bandwidth_hz``, ``full_scale_deg_s``, ``resolution_deg_s``);
    bias_normals (n,) standard-normal draws of this seed for the constant bias,
    b_0 = bias_deg_s · π/180 · N(0, 1).  Returns (n,) fields.
    """
    xp = resolve(xp, bias_normals)
    d = math.pi / 180.0
    return gyro_params(gyro_cfg.noise_density_deg_s_rthz * d,
                       gyro_cfg.bias_deg_s * d * bias_normals,
                       gyro_cfg.bias_random_walk_deg_s_rts * d,
                       gyro_cfg.bandwidth_hz,
                       gyro_cfg.full_scale_deg_s * d,
                       gyro_cfg.resolution_deg_s * d, n=n, xp=xp)


def gyro_alpha(bandwidth_hz, dt, xp=None):
    """Filter gain α = 1 − exp(−2π f_c Δt) of eq. (G3) (exact for a held input);
    (n,) or scalar, in (0, 1)."""
    xp = resolve(xp, bandwidth_hz, dt)
    return -xp.expm1(-TWO_PI * bandwidth_hz * dt)


def gyro_white_sd(noise_density, dt, xp=None):
    """Per-sample SD of the white rate noise before the filter, ND·√(1/(2Δt)) (G2),
    rad/s for ND in rad/s/√Hz and samples every Δt s."""
    xp = resolve(xp, noise_density, dt)
    return noise_density * xp.sqrt(0.5 / dt)


def gyro_init(omega0, xp=None) -> GyroState:
    """Gyro state at t = 0: no random-walk bias yet (b_0 is in the params) and the
    filter settled on the initial true rate ``omega0`` (n,) rad/s (so a run that
    starts at rest does not see a filter transient)."""
    xp = resolve(xp, omega0)
    omega0 = xp.asarray(omega0)
    return GyroState(walk=xp.zeros_like(omega0), filtered=omega0 + 0.0)


def gyro_step(params: GyroParams, state: GyroState, omega_true, normals, dt, xp=None):
    """One gyro sample, eqs. (G1)–(G4).  Returns ``(new_state, reading)``.

    params: :class:`GyroParams`; state: :class:`GyroState`; omega_true (n,) rad/s,
    the payload's *inertial* rate about each gyro's sensitive axis (base motion
    included — the caller projects it); normals: a pair ``(w, r)`` (or a (2, n)
    array) of standard-normal draws, ``w`` for the white noise (G2), ``r`` for the
    bias random walk (G1); dt: sample period, s.  reading (n,) rad/s, quantised
    to the LSB and clipped to ±FS.

    The white noise enters before the low-pass, so the output noise density at
    low frequency equals ND (data sheets quote the density at the output of their
    own filter) and the filter removes the part above f_c.  A transport delay is
    added with the delay line (:func:`delay_step`), not here.
    """
    xp = resolve(xp, omega_true, normals, state, params)
    w, r = normals[0], normals[1]
    walk = state.walk + params.bias_random_walk * xp.sqrt(dt) * r                 # (G1)
    white = gyro_white_sd(params.noise_density, dt, xp) * w
    u = omega_true + params.bias + state.walk + white                              # (G2)
    y = state.filtered + gyro_alpha(params.bandwidth_hz, dt, xp) * (u - state.filtered)  # (G3)
    lsb = params.resolution
    reading = xp.clip(lsb * xp.round(y / lsb), -params.full_scale, params.full_scale)  # (G4)
    return GyroState(walk=walk, filtered=y), reading


# --------------------------------------------------------------------------- delay line

def delay_samples(delay_s: float, rate_hz: float) -> int:
    """The delay in whole samples, round(delay_s · rate_hz) (a Python int: it fixes
    a shape, so it is decided from config values, never from traced arrays)."""
    if not (delay_s >= 0 and rate_hz > 0):
        raise ValueError(f"expected delay_s >= 0 and rate_hz > 0, found {delay_s}, {rate_hz}")
    return int(round(delay_s * rate_hz))


def delay_init(d: int, x0, xp=None):
    """A delay line of ``d`` samples (eq. D1) filled with ``x0`` (n,): buffer (d, n),
    oldest sample first.  ``d = 0`` gives a (0, n) buffer: no delay."""
    xp = resolve(xp, x0)
    x0 = xp.asarray(x0)
    return xp.zeros((int(d),) + tuple(x0.shape), dtype=x0.dtype) + x0[None]


def delay_pop(buffer, x, xp=None):
    """The delayed output z_k = x_{k−d} for the current input ``x`` (n,), eq. (D1):
    the oldest buffered sample, or ``x`` itself when the buffer is empty (d = 0;
    a static shape test, not a value test)."""
    if buffer.shape[0] == 0:
        return x
    return buffer[0]


def delay_push(buffer, x, xp=None):
    """The buffer after pushing ``x`` (n,) and dropping the oldest sample; same
    shape (d, n) — static, so it runs as a ``lax.scan`` carry."""
    xp = resolve(xp, buffer, x)
    if buffer.shape[0] == 0:
        return buffer
    return xp.concatenate([buffer[1:], xp.asarray(x, dtype=buffer.dtype)[None]], axis=0)


def delay_step(buffer, x, xp=None):
    """Pop then push: returns ``(new_buffer, z)`` with z_k = x_{k−d}, eq. (D1)."""
    xp = resolve(xp, buffer, x)
    return delay_push(buffer, x, xp), delay_pop(buffer, x, xp)
