"""The design problem of ``gimbal-jax tune``: log-gains → scalar loss (JAX, jitted).

Parameters θ = log g for the spec's gains, (n_joints,) each; the loss is the sum
over joints of the mean over plant samples (nominal + the ±u corners of
linear.plant_samples) of

    w₂ (σ_S2/s₂)² + w₁ (a_S1/s₁)² + w_t (a_track/s_t)² + w_s (t_step/s_s)²
    + 100 relu((ρ − ρ_max)/(1 − ρ_max))² + 100 relu(3σ_V/(f_V V_max) − 1)²
    + P relu((α_req − α)/α_req)² + P relu((ρ_d − ρ_max)/(1 − ρ_max))²,  P = PENALTY

The last two are the margin constraints (issue 28 item 5), over every plant sample
(the ±u corners include the structural mode's ±: it is the rotor-payload coupling's
stiffness): α the symmetric disk margin of the loop broken at the motor voltage
(linear.disk_margin, eq. M2), α_req the smallest that guarantees the spec's gain and
phase margins (linear.disk_required: 6 dB / 40° → α ≥ 0.728, the phase margin binds);
ρ_d the spectral radius with ``delay_margin_periods`` more periods of computation delay,
held to √ρ_max (stable with the extra delay, decaying at half the rate asked of the
nominal loop: ρ_d ≤ ρ_max would also fail a loop whose slow integrator modes sit at
ρ_max whatever the delay).

(figures of tune/linear.py; ρ_max per control step = rho_max^(f_ref/f_control):
the same slowest decay rate at any control rate).  Bounds are a projection,
θ ∈ [log g₀ − log f, log g₀ + log f], applied after each optimiser step.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..components.sensors import gyro_alpha, gyro_white_sd
from . import linear


#: weight of the margin constraints (the worst plant samples must meet them: a mean over
#: the 9 samples at 100, like ρ's, left the worst corner 25 % short of α_req)
PENALTY = 3000.0


class Problem(NamedTuple):
    names: tuple            # tuned gain names
    theta0: dict            # name -> (n,) log g₀
    lower: dict
    upper: dict
    base_gains: object      # StabGains (n,) arrays: the untuned values
    loss: object            # jitted θ → (loss, per-term dict)
    loss_terms: tuple
    margins: object = None  # StabGains → per joint, the linear margins (:func:`margin_summary`)


def gyro_delay_samples(cfg, dt: float) -> int:
    """The gyro reading's data age in whole control periods (sim/sensing.py, eq. D1)."""
    from ..components.sensors import delay_samples
    return delay_samples(cfg.hardware.gyro.delay_s, 1.0 / dt)


def control_figures(cfg, plant, dt: float, delay: int):
    """Per-joint plant samples and sensor constants for the linear model."""
    from ..analysis.stability import load_inertia_at
    from ..model.plant import plant_model_to_numpy
    params = plant_model_to_numpy(plant)
    J = load_inertia_at(params, np.zeros(plant.n_joints))
    gy = cfg.hardware.gyro
    if not gy.present:
        raise ValueError("the stabilised controller needs hardware.gyro.present: true")
    alpha = float(gyro_alpha(gy.bandwidth_hz, dt))
    sd_g = float(gyro_white_sd(math.radians(gy.noise_density_deg_s_rthz), dt))
    enc = cfg.hardware.encoder
    counts = enc.cpr * enc.quadrature
    if enc.side == "motor":
        counts = counts * float(cfg.hardware.gearhead.ratio)
    sd_e = 2.0 * math.pi / counts * math.sqrt(enc.noise_counts ** 2 + 1.0 / 12.0)
    return params, J, alpha, (sd_g, sd_e)


def build(spec, cfg, plant, gains, dt: float, delay: int):
    """(Problem, jitted θ → per-joint nominal Figures, ρ_max per step) of a tune spec on
    a config's plant, around ``gains`` (StabGains)."""
    ob = spec.objective
    params, J, alpha, noise = control_figures(cfg, plant, dt, delay)
    samples = linear.plant_samples(params, dt, J, ob.uncertainty)
    n = plant.n_joints
    names = tuple(spec.parameters)
    g0 = {k: np.asarray(getattr(gains, k), np.float64) for k in names}
    for k, v in g0.items():
        if np.any(v <= 0):
            raise ValueError(f"gain {k} = {v.tolist()}: a tuned gain must start > 0 (it is "
                             f"tuned on a log scale); set a positive value in the config")
    theta0 = {k: np.log(v) for k, v in g0.items()}
    lf = math.log(spec.bounds_factor)
    lower = {k: v - lf for k, v in theta0.items()}
    upper = {k: v + lf for k, v in theta0.items()}
    observer = bool(np.any(np.asarray(gains.dob_hz) > 0)) or "dob_hz" in names
    gdelay = gyro_delay_samples(cfg, dt)
    freqs = linear.margin_frequencies(dt, ob.margin_f_min_hz, ob.margin_points)
    alpha_req = linear.disk_required(ob.gain_margin_db, ob.phase_margin_deg)
    extra = ob.delay_margin_periods
    rho_delay_max = math.sqrt(ob.rho_max ** (ob.rho_reference_hz * dt))
    rho_max = ob.rho_max ** (ob.rho_reference_hz * dt)
    w = ob.weights
    d2r = math.pi / 180.0
    base = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), gains)
    v_max = np.asarray(gains.v_max, np.float64)

    # stack each joint's plant samples: arrays (n_samples, ...) for a vmap
    stacked = [jax.tree.map(lambda *xs: jnp.asarray(np.stack(xs), jnp.float32), *rows)
               for rows in samples]

    def joint_loss(g_j, plants_j, vmax_j):
        p = plants_j
        f = jax.vmap(lambda ad, bd: linear.figures(
            g_j, linear.JointPlant(ad, bd, p.N, p.R, p.kt, p.ke), alpha, dt, delay, noise,
            observer, gdelay, freqs, extra))(p.ad, p.bd)
        terms = dict(
            s2=w.s2 * (f.sigma_s2 / (ob.scale_s2_deg * d2r)) ** 2,
            s1=w.s1 * (f.amp_s1 / (ob.scale_s1_deg * d2r)) ** 2,
            track=w.track * (f.amp_track / (ob.scale_track_deg * d2r)) ** 2,
            ise=w.step * (f.t_step / ob.scale_step_s) ** 2,
            rho=100.0 * jax.nn.relu((f.rho - rho_max) / (1.0 - rho_max)) ** 2,
            volt=100.0 * jax.nn.relu(3.0 * f.sigma_v / (ob.voltage_fraction * vmax_j) - 1.0) ** 2,
            margin=(PENALTY * jax.nn.relu((alpha_req - f.disk) / alpha_req) ** 2
                    if alpha_req > 0 else 0.0 * f.disk),
            delay=(PENALTY * jax.nn.relu((f.rho_delay - rho_delay_max) / (1.0 - rho_delay_max))
                   ** 2
                   if extra else 0.0 * f.rho))
        return {k: jnp.mean(v) for k, v in terms.items()}, f

    def loss(theta):
        g = base._replace(**{k: jnp.exp(theta[k]).astype(jnp.float32) for k in names})
        total, parts = 0.0, {}
        for j in range(n):
            g_j = jax.tree.map(lambda x: x[j], g)
            p0 = samples[j][0]
            p_j = linear.JointPlant(stacked[j].ad, stacked[j].bd, p0.N, p0.R, p0.kt, p0.ke)
            terms, _ = joint_loss(g_j, p_j, float(v_max[j]))
            for k, v in terms.items():
                parts[k] = parts.get(k, 0.0) + v
            total = total + sum(terms.values())
        return total, parts

    def fig(theta):
        """Per joint, the nominal plant's figures (for the report)."""
        g = base._replace(**{k: jnp.exp(theta[k]).astype(jnp.float32) for k in names})
        out = []
        for j in range(n):
            g_j = jax.tree.map(lambda x: x[j], g)
            p = samples[j][0]
            out.append(linear.figures(g_j, p, alpha, dt, delay, noise, observer, gdelay, freqs,
                                      extra))
        return out

    def margins(g):
        """Per joint, the linear margins of gains g (StabGains (n,)) over the samples."""
        out = []
        for j in range(n):
            g_j = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[j], jnp.float32), g)
            rows = [linear.classical_margins(g_j, p, alpha, dt, delay, gdelay, observer)
                    for p in samples[j]]
            rho_d = [float(linear.figures(g_j, p, alpha, dt, delay, noise, observer, gdelay,
                                          None, extra).rho_delay) for p in samples[j]]
            out.append(margin_summary(rows, rho_d))
        return out

    fn = jax.jit(jax.value_and_grad(loss, has_aux=True))
    prob = Problem(names, theta0, lower, upper, gains, fn,
                   ("s2", "s1", "track", "ise", "rho", "volt", "margin", "delay"), margins)
    return prob, jax.jit(fig), rho_max


def margin_summary(rows: list, rho_delay: list) -> dict:
    """The nominal sample's margins (rows[0], linear.classical_margins) and the worst over
    all samples: smallest PM, GM, delay margin and disk margin; the largest ρ with the
    extra delay and whether the loop stays stable with it (ρ < 1)."""
    worst = lambda k: float(np.nanmin([r[k] for r in rows]))
    return {"nominal": rows[0], "worst_phase_margin_deg": worst("phase_margin_deg"),
            "worst_gain_margin_db": worst("gain_margin_db"),
            "worst_delay_margin_s": worst("delay_margin_s"),
            "worst_disk_margin": worst("disk_margin"),
            "worst_rho_delay": float(max(rho_delay)),
            "delay_ok": bool(max(rho_delay) < 1.0)}


def gains_of(prob: Problem, theta) -> object:
    """StabGains (float64 NumPy (n,)) of θ."""
    g = {k: np.asarray(v, np.float64) for k, v in prob.base_gains._asdict().items()}
    for k in prob.names:
        g[k] = np.exp(np.asarray(theta[k], np.float64))
    return type(prob.base_gains)(**g)


def config_margins(cfg) -> dict:
    """{joint name: linear.classical_margins} of a stabilised config's own gains on its
    nominal plant: the linear model's prediction of analysis/margins.measure_margins."""
    return {name: linear.classical_margins(*args)
            for name, args in _config_loops(cfg).items()}


def config_response(cfg, freq_hz) -> dict:
    """{joint name: L (complex NumPy, freq_hz's shape)}: the linear model's loop transfer
    at the motor voltage (linear.open_loop, eq. M1's convention) of a stabilised config's
    own gains on its nominal plant, at freq_hz (Hz) — what the sine sweep measures."""
    out = {}
    for name, (g_j, p, alpha, dt, delay, gd, observer) in _config_loops(cfg).items():
        a, b, c, d = linear.open_loop(g_j, p, alpha, dt, delay, gd)
        if not observer:
            a, b, c = linear._drop_observer(a, b, c)
        out[name] = np.asarray(linear.loop_response(a, b, c, d, np.asarray(freq_hz, float),
                                                    dt), complex)
    return out


def _config_loops(cfg) -> dict:
    """{joint name: (scalar gains, nominal JointPlant, gyro α, Δt s, delay, gyro delay,
    observer)}: the arguments of linear.classical_margins for a stabilised config."""
    from ..model.plant import plant_model_from_config
    from ..sim.controller import controller_from_config
    from ..sim.loop import sim_controller_keywords
    plant = plant_model_from_config(cfg)
    dt = 1.0 / cfg.hardware.control_rate_hz
    ctl = controller_from_config(cfg, plant, dt)
    delay = sim_controller_keywords(cfg.controller, dt)["control_delay_steps"]
    params, J, alpha, _ = control_figures(cfg, plant, dt, delay)
    samples = linear.plant_samples(params, dt, J, 0.0)
    observer = bool(np.any(np.asarray(ctl.gains.dob_hz) > 0))
    gd = gyro_delay_samples(cfg, dt)
    out = {}
    for j, joint in enumerate(cfg.gimbal.joints):
        g_j = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)[j], jnp.float32), ctl.gains)
        out[joint.name] = (g_j, samples[j][0], alpha, dt, delay, gd, observer)
    return out
