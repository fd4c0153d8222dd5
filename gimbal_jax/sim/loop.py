"""The closed loop of one case: plant at 1 kHz, IK refreshed every ``ik_every`` steps.

A nested ``lax.scan`` (docs/conventions.md#performance-rules: no ``lax.cond`` under vmap): the outer scan
runs over IK periods (20 ms at 50 Hz), the inner one over the control steps of
a period.  Per period: the target is read (inertial → base frame with the
base attitude), the IK solver refines the previous solution; per step: the
encoders are read, the cascaded controller computes the voltage, the
disturbance of the scenario is applied, the plant advances one period Δt, and
the true LOS error towards the true target at the new time is accumulated.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ..names import PREDICTOR_CHOICES, SCENARIOS
from ..components import base_motion, thermal
from ..components.drivetrain import parasitic_torque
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
from ..names import CONTROLLER_KINDS as KINDS
from .controller import controller_init, controller_step
from .disturbances import WINDOW_S, disturbance_torque
from .sensing import AuxSensors, AuxState
from .metrics import (RECOVERY_DEG, S3_WATCH_S, START_S, reversal_metrics, reversal_step,
                      window_steps)
from .state import LoopState, Sensors, Sums
from .tracking import TargetReading, target_reading
from ..components.trajectories import STEP, reversals_around
from .trajectories import STEP_TIME_S, period_s, target_point

PREDICTIONS = PREDICTOR_CHOICES   # names.py: "none" = "hold" (the paper's held setpoint)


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
    between kept trace samples; trace_signals: also keep the joint signals at those
    samples (:class:`TraceSignals`; :func:`simulate` then returns a :class:`Traced`;
    off, the program is the one without it); settle_band_deg / settle_hold_s:
    settling criterion.

    Replicates (docs/credibility.md#distinct-replicates): each seed draws the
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
    trace_signals: bool = False
    settle_band_deg: float = 0.1
    settle_hold_s: float = 0.1
    random_phase: bool = True
    random_gap: bool = True
    initial_error_deg: float = 0.05
    probe_joint: int = -1
    #: where the probe's sine enters: ``voltage`` (the motor voltage, the loop broken there:
    #: analysis/margins.py) or ``reference`` (the probed joint's reference angle q_r, its
    #: rate and acceleration feed-forward untouched: analysis/bandwidth.py)
    probe_signal: str = "voltage"
    probe_settle_s: float = 0.5   # s of run before the probe's lock-in sums start

    def __post_init__(self):
        steps = round(self.duration_s / self.dt)
        if abs(steps * self.dt - self.duration_s) > 1e-9 * max(1.0, self.duration_s):
            raise ValueError(f"duration_s {self.duration_s} is not a multiple of dt {self.dt}")
        if self.ik_every < 1 or steps % self.ik_every:
            raise ValueError(f"ik_every must divide the {steps} steps of the run, "
                             f"got {self.ik_every}")
        if self.ik_every % self.trace_every and self.trace_every % self.ik_every:
            raise ValueError("trace_every must divide ik_every or be a multiple of it")
        if not isinstance(self.trace_signals, bool):
            raise ValueError(f"trace_signals must be a bool, got {self.trace_signals!r}")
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
        if self.probe_signal not in PROBE_SIGNALS:
            raise ValueError(f"probe_signal must be one of {PROBE_SIGNALS}, got "
                             f"{self.probe_signal!r}")
        if self.probe_joint >= 0 and not 0.0 <= self.probe_settle_s < self.duration_s:
            raise ValueError(f"probe_settle_s must be in [0, duration_s), got "
                             f"{self.probe_settle_s}")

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
    probe: Any = None   # (2,) [V, Hz]: the loop-breaking sine's amplitude and frequency


class RunMetrics(NamedTuple):
    """Per-run results (scalars unless noted); errors are true LOS errors (deg)."""

    los_error_deg: jnp.ndarray        # mean over the run
    los_error_sd_deg: jnp.ndarray
    los_error_rms_deg: jnp.ndarray
    los_error_p95_deg: jnp.ndarray    # of every control step's error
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
    current_peak_A: jnp.ndarray       # max over joints and control periods of the period's
    #                                   RMS current √(mean of i² over its sub-steps), A
    current_rms_A: jnp.ndarray        # max over joints of √(mean of i² over all sub-steps), A
    #                                   (same sub-step currents: peak ≥ RMS; summary.CURRENT_DEFINITION)
    current_rms_over_rated: jnp.ndarray  # max over joints of I_rms / I_rated (I²t)
    electrical_power_W: jnp.ndarray   # mean power drawn from the supply, all motors
    winding_rise_max_K: jnp.ndarray   # peak winding temperature rise (two-node model)
    winding_over_limit: jnp.ndarray   # 1.0 when a winding would pass its rated temperature
    load_encoder_los_error_deg: jnp.ndarray  # mean LOS error the load encoder sees (NaN: none)
    gyro_error_rms_deg_s: jnp.ndarray  # RMS gyro reading − true inertial rate (NaN: no gyro)
    # ISP metrics (sim/metrics.py says what each averages over)
    window_rms_deg: jnp.ndarray       # RMS inside the disturbance window [1, 5] s (NaN: never)
    los_error_p99_deg: jnp.ndarray    # of every step's error after start-up (metrics.START_S)
    los_jitter_10ms_urad: jnp.ndarray  # RMS smear inside 10 ms exposure windows (J1)
    los_jitter_33ms_urad: jnp.ndarray  # ... inside 33 ms windows
    s3_peak_deg: jnp.ndarray          # S3: the largest error in [2, 3) s (NaN: not S3)
    s3_recovery_s: jnp.ndarray        # S3: onset to the last step over 0.002° in [2, 3) s
    reversal_peak_deg: jnp.ndarray    # largest error in the 1 s after a target reversal,
    #                                   max over reversals (R1; NaN: none, e.g. circular)
    reversal_duration_s: jnp.ndarray  # reversal to the last step over 2× the pre-reversal
    #                                   peak error (≥ 0.002°) in that 1 s, max over reversals
    track_lost_fraction: jnp.ndarray  # IK periods with the target out of the tracker's view
    probe_dft: jnp.ndarray            # (4,) V·steps: Σ v_c cos, Σ v_c sin, Σ v_a cos, Σ v_a sin
    #                                   of the probed joint after SimSpec.probe_settle_s (NaN:
    #                                   none); probe_signal reference: Σ d cos, Σ d sin of the
    #                                   reference's sine d (rad) and Σ q cos, Σ q sin of the
    #                                   load angle after the step
    trace_deg: jnp.ndarray            # (n_trace,) LOS error samples
    los_azel_deg: jnp.ndarray         # (n_trace, 2) LOS azimuth/elevation (base frame), deg


TRACES = ("trace_deg", "los_azel_deg", "probe_dft")   # the per-run arrays (not scalars)


class TraceSignals(NamedTuple):
    """The joint signals at the trace samples (``SimSpec.trace_signals``): sample i is
    control step (i + 1)·trace_every, as ``RunMetrics.trace_deg``; (n_trace, n) per
    joint unless noted, the loop's dtype."""

    q: jnp.ndarray           # rad: the true load angle at the step's end
    q_enc: jnp.ndarray       # rad: the motor encoder's reading of it then (the controller's
    #                          next sample, before the encoder delay; model/encoders.py)
    q_cmd: jnp.ndarray       # rad: the reference the controller tracked over the step
    #                          (the predictor's, plus the inertial hold where there is one)
    qd: jnp.ndarray          # rad/s: the true joint rate at the step's end
    gyro: Any                # rad/s: the payload gyro's reading as joint rates at q_enc
    #                          (sensing.joint_rate; None without a gyro)
    v: jnp.ndarray           # V: the commanded voltage applied over the step
    i: jnp.ndarray           # A: the mean armature current over the step
    tau_dist: jnp.ndarray    # N m: the scenario's disturbance torque over the step
    #                          (sim/disturbances.py; the cable and cogging not included)
    los_error_enc: jnp.ndarray  # (n_trace,) deg: the LOS error as the encoders see it


class Traced(NamedTuple):
    """What :func:`simulate` returns with ``SimSpec.trace_signals``."""

    metrics: RunMetrics
    signals: TraceSignals
#: s of run before the loop-breaking probe's lock-in sums start (analysis/margins.py;
#: SimSpec.probe_settle_s's default)
PROBE_SETTLE_S = 0.5
#: where a probe's sine enters (SimSpec.probe_signal)
PROBE_SIGNALS = ("voltage", "reference")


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


class _Loop(NamedTuple):
    """What every IK period and control step of a run reads, fixed for the run (closed
    over by the scans, never carried)."""

    spec: SimSpec
    case: Case
    solver: Any          # the IK solver (solvers/base.py protocol), from spec
    root: Any            # the case's JAX key: IK keys fold in the period index
    seed: jnp.ndarray    # () uint32: the case's seed (S2 draws)
    dt: jnp.ndarray      # () s: the control period Δt in the loop's dtype
    phase: jnp.ndarray   # () s: the target's phase (replicate initial condition)
    p_kind: int          # the setpoint predictor's index (components/predictor.py)
    enc_seed: Any        # the motor encoder's noise stream (solvers/rng.py lane seed)
    th_coef: Any         # ThermalCoeffs: the exact zero-order-hold step (T4) over Δt
    aux: AuxSensors      # load encoder and payload gyro (sim/sensing.py)
    tr_seed: Any         # the target tracker's noise stream (sim/tracking.py)
    band: jnp.ndarray    # () rad: the settling band
    hold_steps: int      # steps inside the band that count as settled
    start_steps: int     # steps of start-up left out of jitter and p99 (metrics.START_S)
    jitter_steps: tuple  # steps per exposure window (metrics.JITTER_WINDOWS_S)
    recovery: jnp.ndarray  # () rad: S3's recovery threshold (metrics.RECOVERY_DEG)

    @property
    def dtype(self):
        return self.case.plant.gravity.dtype

    @property
    def t_ik(self) -> float:
        """s: the IK period T."""
        return self.spec.ik_every * self.spec.dt


class _Period(NamedTuple):
    """What the control steps of IK period k read (constant over the period)."""

    k: jnp.ndarray    # () int32: the period's index
    t_k: jnp.ndarray  # () s: its start k T, when the IK read the target
    new: Any          # PredictorState after this period's IK update
    old: Any          # PredictorState before it (continues over a delayed IK result)


def _encoder_angle(lp: _Loop, ps, step):
    """Load angle from the encoder after ``step`` steps, mid-count reconstruction
    (model/encoders.py)."""
    model = lp.case.plant
    noise = None
    if not is_zero(model.encoder_noise_counts):  # skipped when known to be 0
        noise = normal(lp.enc_seed, step, (model.n_joints,), lp.dtype)
    return encoder_reading(model, ps, noise).angle


def _initial_state(lp: _Loop, start: _Start) -> LoopState:
    """The loop at t = 0: the start's plant, the encoders' reading of it (and the
    encoder delay line filled with it), the controller initialised on it, the
    predictor's history, the voltage delay line at 0 V, cold windings, zero sums."""
    spec, model = lp.spec, lp.case.plant
    zn = jnp.zeros(model.n_joints, lp.dtype)
    q_meas0 = _encoder_angle(lp, start.plant, jnp.int32(0))
    d_enc = sens.delay_samples(model.sensors.encoder_delay_s, 1.0 / spec.dt)
    aux0, aux_sums0 = lp.aux.init(start.plant)
    if spec.controller == "stabilised":
        cs0 = stab_init(lp.aux.joint_rate(aux0, q_meas0), start.q_ik, start.qd0, jnp)
    else:
        cs0 = controller_init(q_meas0)
    hold = zn if (lp.aux.has_imu and spec.controller == "stabilised") else None
    return LoopState(plant=start.plant, thermal=thermal.ThermalState(zn, zn), controller=cs0,
                     voltage_delay=sens.delay_init(spec.control_delay_steps, zn, jnp),
                     predictor=_predictor0(lp.p_kind, start, lp.t_ik),
                     sensors=Sensors(q_meas0, sens.delay_init(d_enc, q_meas0, jnp), aux0),
                     sums=Sums.zeros(model.n_joints, lp.dtype, aux_sums0,
                                     len(lp.jitter_steps))._replace(
                         probe=jnp.zeros(4, lp.dtype) if spec.probe_joint >= 0 else None),
                     base_hold=hold)


def _isp_sums(lp: _Loop, sums: Sums, s1, t1, err, e_vec, in_win) -> Sums:
    """The ISP metrics' sums after step count s1 (t1 s): the window's Σ e², the exposure
    windows' jitter (sim/metrics.py, J1), S3's peak and recovery and the reversal
    transients (R1, at the trajectory's reversals with the replicate's phase)."""
    sq = jnp.dot(e_vec, e_vec)
    active = s1 > lp.start_steps
    vecs, sqs, var, cnt = [], [], [], []
    for i, w in enumerate(lp.jitter_steps):
        vec = sums.jitter_vec[i] + jnp.where(active, e_vec, 0.0)
        acc = sums.jitter_sq[i] + jnp.where(active, sq, 0.0)
        end = active & ((s1 - lp.start_steps) % w == 0)
        mean = vec / w
        var.append(sums.jitter_var[i] + jnp.where(end, acc / w - jnp.dot(mean, mean), 0.0))
        cnt.append(sums.jitter_n[i] + end.astype(err.dtype))
        vecs.append(jnp.where(end, 0.0, vec))
        sqs.append(jnp.where(end, 0.0, acc))
    in_s3 = (t1 > S3_WATCH_S[0]) & (t1 <= S3_WATCH_S[1])
    return sums._replace(
        window_err_sq=sums.window_err_sq + jnp.where(in_win, err * err, 0.0),
        jitter_vec=jnp.stack(vecs), jitter_sq=jnp.stack(sqs), jitter_var=jnp.stack(var),
        jitter_n=jnp.stack(cnt), s3_peak=jnp.maximum(sums.s3_peak, jnp.where(in_s3, err, 0.0)),
        s3_last=jnp.where(in_s3 & (err > lp.recovery), t1, sums.s3_last),
        reversal=reversal_step(sums.reversal, err, t1, reversals_around(
            lp.case.trajectory, t1, lp.phase, jnp)))


def _accumulate(lp: _Loop, sums: Sums, s1, t1, err, e_vec, err_enc, info, sat, th) -> Sums:
    """Add one control step to the sums: the true LOS error err (rad) and error vector
    e_vec (3,) at t1 s (step count s1), the encoder-seen error, the plant's
    work/energy/current (``info``), saturation, the thermal state th, the settling run
    (lp.band rad held lp.hold_steps) and the ISP metrics (:func:`_isp_sums`)."""
    in_win = (t1 > WINDOW_S[0]) & (t1 <= WINDOW_S[1])
    sums = _isp_sums(lp, sums, s1, t1, err, e_vec, in_win)
    after = t1 > STEP_TIME_S
    run = jnp.where(after & (err < lp.band), sums.settle_run + 1, 0)
    newly = (run == lp.hold_steps) & jnp.isnan(sums.settle_time)
    settle = jnp.where(newly, t1 - lp.hold_steps * lp.spec.dt - STEP_TIME_S, sums.settle_time)
    return sums._replace(
        err=sums.err + err, err_sq=sums.err_sq + err * err,
        err_max=jnp.maximum(sums.err_max, err),
        window_err=sums.window_err + jnp.where(in_win, err, 0.0),
        window_steps=sums.window_steps + in_win.astype(err.dtype),
        work_abs=sums.work_abs + jnp.sum(info.work_abs_J),
        work_pos=sums.work_pos + jnp.sum(info.work_pos_J),
        elec_energy=sums.elec_energy + jnp.sum(info.elec_energy_pos_J),
        saturated=sums.saturated + jnp.any(sat | info.voltage_saturated).astype(jnp.int32),
        settle_run=run, settle_time=settle, enc_err=sums.enc_err + err_enc,
        # the period's RMS current over its sub-steps: the same samples as current_rms_A
        current_peak=jnp.maximum(sums.current_peak, jnp.sqrt(info.current_sq_mean)),
        current_sq=sums.current_sq + info.current_sq_mean,
        winding_peak=jnp.maximum(sums.winding_peak, th.winding))


def _reference(spec: SimSpec, pst_new, pst_old, tau, j, t_ik):
    """(q_r, q̇_r, q̈_r) τ s after the IK update of this period; with a delayed IK
    result (``spec.delay_steps``) the previous prediction continues over the delay."""
    ref = pred.predictor_output(pst_new, tau)
    if not spec.delay_steps:
        return ref
    use_new = j >= spec.delay_steps
    old = pred.predictor_output(pst_old, tau + t_ik)
    return tuple(jnp.where(use_new, a, b) for a, b in zip(ref, old))


def _gravity_hold(lp: "_Loop", aux: AuxState, q_hat):
    """τ_g(q̂) = ∂V/∂q: the torque that holds the payload (controller's model), with
    gravity in base axes from the attitude the controller reads (sensing.base_attitude:
    the base IMU's, or the identity of an assumed fixed base)."""
    case, model = lp.case, lp.case.plant
    if is_zero(case.gains.k_grav):
        return jnp.zeros(model.n_joints, model.gravity.dtype)
    g_b = matvec(lp.aux.base_attitude(aux).T, model.gravity)
    return jax.grad(potential_energy, argnums=2)(model.chain, model.bodies, q_hat, g_b)


def _control(lp: _Loop, cs, aux: AuxState, q_meas, ref):
    """(v, controller state, saturated): the controller's voltage from the (delayed)
    encoder angles q_meas and, for the stabilised controller, the gyro (as joint rates)
    and the base IMU's attitude: sensor readings only, no truth."""
    case, model, dt = lp.case, lp.case.plant, lp.dt
    q_ref, qd_ref, qdd_ref = ref
    if lp.spec.controller == "stabilised":
        w = lp.aux.joint_rate(aux, q_meas)
        return stab_step(case.gains, cs, q_meas, w, q_ref, qd_ref, qdd_ref,
                         _gravity_hold(lp, aux, q_meas), dt, model.gear_ratio,
                         model.resistance, model.torque_constant, model.back_emf, jnp)
    return controller_step(case.gains, cs, q_meas, q_ref, qd_ref, dt,
                           model.gear_ratio, model.back_emf)


def _hold(lp: _Loop, state: LoopState, q_meas, ref):
    """The inertial hold: the reference (q_r, q̇_r, q̈_r) plus the base IMU's joint
    counter-rotation Δq_b, Δq̇_b (sensing.hold_rate), and Δq_b after the step; the
    reference unchanged (and None) without a base IMU or a payload gyro."""
    if state.base_hold is None:
        return ref, None
    dq = lp.aux.hold_rate(state.sensors.aux, q_meas)
    q_r, qd_r, qdd_r = ref
    return (q_r + state.base_hold, qd_r + dq, qdd_r), state.base_hold + dq * lp.dt


def _parasitic_torque(model: PlantModel, ps):
    """(n,) N m: the cable's spring and the motor's cogging (components/drivetrain.
    parasitic_torque) from the state at the step's start, held over the step."""
    return parasitic_torque(ps.q, ps.theta, model.cable_stiffness, model.cogging_amplitude,
                            model.cogging_periods, model.gear_ratio, jnp)


class Command(NamedTuple):
    """The controller side of one control step (:func:`command`)."""

    voltage: Any        # (n,) V applied over the step (after the computation delay)
    controller: Any     # the controller's state after the step
    saturated: Any      # () bool: the controller's voltage saturated
    base_hold: Any      # (n,) rad: the inertial hold after the step (None: none)
    enc_delay: Any      # the encoder delay line after the read
    voltage_delay: Any  # the computation delay line after the step
    probe: Any = None   # (2,) V: the probed joint's controller voltage and the voltage
    #                     applied (with the loop-breaking sine), or None; probe_signal
    #                     reference: (2,) rad, the sine d and the reference it moved
    reference: Any = None  # (n,) rad: the reference angle the controller tracked


def command(lp: _Loop, period: _Period, state: LoopState, j) -> Command:
    """The controller side of control step s = k·ik_every + j: sense (the delayed
    encoders, the gyro and base IMU readings carried in ``state.sensors``), the
    reference (the predictor, the inertial hold), the controller's voltage through the
    computation delay.  Reads the sensors, the controller's and the predictor's state,
    never ``state.plant`` or the target (tests/test_isp.py poisons them)."""
    spec, dt = lp.spec, lp.dt
    t = (period.k * spec.ik_every + j).astype(lp.dtype) * dt
    ref = _reference(spec, period.new, period.old, t - period.t_k, j, lp.t_ik)
    # sense: the encoders at the start of step s, as delayed
    enc_delay, q_meas = sens.delay_step(state.sensors.enc_delay, state.sensors.q_meas, jnp)
    # control
    ref, hold = _hold(lp, state, q_meas, ref)
    j_p = spec.probe_joint
    if j_p >= 0:
        d = lp.case.probe[0] * jnp.sin((2.0 * jnp.pi) * lp.case.probe[1] * t)
    if j_p >= 0 and spec.probe_signal == "reference":   # q_r + d(t) (analysis/bandwidth.py)
        ref = (ref[0].at[j_p].add(d),) + tuple(ref[1:])
    v, cs, sat = _control(lp, state.controller, state.sensors.aux, q_meas, ref)
    probe = None
    if j_p >= 0 and spec.probe_signal == "reference":
        probe = jnp.stack([d, ref[0][j_p]])
    elif j_p >= 0:   # break the loop at the motor voltage: v_a = v_c + d(t)
        probe = jnp.stack([v[j_p], v[j_p] + d])
        v = v.at[j_p].add(d)
    v_delay, v = sens.delay_step(state.voltage_delay, v, jnp)   # computation delay
    return Command(v, cs, sat, hold, enc_delay, v_delay, probe, ref[0])


def control_step(lp: _Loop, period: _Period, state: LoopState, j):
    """Control step s = k·ik_every + j over [t, t + Δt], in stages: sense (the delayed
    encoders), control (the voltage, through the computation delay), actuate (the
    scenario's disturbance, one plant period), score (the true and the encoder-seen LOS
    error towards the true target at t + Δt, the motors' heating, the sums) and the
    auxiliary sensors' samples.  Returns (state, (e rad, LOS (3,))) (``predictor=None``),
    and the step's :class:`TraceSignals` (unstacked, ``los_error_enc`` in rad) third with
    ``spec.trace_signals``."""
    spec, case, model, dt = lp.spec, lp.case, lp.case.plant, lp.dt
    s = period.k * spec.ik_every + j
    t = s.astype(lp.dtype) * dt
    cmd = command(lp, period, state, j)
    v, cs, sat, hold, enc_delay, v_delay, probe = cmd[:7]
    # actuate
    tau_d = disturbance_torque(case.scenario, t, s, lp.seed, model.n_joints, spec.dt,
                               case.disturbance_scale)
    tau = tau_d + _parasitic_torque(model, state.plant)
    ps, info = plant_step_info(model, state.plant, v, tau, dt)
    # score
    t1 = t + dt
    tgt = _target_base(case, ps, t1, lp.phase)
    cam, los = camera_ray(model.chain, ps.q)
    err = angle_between(los, tgt - cam)
    d = tgt - cam
    e_vec = los - d / jnp.sqrt(jnp.dot(d, d))     # the error vector (small angle), rad
    # as the encoders see it: the camera ray at the measured angles (paper's metric)
    qm = _encoder_angle(lp, ps, s + 1)            # ... and of step s + 1 (carried)
    cam_e, los_e = camera_ray(model.chain, qm)
    err_enc = angle_between(los_e, tgt - cam_e)
    th = jax.tree.map(lambda x: x.astype(lp.dtype), thermal.thermal_step(
        lp.th_coef, state.thermal, model.resistance * info.current_sq_mean, jnp))
    sums = _accumulate(lp, state.sums, s + 1, t1, err, e_vec, err_enc, info, sat, th)
    if probe is not None:   # lock-in sums of the probe at its frequency (analysis/margins.py)
        if spec.probe_signal == "reference":   # the sine and the load angle after the step
            probe = jnp.stack([probe[0], ps.q[spec.probe_joint]])
        w = (2.0 * jnp.pi) * case.probe[1] * t
        on = (t >= spec.probe_settle_s).astype(lp.dtype)
        cs_ = jnp.stack([jnp.cos(w), jnp.sin(w)])
        sums = sums._replace(probe=sums.probe + on * jnp.concatenate(
            [probe[0] * cs_, probe[1] * cs_]))
    aux, aux_sums = lp.aux.step(state.sensors.aux, sums.aux, ps, s, tgt, dt)
    state = LoopState(plant=ps, thermal=th, controller=cs, voltage_delay=v_delay,
                      predictor=None, sensors=Sensors(qm, enc_delay, aux),
                      sums=sums._replace(aux=aux_sums), base_hold=hold)
    if not spec.trace_signals:
        return state, (err, los)  # LOS → az/el after decimation
    gyro = lp.aux.joint_rate(aux, qm) if lp.aux.has_gyro else None
    return state, (err, los, TraceSignals(
        q=ps.q, q_enc=qm, q_cmd=cmd.reference, qd=ps.qd, gyro=gyro, v=v,
        i=info.current_mean, tau_dist=tau_d, los_error_enc=err_enc))


def ik_update(lp: _Loop, state: LoopState, k, reading: TargetReading):
    """The IK side of period k: the solver refines the previous solution (warm start)
    towards the target ``reading`` (sim/tracking.py), and the predictor takes the
    solution (less the inertial hold); a lost target (``reading.valid`` False) keeps the
    warm start and feeds the predictor its own prediction (coasting).  Reads the
    tracker's reading, the predictor's state and the hold, never the plant or the true
    target.  Returns (predictor state after the update, sums)."""
    case = lp.case
    hold = state.base_hold   # the predictor works on IK solutions less the inertial hold
    warm = state.predictor.z1 if hold is None else state.predictor.z1 + hold
    res = lp.solver.solve(Problem(case.plant.chain, reading.point, warm),
                          jax.random.fold_in(lp.root, k), case.solver_params)
    sample = res.q if hold is None else res.q - hold
    lost = None
    if case.plant.sensors.tracker:   # coast on the prediction while the target is lost
        coast = pred.predictor_output(state.predictor, lp.t_ik)[0]
        sample = jnp.where(reading.valid, sample, coast)
        lost = state.sums.track_lost + (~reading.valid).astype(jnp.int32)
    new = pred.predictor_update(lp.p_kind, case.predictor, state.predictor, sample, lp.t_ik,
                                jnp)
    sums = state.sums._replace(
        ik_iterations=state.sums.ik_iterations + res.iterations.astype(lp.dtype),
        ik_stage_iterations=state.sums.ik_stage_iterations
        + res.stage_iterations.astype(lp.dtype),
        ik_error=state.sums.ik_error + res.error)
    if lost is not None:
        sums = sums._replace(track_lost=lost)
    return new, sums


def ik_period(lp: _Loop, state: LoopState, k):
    """IK period k: the target the tracker gives at t_k = k T (sim/tracking.py), the IK
    update (:func:`ik_update`), then the period's ``ik_every`` control steps (the inner
    scan).  Returns (state, per-step
    (e, LOS), each (ik_every, ...))."""
    spec = lp.spec
    t_k = k.astype(lp.dtype) * (spec.ik_every * lp.dt)
    reading = target_reading(lp.case.plant.sensors.tracker, lp.case, state.plant, t_k,
                             lp.phase, lp.tr_seed)
    new, sums = ik_update(lp, state, k, reading)
    step = functools.partial(control_step, lp, _Period(k, t_k, new, state.predictor))
    state, out = jax.lax.scan(step, state._replace(predictor=None, sums=sums),
                              jnp.arange(spec.ik_every))
    if spec.trace_signals:   # only the trace samples' signals leave the period
        e = spec.trace_every
        keep = slice(e - 1, None, e) if e <= spec.ik_every else slice(-1, None)
        out = out[:2] + (jax.tree.map(lambda x: x[keep], out[2]),)
    return state._replace(predictor=new), out


def _realise_base(model: PlantModel, seed) -> PlantModel:
    """The case's sample of a PSD base profile (components/base_motion.py, B2): each
    component's frequency inside its band and its phase, from the seed's hash streams;
    a fixed base or a sinusoid (``base_random`` known 0 at trace time) is left as is."""
    if is_zero(model.base_random):
        return model
    f, ph = base_motion.realise(model.base_frequency, model.base_band, model.base_random,
                                seed, base_motion.RATE_STREAM, jnp)
    fa, pa = base_motion.realise(model.base_accel_frequency, model.base_accel_band,
                                 model.base_random, seed, base_motion.ACCEL_STREAM, jnp)
    return dataclasses.replace(model, base_frequency=f, base_phase=ph,
                               base_accel_frequency=fa, base_accel_phase=pa)


def setup(spec: SimSpec, case: Case) -> tuple[_Loop, LoopState]:
    """(what the run reads, the loop state at t = 0) of one case (pure): replicate
    initial conditions from the seed, a start on the IK solution moving with the target
    (``_start``), the sensors and the motors' thermal model."""
    model = case.plant
    dt_arr = model.gravity.dtype
    if spec.controller == "stabilised" and not model.sensors.gyro:
        raise ValueError("the stabilised controller reads a payload rate gyro: set "
                         "hardware.gyro.present: true in the config")
    solver = spec.make_solver()
    seed = case.seed.astype(jnp.uint32)
    root = jax.random.key(seed)
    case = case._replace(plant=_realise_base(model, seed))
    model = case.plant

    # Replicate initial conditions from the seed: target phase, gap position, joint error.
    ic = initial_conditions(seed, model.n_joints, period_s(case.trajectory),
                            model.backlash_width, random_phase=spec.random_phase,
                            random_gap=spec.random_gap,
                            initial_error_deg=spec.initial_error_deg, dtype=dt_arr, xp=jnp)
    # Barrier: the draws are products with compile-time constants (phase = u·period);
    # without it XLA's simplifier folds 0 + phase at t = 0 and reassociates the target's
    # ω·(u·period) into u·(ω·period) in some programs but not in others (1 vs 4
    # devices), a different float32 rounding.  Values as written, same in every program.
    ic = jax.lax.optimization_barrier(ic)
    start = _start(spec, case, solver, root, ic, dt_arr)

    # Barrier: with the plant's thermal constants compiled in (batch.shared_leaves) XLA
    # folded the discretisation (T4) at compile time after rewriting it (a / c as
    # a·(1/c), products of constants reassociated) in some programs but not in others:
    # the folded d12, d21 differed in the last bit between 1 and 4 devices, and so did
    # winding_rise_max_K.  Behind the barrier every program computes it at run time, the
    # same unbatched subcomputation (no constants to fold or reassociate).
    dt = jnp.asarray(spec.dt, dt_arr)
    th_par = jax.lax.optimization_barrier(thermal.thermal_params(
        model.thermal_r1, model.thermal_r2, model.thermal_tau1, model.thermal_tau2, jnp))
    th_coef = jax.tree.map(lambda x: jnp.asarray(x, dt_arr),
                           thermal.thermal_discretise(th_par, dt, jnp))

    lp = _Loop(spec=spec, case=case, solver=solver, root=root, seed=seed, dt=dt,
               phase=ic.phase_s, p_kind=pred.predictor_index(spec.prediction),
               enc_seed=lane_seed(jax.random.fold_in(root, 1 << 21)), th_coef=th_coef,
               aux=AuxSensors(model, root, spec.dt, dt_arr),
               tr_seed=lane_seed(jax.random.fold_in(root, 1 << 26)),
               band=jnp.deg2rad(jnp.asarray(spec.settle_band_deg, dt_arr)),
               hold_steps=round(spec.settle_hold_s / spec.dt),
               start_steps=round(START_S / spec.dt), jitter_steps=window_steps(spec.dt),
               recovery=jnp.deg2rad(jnp.asarray(RECOVERY_DEG, dt_arr)))
    # every leaf batched from the start: one batching pass (static.batched_like)
    return lp, batched_like(_initial_state(lp, start), start.plant.q)


def simulate(spec: SimSpec, case: Case) -> RunMetrics | Traced:
    """Run one case (pure; jit/vmap at the edge — see batch.run_batch).

    :func:`setup`, then the nested scan — IK periods (:func:`ik_period`), each over its
    control steps (:func:`control_step`) — and the metrics from the running sums
    (``_run_metrics``); with ``spec.trace_signals`` a :class:`Traced` (the metrics, the
    same as without it, and the :class:`TraceSignals`)."""
    if spec.probe_joint >= case.plant.n_joints or (spec.probe_joint >= 0 and case.probe is None):
        raise ValueError(f"probe_joint {spec.probe_joint}: expected a joint index below "
                         f"{case.plant.n_joints} and Case.probe set")
    lp, state0 = setup(spec, case)
    state, out = jax.lax.scan(functools.partial(ik_period, lp), state0,
                              jnp.arange(spec.n_periods))
    metrics = _run_metrics(spec, lp.case.plant, lp.case, state.sums, out[0], out[1], lp.aux)
    if not spec.trace_signals:
        return metrics
    return Traced(metrics, _trace_signals(spec, out[2]))


def _trace_signals(spec: SimSpec, sig: TraceSignals) -> TraceSignals:
    """The per-period samples (n_periods, m, ...) of :func:`ik_period` as (n_trace, ...):
    every sample when the trace period divides the IK period (m samples per period),
    else each period's last step, every (trace_every / ik_every)-th period."""
    flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), sig)
    if spec.trace_every > spec.ik_every:
        r = spec.trace_every // spec.ik_every
        flat = jax.tree.map(lambda x: x[r - 1::r], flat)
    return flat._replace(los_error_enc=jnp.rad2deg(flat.los_error_enc))


def _run_metrics(spec: SimSpec, model, case: Case, sums: Sums, errs, los, aux) -> RunMetrics:
    """The run's metrics from the running sums and the per-step error/LOS outputs
    (errs (n_periods, ik_every) rad, los (n_periods, ik_every, 3))."""
    dt_arr = model.gravity.dtype
    errs = errs.reshape(-1)                                  # (n_steps,) rad, per step
    trace = jnp.rad2deg(errs[spec.trace_every - 1::spec.trace_every])
    los = los.reshape(-1, 3)[spec.trace_every - 1::spec.trace_every]
    azel = jnp.rad2deg(jnp.stack([jnp.arctan2(los[:, 1], los[:, 0]),
                                  jnp.arcsin(jnp.clip(los[:, 2], -1.0, 1.0))], axis=-1))
    N = spec.n_steps
    mean = sums.err / N
    var = jnp.maximum(sums.err_sq / N - mean * mean, 0.0)
    deg = jnp.rad2deg
    is_step = case.trajectory == STEP
    i_rms = jnp.sqrt(sums.current_sq / N)
    aux_le, aux_gyro = aux.metrics(sums.aux, N)
    jitter = 1e6 * jnp.sqrt(jnp.maximum(sums.jitter_var, 0.0)
                            / jnp.maximum(sums.jitter_n, 1.0))   # µrad, (J1)
    jitter = jnp.where(sums.jitter_n > 0, jitter, jnp.nan)
    s3 = (case.scenario == SCENARIOS.index("S3")) & (spec.duration_s >= S3_WATCH_S[1])
    rev_peak, rev_dur = reversal_metrics(sums.reversal)
    return RunMetrics(
        los_error_deg=deg(mean), los_error_sd_deg=deg(jnp.sqrt(var)),
        los_error_rms_deg=deg(jnp.sqrt(sums.err_sq / N)),
        los_error_p95_deg=deg(jnp.percentile(errs, 95.0)),   # of every step
        los_error_max_deg=deg(sums.err_max),
        window_error_deg=jnp.where(sums.window_steps > 0, deg(
            sums.window_err / jnp.maximum(sums.window_steps, 1.0)), jnp.nan),
        settling_time_s=jnp.where(is_step, sums.settle_time, jnp.nan),
        energy_abs_J=sums.work_abs, energy_pos_J=sums.work_pos,
        electrical_energy_J=sums.elec_energy,
        ik_iterations=sums.ik_iterations / spec.n_periods,
        ik_error_rad=sums.ik_error / spec.n_periods,
        ik_fabrik_iterations=sums.ik_stage_iterations[0] / spec.n_periods,
        ik_de_generations=sums.ik_stage_iterations[1] / spec.n_periods,
        ik_polish_steps=sums.ik_stage_iterations[2] / spec.n_periods,
        saturated_steps=sums.saturated,
        encoder_los_error_deg=deg(sums.enc_err / N),
        current_peak_A=jnp.max(sums.current_peak), current_rms_A=jnp.max(i_rms),
        current_rms_over_rated=jnp.max(i_rms / model.rated_current),
        electrical_power_W=sums.elec_energy / spec.duration_s,
        winding_rise_max_K=jnp.max(sums.winding_peak),
        winding_over_limit=jnp.any(sums.winding_peak > model.winding_margin).astype(dt_arr),
        load_encoder_los_error_deg=aux_le, gyro_error_rms_deg_s=aux_gyro,
        window_rms_deg=jnp.where(sums.window_steps > 0, deg(jnp.sqrt(
            sums.window_err_sq / jnp.maximum(sums.window_steps, 1.0))), jnp.nan),
        los_error_p99_deg=deg(jnp.percentile(errs[round(START_S / spec.dt):]
                                             if spec.duration_s > 2 * START_S else errs, 99.0)),
        los_jitter_10ms_urad=jitter[0], los_jitter_33ms_urad=jitter[1],
        s3_peak_deg=jnp.where(s3, deg(sums.s3_peak), jnp.nan),
        s3_recovery_s=jnp.where(s3, jnp.maximum(sums.s3_last - S3_WATCH_S[0], 0.0), jnp.nan),
        reversal_peak_deg=deg(rev_peak), reversal_duration_s=rev_dur,
        track_lost_fraction=sums.track_lost.astype(dt_arr) / spec.n_periods,
        probe_dft=(sums.probe if sums.probe is not None
                   else jnp.full(4, jnp.nan, dt_arr)),
        trace_deg=trace, los_azel_deg=azel)
