"""The closed loop of one case: plant at 1 kHz, IK refreshed every ``ik_every`` steps.

A nested ``lax.scan`` (DESIGN.md: no ``lax.cond`` under vmap): the outer scan
runs over IK periods (20 ms at 50 Hz), the inner one over the control steps of
a period.  Per period: the target is read (inertial → base frame with the
base attitude), the IK solver refines the previous solution; per step: the
encoders are read, the cascaded controller computes the voltage, the
disturbance of the scenario is applied, the plant advances one period Δt, and
the true LOS error towards the true target at the new time is accumulated.
"""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ..components import thermal
from ..components.replicates import initial_conditions
from ..components import sensors as sens
from ..model.encoders import encoder_reading
from ..model.geometry import angle_between, camera_ray
from ..model.dynamics import potential_energy
from ..model.plant import PlantModel, plant_init, plant_step_info
from ..model.smallmat import matvec
from ..model.static import batched_like, is_zero
from ..solvers import get_solver
from ..solvers.base import Problem
from ..solvers.rng import lane_seed, normal
from ..components import predictor as pred
from ..components.stabilised import stab_init, stab_step
from .controller import KINDS, controller_init, controller_step
from .disturbances import WINDOW_S, disturbance_torque
from .sensing import AuxSensors
from ..components.trajectories import STEP
from .trajectories import STEP_TIME_S, period_s, target_point

PREDICTIONS = ("none",) + pred.PREDICTORS   # "none" = "hold" (the paper's held setpoint)


def sim_controller_keywords(controller, dt: float) -> dict:
    """The SimSpec keywords of a config's ``controller:`` section (kind, predictor,
    computation delay in whole control periods of dt s)."""
    return {"controller": controller.kind,
            "prediction": controller.predictor,
            "control_delay_steps": sens.delay_samples(controller.computation_delay_s, 1.0 / dt)}


@dataclasses.dataclass(frozen=True)
class SimSpec:
    """Static structure of a simulation (one compilation per distinct spec).

    solver / solver_static: registry name and its static configuration as a
    tuple of (key, value) pairs; duration_s, dt (s); ik_every: control steps
    per IK refresh (20 → 50 Hz at 1 kHz); delay_steps: 0, or 1 for a one-step
    computation delay of the IK result (the previous prediction continues over
    it); prediction: the setpoint predictor between IK updates
    (components/predictor.py: ``none``/``hold`` — the reference held over the IK
    period —, ``constant_velocity``, ``constant_acceleration``, ``alpha_beta``,
    ``kalman``; its rate and acceleration are fed forward); controller:
    ``cascaded_pi`` (Case.gains a :class:`Gains`) or ``stabilised`` (a
    :class:`~gimbal_jax.components.stabilised.StabGains`; needs a payload gyro);
    control_delay_steps: control periods between reading the sensors and
    applying the voltage (the device's computation delay); trace_every: steps
    between kept trace samples; settle_band_deg / settle_hold_s: settling criterion.

    Replicates (DESIGN.md "Replicates are distinct"): each seed draws the
    physical initial conditions — the phase of a periodic target
    (``random_phase``: the target starts at a uniform point of its period), the
    rotor's position in the backlash gap (``random_gap``: uniform over the free
    play) and an initial joint error (``initial_error_deg``: SD per joint, an
    estimate [E] of the residual after acquisition; 0 starts on the IK
    solution), besides the S2 draws and the sensor noise.
    """

    solver: str = "hybrid"
    solver_static: tuple = ()
    duration_s: float = 8.0
    dt: float = 1e-3
    ik_every: int = 20
    delay_steps: int = 0
    prediction: str = "none"
    controller: str = "cascaded_pi"
    control_delay_steps: int = 0
    trace_every: int = 10
    settle_band_deg: float = 0.1
    settle_hold_s: float = 0.1
    random_phase: bool = True
    random_gap: bool = True
    initial_error_deg: float = 0.05

    def __post_init__(self):
        steps = round(self.duration_s / self.dt)
        if abs(steps * self.dt - self.duration_s) > 1e-9 * max(1.0, self.duration_s):
            raise ValueError(f"duration_s {self.duration_s} is not a multiple of dt {self.dt}")
        if self.ik_every < 1 or steps % self.ik_every:
            raise ValueError(f"ik_every must divide the {steps} steps of the run, "
                             f"got {self.ik_every}")
        if self.ik_every % self.trace_every and self.trace_every % self.ik_every:
            raise ValueError("trace_every must divide ik_every or be a multiple of it")
        if self.delay_steps not in (0, 1) or self.delay_steps >= self.ik_every:
            raise ValueError(f"delay_steps must be 0 or 1 (< ik_every), got {self.delay_steps}")
        if not (self.initial_error_deg >= 0.0 and self.initial_error_deg < 90.0):
            raise ValueError(f"initial_error_deg must be in [0, 90), got {self.initial_error_deg}")
        if self.prediction not in PREDICTIONS:
            raise ValueError(f"prediction must be one of {PREDICTIONS}, got {self.prediction!r}")
        if self.controller not in KINDS:
            raise ValueError(f"controller must be one of {KINDS}, got {self.controller!r}")
        if not 0 <= self.control_delay_steps <= 1000:
            raise ValueError(f"control_delay_steps must be in [0, 1000], got "
                             f"{self.control_delay_steps}")

    @property
    def n_steps(self) -> int:
        return round(self.duration_s / self.dt)

    @property
    def n_periods(self) -> int:
        return self.n_steps // self.ik_every

    @property
    def n_trace(self) -> int:
        return self.n_steps // self.trace_every

    def make_solver(self):
        return get_solver(self.solver, **dict(self.solver_static))


class Case(NamedTuple):
    """One simulation case; every leaf is an array (a batch is a leading axis).

    scenario, trajectory: () int32 indices (disturbances.SCENARIOS, trajectories.TRAJECTORIES)
    seed: () uint32 — the case's randomness (IK keys, S2 draws, encoder noise)
    solver_params: the solver's parameter pytree; gains: :class:`Gains` or
    :class:`StabGains` (SimSpec.controller); predictor: :class:`PredictorParams`
    plant: :class:`PlantModel`; distance: () m, target distance
    disturbance_scale: () – multiplies the scenario's amplitudes (1 = paper)
    """

    scenario: jnp.ndarray
    trajectory: jnp.ndarray
    seed: jnp.ndarray
    solver_params: Any
    gains: Any
    predictor: Any
    plant: PlantModel
    distance: jnp.ndarray
    disturbance_scale: jnp.ndarray


class RunMetrics(NamedTuple):
    """Per-run results (scalars unless noted); errors are true LOS errors (deg)."""

    los_error_deg: jnp.ndarray        # mean over the run
    los_error_sd_deg: jnp.ndarray
    los_error_rms_deg: jnp.ndarray
    los_error_p95_deg: jnp.ndarray    # of the trace samples (every trace_every steps)
    los_error_max_deg: jnp.ndarray    # over every step
    window_error_deg: jnp.ndarray     # mean inside the disturbance window [1, 5] s
    settling_time_s: jnp.ndarray      # after the step (step trajectory; NaN otherwise/never)
    energy_abs_J: jnp.ndarray         # Σ|τ q̇|Δt (paper's formula as written)
    energy_pos_J: jnp.ndarray         # Σ max(τ q̇, 0)Δt (positive power only)
    electrical_energy_J: jnp.ndarray  # Σ max(V i, 0)Δt drawn from the supply
    ik_iterations: jnp.ndarray        # mean per IK call, total over the solver's stages
    ik_fabrik_iterations: jnp.ndarray  # mean per IK call: FABRIK iterations (stage 0)
    ik_de_generations: jnp.ndarray    # mean per IK call: DE/PSO/GA generations (stage 1)
    ik_polish_steps: jnp.ndarray      # mean per IK call: LM polish steps (stage 2)
    ik_error_rad: jnp.ndarray         # mean IK pointing error (solver's own)
    saturated_steps: jnp.ndarray      # control steps with a saturated voltage
    encoder_los_error_deg: jnp.ndarray  # mean LOS error as the encoders see it (paper's metric)
    current_peak_A: jnp.ndarray       # max over joints and 1 ms periods of |mean current|
    current_rms_A: jnp.ndarray        # max over joints of the run's RMS current
    current_rms_over_rated: jnp.ndarray  # max over joints of I_rms / I_rated (I²t)
    electrical_power_W: jnp.ndarray   # mean power drawn from the supply, all motors
    winding_rise_max_K: jnp.ndarray   # peak winding temperature rise (two-node model)
    winding_over_limit: jnp.ndarray   # 1.0 when a winding would pass its rated temperature
    load_encoder_los_error_deg: jnp.ndarray  # mean LOS error the load encoder sees (NaN: none)
    gyro_error_rms_deg_s: jnp.ndarray  # RMS gyro reading − true inertial rate (NaN: no gyro)
    trace_deg: jnp.ndarray            # (n_trace,) LOS error samples
    los_azel_deg: jnp.ndarray         # (n_trace, 2) LOS azimuth/elevation (base frame), deg


TRACES = ("trace_deg", "los_azel_deg")


def _target_base(case: Case, plant_state, t, phase=0.0):
    """Target in the base frame: R_bᵀ T_inertial at trajectory time t + phase
    (elementwise, see smallmat.py)."""
    return matvec(plant_state.base_rotation.T,
                  target_point(case.trajectory, t + phase, case.distance))


class _Start(NamedTuple):
    """A run's starting point: the plant state, the IK solution at t = 0 and at −2T, −T."""

    plant: Any          # PlantState, moving with the target
    q_ik: jnp.ndarray   # (n,) rad, the solver's solution for the target at t = 0
    z_m2: jnp.ndarray   # (n,) rad, ... at −2T
    z_m1: jnp.ndarray   # (n,) rad, ... at −T
    qd0: jnp.ndarray    # (n,) rad/s, the joint rate the run starts with


def _start(spec: SimSpec, case: Case, solver, root, ic, dt_arr) -> _Start:
    """Start near the solver's solution for the initial target, moving with it (tracking
    under way, not acquisition): the joint rate is the second-order backward
    difference of the IK of the target at −2T, −T and 0, (3 z₀ − 4 z₋₁ + z₋₂)/(2T);
    the replicate's joint error and rotor gap position (``ic``) are added."""
    model = case.plant
    n = model.n_joints
    t_ik = spec.ik_every * spec.dt
    st0 = plant_init(model)

    def solve_at(warm, tk_key):
        tk, key = tk_key
        tgt = _target_base(case, st0, tk, ic.phase_s)
        q = solver.solve(Problem(model.chain, tgt, warm), jax.random.fold_in(root, key),
                         case.solver_params).q
        return q, q

    # the three solves in turn, each warm-started from the last: one scan, so the
    # solver is traced and compiled once here, not three times
    times = jnp.asarray([0.0, -2.0 * t_ik, -t_ik], dt_arr)
    _, (q_ik, z_m2, z_m1) = jax.lax.scan(
        solve_at, jnp.zeros(n, dt_arr), (times, (1 << 20) + jnp.arange(3, dtype=jnp.uint32)))
    qd0 = (3.0 * q_ik - 4.0 * z_m1 + z_m2) / (2.0 * t_ik)
    q0 = q_ik + ic.error_rad
    st0 = plant_init(model, q0, qd0)
    st0 = st0._replace(theta=model.gear_ratio * (q0 + ic.gap_rad))
    return _Start(st0, q_ik, z_m2, z_m1, qd0)


def _predictor0(p_kind: int, start: _Start, t_ik: float):
    """The predictor before the first update: for every kind but hold, its history
    is the IK of the target at −2T and −T (tracking is under way at t = 0, so a
    constant-velocity or -acceleration estimate starts from the motion, not from rest)."""
    pst = pred.predictor_init(start.q_ik, jnp)
    if p_kind == pred.HOLD:
        return pst
    z2, z1 = start.z_m2, start.z_m1   # consistent at −T: x = z(−T), v = (z(−T) − z(−2T))/T
    return pred.PredictorState(x=z1, v=(z1 - z2) / t_ik, a=0.0 * z1, z1=z1, z2=z2)


def _accumulators(model, q_meas0, d_enc: int, control_delay_steps: int, aux, st0) -> dict:
    """The run's accumulators at t = 0 (sums, maxima, settling, thermal state) and the
    carried sensor state (encoder reading, delay lines, the auxiliary sensors)."""
    n, dt_arr = model.n_joints, model.gravity.dtype
    zero = jnp.zeros((), dt_arr)
    zn = jnp.zeros(n, dt_arr)
    return dict(s1=zero, s2=zero, mx=zero, ws=zero, wn=zero, e_abs=zero, e_pos=zero,
                e_el=zero, sat=jnp.int32(0), run=jnp.int32(0),
                settle=jnp.asarray(jnp.nan, dt_arr), it=zero, it_st=jnp.zeros(3, dt_arr),
                ik_err=zero, enc=zero, i_pk=zn, i_sq=zn,
                th=thermal.ThermalState(zn, zn), th_pk=zn, qm=q_meas0,
                enc_buf=sens.delay_init(d_enc, q_meas0, jnp),
                v_buf=sens.delay_init(control_delay_steps, zn, jnp),
                **aux.init(st0))


def _accumulate(spec: SimSpec, acc: dict, t1, err, err_enc, info, sat, th, band,
                hold_steps: int) -> dict:
    """Add one control step to the accumulators: the true LOS error err (rad) at t1 s,
    the encoder-seen one, the plant's work/energy/current (``info``), saturation,
    the thermal state th, and the settling run (band rad held ``hold_steps``)."""
    dt_arr = err.dtype
    in_win = (t1 > WINDOW_S[0]) & (t1 <= WINDOW_S[1])
    after = t1 > STEP_TIME_S
    run = jnp.where(after & (err < band), acc["run"] + 1, 0)
    newly = (run == hold_steps) & jnp.isnan(acc["settle"])
    settle = jnp.where(newly, t1 - hold_steps * spec.dt - STEP_TIME_S, acc["settle"])
    return dict(acc, s1=acc["s1"] + err, s2=acc["s2"] + err * err,
                mx=jnp.maximum(acc["mx"], err),
                ws=acc["ws"] + jnp.where(in_win, err, 0.0),
                wn=acc["wn"] + in_win.astype(dt_arr),
                e_abs=acc["e_abs"] + jnp.sum(info.work_abs_J),
                e_pos=acc["e_pos"] + jnp.sum(info.work_pos_J),
                e_el=acc["e_el"] + jnp.sum(info.elec_energy_pos_J),
                sat=acc["sat"] + jnp.any(sat | info.voltage_saturated).astype(jnp.int32),
                run=run, settle=settle, enc=acc["enc"] + err_enc,
                i_pk=jnp.maximum(acc["i_pk"], jnp.abs(info.current_mean)),
                i_sq=acc["i_sq"] + info.current_sq_mean, th=th,
                th_pk=jnp.maximum(acc["th_pk"], th.winding))


def _reference(spec: SimSpec, pst_new, pst_old, tau, j, t_ik):
    """(q_r, q̇_r, q̈_r) τ s after the IK update of this period; with a delayed IK
    result (``spec.delay_steps``) the previous prediction continues over the delay."""
    ref = pred.predictor_output(pst_new, tau)
    if not spec.delay_steps:
        return ref
    use_new = j >= spec.delay_steps
    old = pred.predictor_output(pst_old, tau + t_ik)
    return tuple(jnp.where(use_new, a, b) for a, b in zip(ref, old))


def _gravity_hold(case: Case, ps, q_hat):
    """τ_g(q̂) = ∂V/∂q: the torque that holds the payload (controller's model)."""
    model = case.plant
    if is_zero(case.gains.k_grav):
        return jnp.zeros(model.n_joints, model.gravity.dtype)
    g_b = matvec(ps.base_rotation.T, model.gravity)
    return jax.grad(potential_energy, argnums=2)(model.chain, model.bodies, q_hat, g_b)


def simulate(spec: SimSpec, case: Case) -> RunMetrics:
    """Run one case (pure; jit/vmap at the edge — see batch.run_batch)."""
    solver = spec.make_solver()
    model = case.plant
    chain = model.chain
    dt_arr = model.gravity.dtype
    dt = jnp.asarray(spec.dt, dt_arr)
    n = model.n_joints
    seed = case.seed.astype(jnp.uint32)
    root = jax.random.key(seed)
    t_ik = spec.ik_every * spec.dt
    stab = spec.controller == "stabilised"
    if stab and not model.sensors.gyro:
        raise ValueError("the stabilised controller reads a payload rate gyro: set "
                         "hardware.gyro.present: true in the config")
    p_kind = pred.predictor_index(spec.prediction)

    # Replicate initial conditions from the seed: target phase, gap position, joint error.
    ic = initial_conditions(seed, n, period_s(case.trajectory), model.backlash_width,
                            random_phase=spec.random_phase, random_gap=spec.random_gap,
                            initial_error_deg=spec.initial_error_deg, dtype=dt_arr, xp=jnp)
    # Barrier: the draws are products with compile-time constants (phase = u·period);
    # without it XLA's simplifier folds 0 + phase at t = 0 and reassociates the target's
    # ω·(u·period) into u·(ω·period) in some programs but not in others (1 vs 4
    # devices), a different float32 rounding.  Values as written, same in every program.
    ic = jax.lax.optimization_barrier(ic)
    phase = ic.phase_s
    start = _start(spec, case, solver, root, ic, dt_arr)
    st0 = start.plant

    enc_seed = lane_seed(jax.random.fold_in(root, 1 << 21))

    def measure(ps, step):
        """Load angle from the encoder, mid-count reconstruction (model/encoders.py)."""
        noise = None
        if not is_zero(model.encoder_noise_counts):  # skipped when known to be 0
            noise = normal(enc_seed, step, (n,), dt_arr)
        return encoder_reading(model, ps, noise).angle

    # Barrier: with the plant's thermal constants compiled in (batch.shared_leaves) XLA
    # folded the discretisation (T4) at compile time after rewriting it (a / c as
    # a·(1/c), products of constants reassociated) in some programs but not in others:
    # the folded d12, d21 differed in the last bit between 1 and 4 devices, and so did
    # winding_rise_max_K.  Behind the barrier every program computes it at run time, the
    # same unbatched subcomputation (no constants to fold or reassociate).
    th_par = jax.lax.optimization_barrier(thermal.thermal_params(
        model.thermal_r1, model.thermal_r2, model.thermal_tau1, model.thermal_tau2, jnp))
    th_coef = jax.tree.map(lambda x: jnp.asarray(x, dt_arr),
                           thermal.thermal_discretise(th_par, dt, jnp))
    q_meas0 = measure(st0, jnp.int32(0))

    # The motor encoder's delay; the other sensors (static: model.sensors) in AuxSensors.
    d_enc = sens.delay_samples(model.sensors.encoder_delay_s, 1.0 / spec.dt)
    aux = AuxSensors(model, root, spec.dt, dt_arr)
    band = jnp.deg2rad(jnp.asarray(spec.settle_band_deg, dt_arr))
    hold_steps = round(spec.settle_hold_s / spec.dt)
    acc0 = _accumulators(model, q_meas0, d_enc, spec.control_delay_steps, aux, st0)
    if stab:
        cs0 = stab_init(aux.joint_rate(acc0, st0, q_meas0), start.q_ik, start.qd0, jnp)
    else:
        cs0 = controller_init(q_meas0)

    def control(cs, acc, ps, q_meas, ref):
        """The controller's voltage from the (delayed) encoder angles and the gyro."""
        q_ref, qd_ref, qdd_ref = ref
        if stab:
            w = aux.joint_rate(acc, ps, q_meas)   # the gyro, as joint rates
            return stab_step(case.gains, cs, q_meas, w, q_ref, qd_ref, qdd_ref,
                             _gravity_hold(case, ps, q_meas), dt, model.gear_ratio,
                             model.resistance, model.torque_constant, model.back_emf, jnp)
        return controller_step(case.gains, cs, q_meas, q_ref, qd_ref, dt,
                               model.gear_ratio, model.back_emf)

    def period(carry, k):
        ps, cs, pst, acc = carry
        t_k = k.astype(dt_arr) * (spec.ik_every * dt)
        res = solver.solve(Problem(chain, _target_base(case, ps, t_k, phase), pst.z1),
                           jax.random.fold_in(root, k), case.solver_params)
        pst_new = pred.predictor_update(p_kind, case.predictor, pst, res.q, t_ik, jnp)
        acc = dict(acc, it=acc["it"] + res.iterations.astype(dt_arr),
                   it_st=acc["it_st"] + res.stage_iterations.astype(dt_arr),
                   ik_err=acc["ik_err"] + res.error)

        def step_fn(c, j):
            ps, cs, acc = c
            s = k * spec.ik_every + j
            t = s.astype(dt_arr) * dt
            ref = _reference(spec, pst_new, pst, t - t_k, j, t_ik)
            # the encoders at the start of step s, as delayed
            enc_buf, q_meas = sens.delay_step(acc["enc_buf"], acc["qm"], jnp)
            v, cs, sat = control(cs, acc, ps, q_meas, ref)
            v_buf, v = sens.delay_step(acc["v_buf"], v, jnp)   # computation delay
            tau = disturbance_torque(case.scenario, t, s, seed, n, spec.dt,
                                     case.disturbance_scale)
            ps, info = plant_step_info(model, ps, v, tau, dt)
            t1 = t + dt
            tgt = _target_base(case, ps, t1, phase)
            cam, los = camera_ray(chain, ps.q)
            err = angle_between(los, tgt - cam)
            # as the encoders see it: the camera ray at the measured angles (paper's metric)
            qm = measure(ps, s + 1)            # ... and of step s + 1 (carried)
            cam_e, los_e = camera_ray(chain, qm)
            err_enc = angle_between(los_e, tgt - cam_e)
            th = jax.tree.map(lambda x: x.astype(dt_arr), thermal.thermal_step(
                th_coef, acc["th"], model.resistance * info.current_sq_mean, jnp))
            acc = _accumulate(spec, acc, t1, err, err_enc, info, sat, th, band, hold_steps)
            acc = aux.step(dict(acc, qm=qm, enc_buf=enc_buf, v_buf=v_buf), ps, s, tgt, dt)
            return (ps, cs, acc), (err, los)  # LOS → az/el after decimation

        (ps, cs, acc), out = jax.lax.scan(step_fn, (ps, cs, acc), jnp.arange(spec.ik_every))
        return (ps, cs, pst_new, acc), out

    # every leaf batched from the start: one batching pass (static.batched_like)
    carry0 = batched_like((st0, cs0, _predictor0(p_kind, start, t_ik), acc0), st0.q)
    (_, _, _, acc), (errs, los) = jax.lax.scan(period, carry0, jnp.arange(spec.n_periods))
    return _run_metrics(spec, model, case, acc, errs, los, aux)


def _run_metrics(spec: SimSpec, model, case: Case, acc: dict, errs, los, aux) -> RunMetrics:
    """The run's metrics from the accumulators and the per-step error/LOS outputs
    (errs (n_periods, ik_every) rad, los (n_periods, ik_every, 3))."""
    dt_arr = model.gravity.dtype
    errs = errs.reshape(-1)                                  # (n_steps,) rad, per step
    trace = jnp.rad2deg(errs[spec.trace_every - 1::spec.trace_every])
    los = los.reshape(-1, 3)[spec.trace_every - 1::spec.trace_every]
    azel = jnp.rad2deg(jnp.stack([jnp.arctan2(los[:, 1], los[:, 0]),
                                  jnp.arcsin(jnp.clip(los[:, 2], -1.0, 1.0))], axis=-1))
    N = spec.n_steps
    mean = acc["s1"] / N
    var = jnp.maximum(acc["s2"] / N - mean * mean, 0.0)
    deg = jnp.rad2deg
    is_step = case.trajectory == STEP
    i_rms = jnp.sqrt(acc["i_sq"] / N)
    aux_le, aux_gyro = aux.metrics(acc, N)
    return RunMetrics(
        los_error_deg=deg(mean), los_error_sd_deg=deg(jnp.sqrt(var)),
        los_error_rms_deg=deg(jnp.sqrt(acc["s2"] / N)),
        los_error_p95_deg=jnp.percentile(trace, 95.0),
        los_error_max_deg=deg(acc["mx"]),
        window_error_deg=deg(acc["ws"] / jnp.maximum(acc["wn"], 1.0)),
        settling_time_s=jnp.where(is_step, acc["settle"], jnp.nan),
        energy_abs_J=acc["e_abs"], energy_pos_J=acc["e_pos"], electrical_energy_J=acc["e_el"],
        ik_iterations=acc["it"] / spec.n_periods, ik_error_rad=acc["ik_err"] / spec.n_periods,
        ik_fabrik_iterations=acc["it_st"][0] / spec.n_periods,
        ik_de_generations=acc["it_st"][1] / spec.n_periods,
        ik_polish_steps=acc["it_st"][2] / spec.n_periods,
        saturated_steps=acc["sat"],
        encoder_los_error_deg=deg(acc["enc"] / N),
        current_peak_A=jnp.max(acc["i_pk"]), current_rms_A=jnp.max(i_rms),
        current_rms_over_rated=jnp.max(i_rms / model.rated_current),
        electrical_power_W=acc["e_el"] / spec.duration_s,
        winding_rise_max_K=jnp.max(acc["th_pk"]),
        winding_over_limit=jnp.any(acc["th_pk"] > model.winding_margin).astype(dt_arr),
        load_encoder_los_error_deg=aux_le, gyro_error_rms_deg_s=aux_gyro,
        trace_deg=trace, los_azel_deg=azel)
