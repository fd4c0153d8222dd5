"""The linearised discrete closed loop of the stabilised controller, per joint, in JAX
(differentiable in the gains), and the design objective ``gimbal-jax tune`` minimises.

One model, not a second copy: the plant is the drive train of
:func:`gimbal_jax.analysis.stability.joint_plant` (teeth in contact; a direct drive
has no free play), discretised exactly (ZOH) in NumPy once per plant sample; the
controller is :func:`gimbal_jax.components.stabilised.stab_step` itself, called
with its limits at ±∞ and the Coulomb feed-forward off (the only non-linear
terms; the feed-forward reads the reference rate, outside the loop, and answers the
plant's Coulomb friction, which this model leaves out too); the gyro is eq. (G3) of components/sensors.py; the computation delay is
a ``d``-sample delay line on the voltage.  The loop's state map
z_{k+1} = Φ z_k + Γ u_k is then *exactly* linear and ``jax.jacfwd`` of one step
gives Φ and Γ.  State z = (i, θ, ω, q, q̇ | y | ∫e, ∫e_w, d̂, w₋, τ₋, r, ṙ | V buffer);
inputs u = (τ_d, n_g, n_e, q_r, q̇_r, q̈_r): load torque (N m), gyro white noise
(rad/s), encoder noise (rad) and the reference.

Design figures (each per joint and plant sample; rad unless noted):
  σ_S2     steady-state SD of q under S2's white torque (per-sample variance
           S_τ/(2Δt), eq. D1 of components/disturbances.py) plus the gyro's and
           encoder's noise: Σ = Φ Σ Φᵀ + Γ W Γᵀ (discrete Lyapunov, by doubling);
  a_S1     amplitude of q under S1's 0.05 N m at 0.5 Hz: |C (e^{jωΔt} I − Φ)⁻¹ Γ_τ|·0.05;
  a_track  amplitude of the tracking error r − q for the circular target's 20° at
           0.2 Hz with rate and acceleration feed-forward (r, jω r, −ω² r);
  t_step   ∫ e² dt / r² (s) after a reference step r without feed-forward:
           d₀ᵀ P d₀ Δt with P = Φᵀ P Φ + Cᵀ C, d₀ = −(I − Φ)⁻¹ Γ_r r;
  ρ        spectral radius of Φ;  σ_V the SD of the voltage under the same noise.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..analysis import stability as st
from ..compiled import cached
from ..components.disturbances import S1_AMPLITUDE_NM, S1_FREQUENCY_HZ, S2_PSD_NM2_PER_HZ
from ..components.stabilised import StabGains, StabState, stab_step

N_X = st.N_PLANT
I_Y = N_X
N_CTL = 7
N_U = 6
U_TAU, U_GYRO, U_ENC, U_R, U_RD, U_RDD = range(N_U)
TRACK_AMPLITUDE_RAD, TRACK_FREQUENCY_HZ = math.radians(20.0), 0.2  # circular target, ε


class JointPlant(NamedTuple):
    """Discretised drive train of one joint and plant sample: ad (5, 5); bd (5, 2)
    (voltage, load torque); constants (scalars) N, R, k_t, k_e."""

    ad: np.ndarray
    bd: np.ndarray
    N: float
    R: float
    kt: float
    ke: float


def plant_samples(params: dict, dt: float, load_inertia, spread: float = 0.2,
                  corners: bool = True) -> list[list[JointPlant]]:
    """Per joint, the nominal plant and (``corners``) the 8 corners of ±spread on
    rotor inertia, contact stiffness and load inertia.  params: plant_model_to_numpy."""
    out = []
    n = len(np.asarray(load_inertia))
    scales = [(1.0, 1.0, 1.0)]
    if corners and spread > 0:
        scales += [(a, b, c) for a in (1 - spread, 1 + spread) for b in (1 - spread, 1 + spread)
                   for c in (1 - spread, 1 + spread)]
    for j in range(n):
        rows = []
        for sj, sk, sl in scales:
            p = dict(params)
            p["rotor_inertia"] = np.asarray(params["rotor_inertia"], float) * sj
            p["backlash_stiffness"] = np.asarray(params["backlash_stiffness"], float) * sk
            a, b, _ = st.joint_plant(p, j, float(load_inertia[j]) * sl, "coupled")
            b_tau = np.zeros((N_X, 1))
            b_tau[st.I_QD, 0] = 1.0 / (float(load_inertia[j]) * sl)
            ad, bd = st.discretise(a, np.hstack([b, b_tau]), dt)
            g = lambda k: float(np.asarray(params[k], float).reshape(-1)[j]
                                if np.asarray(params[k]).size > 1 else params[k])
            rows.append(JointPlant(ad, bd, g("gear_ratio"), g("resistance"),
                                   g("torque_constant"), g("back_emf")))
        out.append(rows)
    return out


def _linear_gains(g: StabGains) -> StabGains:
    inf = jnp.inf
    return g._replace(coulomb_n=0.0 * g.coulomb_n, omega_max=inf + 0.0 * g.omega_max,
                      accel_max=inf + 0.0 * g.accel_max, v_max=inf + 0.0 * g.v_max)


def loop_step(g: StabGains, plant: JointPlant, alpha_gyro, dt: float, delay: int, z, u,
              gyro_delay: int = 0, v_ext=None):
    """One control period of the linear loop of one joint.  g: scalar gains.

    Returns (z_next, V): V the voltage the loop applies this period (the head of the
    computation-delay line, or the controller's output without delay).  ``v_ext``
    (scalar) breaks the loop at the motor voltage: the plant is driven by ``v_ext``
    instead, and V is still what the controller would have applied (the open loop of
    analysis/margins.py's sine sweep, eq. M1).  ``gyro_delay``: whole samples of
    data age on the gyro reading (components/sensors.py eq. D1), after its filter."""
    x, y_prev = z[:N_X], z[I_Y]
    c0 = I_Y + 1
    s = StabState(*(z[c0 + i] for i in range(N_CTL)))
    vbuf = z[c0 + N_CTL:c0 + N_CTL + delay]
    gbuf = z[c0 + N_CTL + delay:]
    y = y_prev + alpha_gyro * (x[st.I_QD] + u[U_GYRO] - y_prev)           # (G3)
    y_read = gbuf[0] if gyro_delay else y                                   # (D1)
    v, s2, _ = stab_step(_linear_gains(g), s, x[st.I_Q] + u[U_ENC], y_read, u[U_R], u[U_RD],
                         u[U_RDD], 0.0, dt, plant.N, plant.R, plant.kt, plant.ke, jnp)
    if delay:
        v_out, vbuf = vbuf[0], jnp.concatenate([vbuf[1:], v[None]])
    else:
        v_out = v
    if gyro_delay:
        gbuf = jnp.concatenate([gbuf[1:], y[None]])
    v_app = v_out if v_ext is None else v_ext
    x2 = jnp.asarray(plant.ad) @ x + jnp.asarray(plant.bd) @ jnp.stack([v_app, u[U_TAU]])
    return jnp.concatenate([x2, y[None], jnp.stack(list(s2)), vbuf, gbuf]), v_out


def n_states(delay: int, gyro_delay: int = 0) -> int:
    return N_X + 1 + N_CTL + delay + gyro_delay


def _program(name: str, fn):
    """``fn`` jitted on (dt, delay, gyro_delay), held in the one cache of programs
    (compiled.py).  Called outside a trace (the margins of ``gimbal-jax tune``'s result,
    design.config_margins, the tests) the jacfwd would otherwise run op by op, one XLA
    compile per primitive (~270 for the two functions below, ~10 s); inside a jit or a
    gradient the call is inlined as before."""
    return cached(("tune.linear", name),
                  lambda: jax.jit(fn, static_argnames=("dt", "delay", "gyro_delay")))


def matrices(g: StabGains, plant: JointPlant, alpha_gyro, dt: float, delay: int,
             gyro_delay: int = 0):
    """(Φ, Γ, K_v, D_v): z_{k+1} = Φ z + Γ u, V = K_v z + D_v u (exact: the map is linear)."""
    return _program("matrices", _matrices)(g, plant, alpha_gyro, dt=dt, delay=delay,
                                           gyro_delay=gyro_delay)


def _matrices(g, plant, alpha_gyro, dt, delay, gyro_delay):
    nz = n_states(delay, gyro_delay)
    z0, u0 = jnp.zeros(nz), jnp.zeros(N_U)
    f = lambda z, u: loop_step(g, plant, alpha_gyro, dt, delay, z, u, gyro_delay)
    (phi, gam), (kv, dv) = jax.jacfwd(f, argnums=(0, 1))(z0, u0)
    return phi, gam, kv, dv


def open_loop(g: StabGains, plant: JointPlant, alpha_gyro, dt: float, delay: int,
              gyro_delay: int = 0):
    """(A, B, C, D) of the loop broken at the motor voltage: z_{k+1} = A z + B v_a,
    v_c = C z + D v_a (v_a applied, v_c what the controller would apply).  The loop
    transfer in the negative-feedback convention of analysis/margins.py (eq. M1) is
    L(z) = −(C (zI − A)⁻¹ B + D); closing v_a = v_c gives :func:`matrices`' Φ."""
    return _program("open_loop", _open_loop)(g, plant, alpha_gyro, dt=dt, delay=delay,
                                             gyro_delay=gyro_delay)


def _open_loop(g, plant, alpha_gyro, dt, delay, gyro_delay):
    nz = n_states(delay, gyro_delay)
    z0, u0 = jnp.zeros(nz), jnp.zeros(N_U)
    f = lambda z, v: loop_step(g, plant, alpha_gyro, dt, delay, z, u0, gyro_delay, v)
    (a, b), (c, d) = jax.jacfwd(f, argnums=(0, 1))(z0, jnp.zeros(()))
    return a, b, c, d


def loop_response(a, b, c, d, freq_hz, dt: float):
    """L (complex, freq_hz's shape) of an open loop (:func:`open_loop`) at z = e^{j2πfΔt}."""
    nz = a.shape[0]
    zc = jnp.exp(1j * 2.0 * math.pi * jnp.asarray(freq_hz) * dt)
    ctype = jnp.result_type(a.dtype, jnp.complex64)
    m = zc[:, None, None] * jnp.eye(nz, dtype=ctype) - a.astype(ctype)[None]
    bc, cc = b.astype(ctype), c.astype(ctype)
    # one frequency at a time (lax.map): the batched complex solve, vmapped over plant
    # samples under a gradient, has deadlocked XLA's multi-threaded CPU runtime
    h = jax.lax.map(lambda mi: cc @ jnp.linalg.solve(mi, bc), m) + d
    return -h


def disk_margin(L):
    """The symmetric disk margin α of a loop L (eq. M2; Seiler, Packard & Gahinet, "An
    introduction to disk margins", IEEE Control Systems 40(5), 2020): the loop stays
    stable for any simultaneous gain and phase change at the break inside the disk of
    radius α, α = min_ω 2|1 + L| / |1 − L|.  α guarantees the classical margins
    GM ≥ 20 log10((2 + α)/(2 − α)) dB and PM ≥ 2 arctan(α/2)."""
    return jnp.min(2.0 * jnp.abs(1.0 + L) / jnp.abs(1.0 - L))


def disk_required(gain_margin_db: float, phase_margin_deg: float) -> float:
    """The smallest α (:func:`disk_margin`) that guarantees both classical margins."""
    gm = 10.0 ** (gain_margin_db / 20.0)
    return max(2.0 * (gm - 1.0) / (gm + 1.0), 2.0 * math.tan(math.radians(phase_margin_deg) / 2))


def margin_frequencies(dt: float, f_min_hz: float, n: int) -> np.ndarray:
    """The design grid of the margins: n log-spaced frequencies from f_min to 0.98 Nyquist."""
    return np.geomspace(f_min_hz, 0.98 * 0.5 / dt, n)


def dlyap(a, q, iterations: int = 24):
    """X = A X Aᵀ + Q by doubling (Smith): exact after 2^iterations terms when ρ(A) < 1
    (for ρ ≥ 1 the sum grows without bound: callers scale A below 1 first)."""
    def body(carry, _):
        ak, xk = carry
        return (ak @ ak, xk + ak @ xk @ ak.T), None
    (_, x), _ = jax.lax.scan(body, (a, q), None, length=iterations)
    return x


class Figures(NamedTuple):
    sigma_s2: jnp.ndarray
    amp_s1: jnp.ndarray
    amp_track: jnp.ndarray
    t_step: jnp.ndarray
    rho: jnp.ndarray
    sigma_v: jnp.ndarray
    disk: jnp.ndarray       #: symmetric disk margin α at the motor voltage (eq. M2); NaN: no grid
    rho_delay: jnp.ndarray  #: ρ of the loop with ``extra_delay`` more periods on the voltage


I_DHAT = I_Y + 3   # the observer's state d̂

#: ρ the variance sums are computed at when the loop is not stable (its own ρ ≥ 1): the
#: figures stay finite (large) and the ρ penalty of the loss brings the loop back
RHO_CAP = 0.9999


def _drop_observer(phi, *rest):
    keep = np.array([i for i in range(phi.shape[0]) if i != I_DHAT])
    return (phi[np.ix_(keep, keep)],) + tuple(r[keep] for r in rest)


def _rho(phi):
    return jnp.max(jnp.abs(jnp.linalg.eigvals(phi)))


def figures(g: StabGains, plant: JointPlant, alpha_gyro, dt: float, delay: int,
            noise_sd, observer: bool = True, gyro_delay: int = 0, margin_freqs=None,
            extra_delay: int = 0) -> Figures:
    """Design figures of one joint/plant; noise_sd = (gyro white SD rad/s, encoder SD rad).

    observer (static): False when the disturbance observer is off (f_dob = 0): its
    state d̂ then stays 0 — an exactly marginal, decoupled mode (eigenvalue 1) that
    is removed before the analysis (it would otherwise read as ρ = 1).
    margin_freqs (Hz, static NumPy array): the grid of the disk margin (NaN without);
    extra_delay (static): the periods of delay added for ``rho_delay`` (0: ρ itself)."""
    phi, gam, kv, dv = matrices(g, plant, alpha_gyro, dt, delay, gyro_delay)
    if not observer:
        phi, gam, kv = _drop_observer(phi, gam, kv)
    nz = phi.shape[0]
    if extra_delay:
        phi_d = matrices(g, plant, alpha_gyro, dt, delay + extra_delay, gyro_delay)[0]
        phi_d = _drop_observer(phi_d)[0] if not observer else phi_d
        # one eigenvalue call for both loops (Φ padded with zero rows: zero eigenvalues):
        # two LAPACK eigenvalue calls in one vmapped gradient have hung XLA's CPU runtime
        pad = phi_d.shape[0] - nz
        both = jnp.stack([jnp.pad(phi, ((0, pad), (0, pad))), phi_d])
        rho, rho_delay = jnp.max(jnp.abs(jnp.linalg.eigvals(both)), axis=-1)
    else:
        rho = rho_delay = _rho(phi)
    # a loop with ρ ≥ 1 has no stationary variance: the sums run on Φ scaled to RHO_CAP
    phi_s = phi * jnp.minimum(1.0, RHO_CAP / jax.lax.stop_gradient(rho))
    sd_tau = math.sqrt(S2_PSD_NM2_PER_HZ / (2.0 * dt))
    w = jnp.array([sd_tau, noise_sd[0], noise_sd[1]]) ** 2
    gn = gam[:, :3]
    sig = dlyap(phi_s, (gn * w) @ gn.T)
    c = jnp.zeros(nz).at[st.I_Q].set(1.0)
    sigma_q = jnp.sqrt(jnp.maximum(sig[st.I_Q, st.I_Q], 0.0))
    sigma_v = jnp.sqrt(jnp.maximum(kv @ sig @ kv + jnp.sum(dv[:3] ** 2 * w), 0.0))

    def resp(freq_hz, u_vec):
        zc = jnp.exp(1j * 2.0 * math.pi * freq_hz * dt)
        m = zc * jnp.eye(nz) - phi.astype(jnp.complex64)
        return jnp.linalg.solve(m, gam.astype(jnp.complex64) @ u_vec)

    u1 = jnp.zeros(N_U, jnp.complex64).at[U_TAU].set(S1_AMPLITUDE_NM)
    amp_s1 = jnp.abs(resp(S1_FREQUENCY_HZ, u1)[st.I_Q])
    wt = 2.0 * math.pi * TRACK_FREQUENCY_HZ
    ut = jnp.zeros(N_U, jnp.complex64).at[U_R].set(1.0).at[U_RD].set(1j * wt).at[U_RDD].set(-wt * wt)
    amp_track = jnp.abs(1.0 - resp(TRACK_FREQUENCY_HZ, ut)[st.I_Q]) * TRACK_AMPLITUDE_RAD
    z_ss = jnp.linalg.solve(jnp.eye(nz) - phi, gam[:, U_R])
    p = dlyap(phi_s.T, jnp.outer(c, c))
    t_step = (z_ss @ p @ z_ss) * dt
    if margin_freqs is None:
        disk = jnp.full((), jnp.nan, phi.dtype)
    else:
        a, b, cc, d = open_loop(g, plant, alpha_gyro, dt, delay, gyro_delay)
        if not observer:
            a, b, cc = _drop_observer(a, b, cc)
        disk = disk_margin(loop_response(a, b, cc, d, np.asarray(margin_freqs), dt))
    return Figures(sigma_q, amp_s1, amp_track, t_step, rho, sigma_v, disk, rho_delay)


def classical_margins(g: StabGains, plant: JointPlant, alpha_gyro, dt: float, delay: int,
                      gyro_delay: int = 0, observer: bool = True, n_freq: int = 4000,
                      f_min_hz: float = 1.0) -> dict:
    """The linear model's margins at the motor voltage, NumPy floats: the classical gain
    crossover, phase margin, gain margin and delay margin of analysis/margins.py's rule
    (the same function reads the sine sweep, eq. M1) on a fine log grid, and the disk
    margin α (eq. M2).  g: scalar gains of one joint."""
    from ..analysis.margins import margins_from_response
    a, b, c, d = open_loop(g, plant, alpha_gyro, dt, delay, gyro_delay)
    if not observer:
        a, b, c = _drop_observer(a, b, c)
    f = margin_frequencies(dt, f_min_hz, n_freq)
    L = np.asarray(loop_response(a, b, c, d, f, dt), complex)
    out = margins_from_response(f, L)
    out["disk_margin"] = float(np.min(2.0 * np.abs(1.0 + L) / np.abs(1.0 - L)))
    return out
