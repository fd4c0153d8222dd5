"""The linearised discrete closed loop of the stabilised controller, per joint, in JAX
(differentiable in the gains), and the design objective ``gimbal-jax tune`` minimises.

One model, not a second copy: the plant is the drive train of
:func:`gimbal_jax.analysis.stability.joint_plant` (teeth in contact; a direct drive
has no free play), discretised exactly (ZOH) in NumPy once per plant sample; the
controller is :func:`gimbal_jax.components.stabilised.stab_step` itself, called
with its limits at ±∞ and the Coulomb feed-forward off (the only non-linear
terms); the gyro is eq. (G3) of components/sensors.py; the computation delay is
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


def loop_step(g: StabGains, plant: JointPlant, alpha_gyro, dt: float, delay: int, z, u):
    """One control period of the linear loop of one joint: (z_next, V).  g: scalar gains."""
    x, y_prev = z[:N_X], z[I_Y]
    c0 = I_Y + 1
    s = StabState(*(z[c0 + i] for i in range(N_CTL)))
    vbuf = z[c0 + N_CTL:]
    y = y_prev + alpha_gyro * (x[st.I_QD] + u[U_GYRO] - y_prev)           # (G3)
    v, s2, _ = stab_step(_linear_gains(g), s, x[st.I_Q] + u[U_ENC], y, u[U_R], u[U_RD],
                         u[U_RDD], 0.0, dt, plant.N, plant.R, plant.kt, plant.ke, jnp)
    if delay:
        v_app, vbuf = vbuf[0], jnp.concatenate([vbuf[1:], v[None]])
    else:
        v_app = v
    x2 = jnp.asarray(plant.ad) @ x + jnp.asarray(plant.bd) @ jnp.stack([v_app, u[U_TAU]])
    return jnp.concatenate([x2, y[None], jnp.stack(list(s2)), vbuf]), v


def n_states(delay: int) -> int:
    return N_X + 1 + N_CTL + delay


def matrices(g: StabGains, plant: JointPlant, alpha_gyro, dt: float, delay: int):
    """(Φ, Γ, K_v, D_v): z_{k+1} = Φ z + Γ u, V = K_v z + D_v u (exact: the map is linear)."""
    nz = n_states(delay)
    z0, u0 = jnp.zeros(nz), jnp.zeros(N_U)
    f = lambda z, u: loop_step(g, plant, alpha_gyro, dt, delay, z, u)
    (phi, gam), (kv, dv) = jax.jacfwd(f, argnums=(0, 1))(z0, u0)
    return phi, gam, kv, dv


def dlyap(a, q, iterations: int = 24):
    """X = A X Aᵀ + Q by doubling (Smith): exact after 2^iterations terms when ρ(A) < 1."""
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


I_DHAT = I_Y + 3   # the observer's state d̂


def figures(g: StabGains, plant: JointPlant, alpha_gyro, dt: float, delay: int,
            noise_sd, observer: bool = True) -> Figures:
    """Design figures of one joint/plant; noise_sd = (gyro white SD rad/s, encoder SD rad).

    observer (static): False when the disturbance observer is off (f_dob = 0): its
    state d̂ then stays 0 — an exactly marginal, decoupled mode (eigenvalue 1) that
    is removed before the analysis (it would otherwise read as ρ = 1)."""
    phi, gam, kv, dv = matrices(g, plant, alpha_gyro, dt, delay)
    if not observer:
        keep = np.array([i for i in range(phi.shape[0]) if i != I_DHAT])
        phi, gam, kv = phi[np.ix_(keep, keep)], gam[keep], kv[keep]
    nz = phi.shape[0]
    sd_tau = math.sqrt(S2_PSD_NM2_PER_HZ / (2.0 * dt))
    w = jnp.array([sd_tau, noise_sd[0], noise_sd[1]]) ** 2
    gn = gam[:, :3]
    sig = dlyap(phi, (gn * w) @ gn.T)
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
    p = dlyap(phi.T, jnp.outer(c, c))
    t_step = (z_ss @ p @ z_ss) * dt
    rho = jnp.max(jnp.abs(jnp.linalg.eigvals(phi)))
    return Figures(sigma_q, amp_s1, amp_track, t_step, rho, sigma_v)
