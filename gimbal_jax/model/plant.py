"""The gimbal plant: rigid chain + drive trains + encoders, stepped at the control rate.

``PlantModel`` holds the physical constants as arrays (a batch of plant
variants is a ``vmap`` over it) and the static structure (joints, sub-steps);
``PlantState`` is what evolves.  ``plant_step(model, state, voltage,
disturbance_torque, dt) -> state`` advances one control period (1 ms in the
paper) in ``model.substeps`` sub-steps of h = dt/substeps:

1. driver: V = clip(u, ±V_supply) held over the period (zero-order hold);
2. armature: exact exponential step of L di/dt = V − R i − k_e ω with ω
   frozen (L/R ≈ 32 µs ≪ h), then the driver's current limit;
3. load and rotor velocities without the contact: semi-implicit Euler of
   M(q) q̈ + h(q, q̇, t) = τ_d − τ_f, (M + h D) q̇* = M q̇ + h (τ_d − h − D q̇),
   D the friction secant damping, and of J_m ω̇ = k_t ī − τ_fm(ω);
4. backlash contact, implicit midpoint (components/backlash.py): the mean
   contact torque τ̄ over the sub-step at the midpoint of the wind-up path,
   solved in closed form per joint; its impulse h τ̄ goes to the load (all
   joints through (M + hD)⁻¹) and −a h τ̄/N to the rotor;
5. then the implicit Coulomb impulses (stiction) in hard-friction mode, the
   gear efficiency's switch η^(−s) treated as load-dependent motor friction;
6. positions: load q⁺ = q + h (q̇⁺ − Δq̇_c/2) (symplectic Euler for the rigid-body
   forces, the contact's kick Δq̇_c at its midpoint), rotor θ⁺ = θ + h(ω + ω⁺)/2
   (trapezoidal): the contact's path is that of the midpoint rule, which keeps the
   spring's energy and is stable whatever h·ω_contact;
7. base attitude R_b⁺ = R_b · exp(h [ω_b(t + h/2)]×) per sub-step in the exact scheme
   (``rigid_every = 1``); in the multirate one, whose rigid terms hold the base's
   attitude over the period anyway, once per control period, R_b⁺ = R_b ·
   exp(Δt [ω_b(t + Δt/2)]×) (one evaluation of the base's sinusoids instead of one per
   sub-step); gravity in base axes g_b = R_bᵀ g − a_b (the base's linear acceleration
   a_b felt as gravity); ω_b, ω̇_b, a_b at the midpoints (the base motion's sinusoids,
   components/base_motion.py).

Rigid-body terms, ``rigid_every`` sub-steps per evaluation (default: once per
control period).  At the start of each group of sub-steps M(q0), h(q0, q̇0, t),
∂M/∂q, ∂G/∂q and the q̇–ω_b gyroscopic matrix are evaluated in closed form
(dynamics.rigid_linearisation: one forward-mode pass per joint) and continued
to first order over the group (dynamics.linearised_components): the exact
dynamics of a Lagrangian with M linear and V quadratic in q, so the scheme
stays energy-consistent — tests/test_plant.py measures 4.4e-4 of the exchanged
energy over 8 s for the free lossless plant (4.0e-4 exact).  ``rigid_every = 1``
is the exact scheme: M and h from the autodiff Lagrangian at every sub-step
(about 10× slower closed-loop throughput, reports/benchmarks/sim.md).

Disturbance torques act on the load side of the joint axes (paper Table 2).

Not modelled: joint hard stops (limits are the controller's business), the
rotors' coupling to their stators' rotation (rotor energy uses the rate
relative to the stator; the neglected terms are ≤ N·J_m/I_load ≈ 0.05 % here),
motor rotor gyroscopics, cogging, PWM ripple, thermal drift of R.
"""
from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

import jax
import jax.numpy as jnp

from ..components.drive_substep import (DriveState, JointArrays, drive_params, drive_substep,
                                        two_sum)
from ..components import base_motion as _base_motion
from ..components.plant_arrays import plant_arrays_from_config
from .chain import Chain, chain_from_config
from .drivetrain import backlash_energy
from .smallmat import inv_components, matvec
from .static import batched_like, is_zero
from .dynamics import (Bodies, RigidLinearisation, kinetic_energy, linearised_components,
                       potential_energy, rigid_body_terms, rigid_linearisation)

__all__ = ["PlantModel", "PlantState", "StepInfo", "base_gravity", "base_rate", "two_sum", "magnetic_energy",
           "plant_energy", "plant_init", "plant_model_from_config", "plant_model_to_numpy",
           "plant_rollout", "plant_step", "plant_step_info"]


def _tracker(tr) -> tuple:
    """A ``hardware.tracker`` section as (frame rate Hz, latency frames, centroid noise
    rad, half field of view rad); () for the ideal tracker."""
    if tr.kind == "ideal":
        return ()
    noise = tr.centroid_noise_px * tr.pixel_pitch_um * 1e-6 / (tr.focal_length_mm * 1e-3)
    return (float(tr.frame_rate_hz), int(tr.latency_frames), float(noise),
            math.radians(tr.field_of_view_deg) / 2.0)


@dataclasses.dataclass(frozen=True)
class Sensors:
    """The plant's sensors besides the motor encoder's counts (static structure: a
    change recompiles).  Delays in s (whole control periods in the loop); the load
    encoder absent when ``load_encoder_bits`` = 0; the payload rate gyro absent when
    ``gyro`` is empty, else (noise density rad/s/√Hz, bias SD rad/s, bias random walk
    rad/s/√s, bandwidth Hz, full scale rad/s, LSB rad/s), components/sensors.py; the
    base IMU (``hardware.base_imu``) likewise in ``base_imu`` (three base axes), with
    its attitude error SD ``base_attitude_error`` (rad per axis); the target tracker
    ``tracker`` () for the ideal one, else :func:`_tracker`'s tuple; the payload gyro's
    ``gyro_errors`` (misalignment SD rad, scale-factor SD, g-sensitivity (rad/s)/(m/s²))."""

    encoder_delay_s: float = 0.0
    load_encoder_bits: int = 0
    load_encoder_noise_counts: float = 0.0
    load_encoder_delay_s: float = 0.0
    gyro: tuple = ()
    gyro_delay_s: float = 0.0
    base_imu: tuple = ()
    base_imu_delay_s: float = 0.0
    base_attitude_error: float = 0.0
    tracker: tuple = ()
    gyro_errors: tuple = (0.0, 0.0, 0.0)

    @classmethod
    def from_config(cls, hw) -> "Sensors":
        d = math.pi / 180.0
        gy, le, bi = hw.gyro, hw.load_encoder, hw.base_imu
        rate_sensor = lambda g: (
            g.noise_density_deg_s_rthz * d, g.bias_deg_s * d,
            g.bias_random_walk_deg_s_rts * d, g.bandwidth_hz, g.full_scale_deg_s * d,
            g.resolution_deg_s * d)
        gyro = rate_sensor(gy) if gy.present else ()
        imu = rate_sensor(bi) if bi.present else ()
        return cls(encoder_delay_s=float(hw.encoder.delay_s),
                   load_encoder_bits=int(le.bits) if le.present else 0,
                   load_encoder_noise_counts=float(le.noise_counts),
                   load_encoder_delay_s=float(le.delay_s), gyro=tuple(float(x) for x in gyro),
                   gyro_delay_s=float(gy.delay_s), base_imu=tuple(float(x) for x in imu),
                   base_imu_delay_s=float(bi.delay_s) if bi.present else 0.0,
                   base_attitude_error=float(bi.attitude_error_deg) * d if bi.present else 0.0,
                   tracker=_tracker(hw.tracker),
                   gyro_errors=(math.radians(gy.misalignment_deg), float(gy.scale_factor_error),
                                math.radians(gy.g_sensitivity_deg_s_per_g) / 9.80665))


@dataclasses.dataclass(frozen=True)
class PlantModel:
    """Physical constants of the plant (arrays) and its static structure.

    chain:  kinematic chain (geometry.py); bodies: link rigid bodies (dynamics.py)
    gravity:          (3,) m/s^2, base axes at t = 0 (the inertial frame)
    base_amplitude, base_frequency, base_band, base_phase: (3, K) rad/s, Hz, –, rad:
        the base's angular rate as K sinusoids per base axis (components/base_motion.py
        BaseArrays, B1/B2; (3,) is read as K = 1); a PSD profile's frequencies and
        phases are drawn per case (``base_random`` 1.0) by ``sim.loop.simulate``
    base_accel_amplitude, base_accel_frequency, base_accel_band, base_accel_phase:
        (3, K) m/s², Hz, –, rad: the base's linear acceleration, likewise (it acts
        through the bodies' mass imbalance: gravity R_bᵀ g − a_b, :func:`base_gravity`)
    base_random: () 1.0 where the base motion is a PSD profile drawn per case
    resistance (Ω), inductance (H), torque_constant (N m/A), back_emf (V s/rad),
    rotor_inertia (kg m^2, motor shaft), motor_coulomb (N m, motor shaft = k_t I_0):
        (n,) per joint
    gear_ratio (–), efficiency (–), backlash_width (rad total, load),
    backlash_stiffness (N m/rad), backlash_damping (N m s/rad): (n,)
    viscous (N m s/rad), coulomb, stribeck (N m), stribeck_velocity (rad/s): (n,) load
    friction_smooth: () 1.0 for tanh, 0.0 for sign; friction_width: () rad/s at the load
    supply_voltage (V), current_limit (A): (n,) driver
    encoder_counts_per_rev (C·Q), encoder_on_motor (1.0 motor / 0.0 load),
    encoder_noise_counts (SD): (n,)
    rated_current (A, max continuous), thermal_r1 / thermal_r2 (K/W winding–housing /
        housing–ambient), thermal_tau1 / thermal_tau2 (s), winding_margin (K, max
        winding temperature − ambient): (n,) motor thermal data (components/thermal.py)
    cable_stiffness (N m/rad, load side, about q = 0), cogging_amplitude (N m at the
        motor shaft), cogging_periods (cycles per motor turn), encoder_eccentricity (rad
        of the encoder's shaft, once per revolution): (n,) unmodelled-dynamics terms,
        0 = off (sim/loop._parasitic_torque, model/encoders.py)
    sensors: static :class:`Sensors` (delays, load encoder, payload rate gyro)
    substeps: static int, sub-steps per control period
    rigid_every: static int, sub-steps per rigid-body evaluation (divides substeps;
        the config default is substeps, i.e. once per control period; 1 = exact)
    """

    chain: Chain
    bodies: Bodies
    gravity: jnp.ndarray
    base_amplitude: jnp.ndarray
    base_frequency: jnp.ndarray
    base_band: jnp.ndarray
    base_phase: jnp.ndarray
    base_accel_amplitude: jnp.ndarray
    base_accel_frequency: jnp.ndarray
    base_accel_band: jnp.ndarray
    base_accel_phase: jnp.ndarray
    base_random: jnp.ndarray
    resistance: jnp.ndarray
    inductance: jnp.ndarray
    torque_constant: jnp.ndarray
    back_emf: jnp.ndarray
    rotor_inertia: jnp.ndarray
    motor_coulomb: jnp.ndarray
    gear_ratio: jnp.ndarray
    efficiency: jnp.ndarray
    backlash_width: jnp.ndarray
    backlash_stiffness: jnp.ndarray
    backlash_damping: jnp.ndarray
    viscous: jnp.ndarray
    coulomb: jnp.ndarray
    stribeck: jnp.ndarray
    stribeck_velocity: jnp.ndarray
    friction_smooth: jnp.ndarray
    friction_width: jnp.ndarray
    supply_voltage: jnp.ndarray
    current_limit: jnp.ndarray
    encoder_counts_per_rev: jnp.ndarray
    encoder_on_motor: jnp.ndarray
    encoder_noise_counts: jnp.ndarray
    rated_current: jnp.ndarray
    thermal_r1: jnp.ndarray
    thermal_r2: jnp.ndarray
    thermal_tau1: jnp.ndarray
    thermal_tau2: jnp.ndarray
    winding_margin: jnp.ndarray
    cable_stiffness: jnp.ndarray
    cogging_amplitude: jnp.ndarray
    cogging_periods: jnp.ndarray
    encoder_eccentricity: jnp.ndarray
    substeps: int = 10
    rigid_every: int = 1
    sensors: Sensors = Sensors()

    @property
    def n_joints(self) -> int:
        return self.chain.n_joints

    def replace(self, **changes) -> "PlantModel":
        """A copy with some fields replaced (arrays are converted to the model dtype)."""
        dtype = self.gravity.dtype
        conv = {k: (v if k in ("chain", "bodies") + _META_FIELDS else jnp.asarray(v, dtype))
                for k, v in changes.items()}
        return dataclasses.replace(self, **conv)


_META_FIELDS = ("substeps", "rigid_every", "sensors")
_DATA_FIELDS = tuple(f.name for f in dataclasses.fields(PlantModel) if f.name not in _META_FIELDS)
jax.tree_util.register_dataclass(PlantModel, data_fields=list(_DATA_FIELDS),
                                 meta_fields=list(_META_FIELDS))


class PlantState(NamedTuple):
    """What evolves.  q, qd: (n,) rad, rad/s load (joint) angles and rates;
    theta, omega: (n,) rad, rad/s motor shaft angle and speed; current: (n,) A;
    t: () s; base_rotation: (3, 3) base frame in the inertial frame.
    q_lo, theta_lo (n,), t_lo (): the low parts of the compensated sums
    q + q_lo, θ + θ_lo, t + t_lo (TwoSum, Knuth): in float32, adding 80k
    sub-steps of h·q̇ to q ≈ 7 rad, or of 1e-4 s to t ≈ 8 s, would otherwise
    lose ~1e-4 rad and 0.14 % of the time to rounding."""

    q: jnp.ndarray
    qd: jnp.ndarray
    theta: jnp.ndarray
    omega: jnp.ndarray
    current: jnp.ndarray
    t: jnp.ndarray
    base_rotation: jnp.ndarray
    q_lo: jnp.ndarray
    theta_lo: jnp.ndarray
    t_lo: jnp.ndarray


class StepInfo(NamedTuple):
    """What the closed loop needs from one control period, (n,) per joint.

    tau_drive:        N m, mean torque the drive applies to the load (backlash contact)
    work_abs_J:       J, ∫|τ_c q̇| dt over the period (energy_abs_J per step)
    work_pos_J:       J, ∫max(τ_c q̇, 0) dt (energy_pos_J per step)
    elec_energy_J:    J, ∫V i dt at the motor terminals (negative when regenerating)
    elec_energy_pos_J: J, ∫max(V i, 0) dt (drawn from the supply)
    current_mean:     A, mean armature current
    current_sq_mean:  A², mean of the squared sub-step mean currents (copper loss R·this)
    voltage:          V, terminal voltage after saturation
    voltage_saturated: bool, |command| > supply
    current_limited:   bool, the current limit acted in some sub-step
    """

    tau_drive: jnp.ndarray
    work_abs_J: jnp.ndarray
    work_pos_J: jnp.ndarray
    elec_energy_J: jnp.ndarray
    elec_energy_pos_J: jnp.ndarray
    current_mean: jnp.ndarray
    current_sq_mean: jnp.ndarray
    voltage: jnp.ndarray
    voltage_saturated: jnp.ndarray
    current_limited: jnp.ndarray


# --------------------------------------------------------------------------- build

def plant_model_from_config(config, dtype=None) -> PlantModel:
    """Build a :class:`PlantModel` from a validated top-level ``Config`` (the shared
    config → arrays builder, components/plant_arrays.py).

    ``dtype`` defaults to JAX's default float (float32, or float64 under x64).
    Raises ConfigError (``plant.bodies``) when the bodies do not match the joints.
    """
    a = plant_arrays_from_config(config)
    arr = lambda x: jnp.asarray(x, dtype=dtype)
    meta = {"substeps": int(a.pop("substeps")), "rigid_every": int(a.pop("rigid_every")),
            "sensors": Sensors.from_config(config.hardware)}
    bodies = Bodies(mass=arr(a.pop("mass")), com=arr(a.pop("com")),
                    inertia=arr(a.pop("inertia")))
    return PlantModel(chain=chain_from_config(config.gimbal, dtype=dtype), bodies=bodies,
                      **{k: arr(v) for k, v in a.items()}, **meta)


def plant_model_to_numpy(model: PlantModel) -> dict:
    """The model as a flat dict of float64 NumPy arrays (+ ``substeps`` int), the
    input of the NumPy twin ``gimbal_jax.twin.plant``."""
    out = {k: np.asarray(v, dtype=np.float64) for k, v in model.chain._asdict().items()}
    out.update({k: np.asarray(v, dtype=np.float64) for k, v in model.bodies._asdict().items()})
    for name in _DATA_FIELDS:
        if name not in ("chain", "bodies"):
            out[name] = np.asarray(getattr(model, name), dtype=np.float64)
    out["substeps"] = int(model.substeps)
    out["rigid_every"] = int(model.rigid_every)
    return out


def plant_init(model: PlantModel, q0=None, qd0=None) -> PlantState:
    """Rest state (or q0, qd0 (n,)) with the motors aligned: θ = N q, ω = N q̇, i = 0."""
    dtype = model.gravity.dtype
    n = model.n_joints
    q = jnp.zeros(n, dtype) if q0 is None else jnp.asarray(q0, dtype)
    qd = jnp.zeros(n, dtype) if qd0 is None else jnp.asarray(qd0, dtype)
    return PlantState(q=q, qd=qd, theta=model.gear_ratio * q, omega=model.gear_ratio * qd,
                      current=jnp.zeros(n, dtype), t=jnp.zeros((), dtype),
                      base_rotation=jnp.eye(3, dtype=dtype), q_lo=jnp.zeros(n, dtype),
                      theta_lo=jnp.zeros(n, dtype), t_lo=jnp.zeros((), dtype))


# --------------------------------------------------------------------------- physics

def base_rate(model: PlantModel, t) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(ω_b, ω̇_b) (3,) rad/s, rad/s^2 in base axes: Σ_k A sin(2π f t + φ), (B1).  A base
    known at trace time to be still (every amplitude 0: a fixed-base batch's shared
    leaves, model/static.py) gives NumPy zeros, known in turn: the terms they scale
    (the base-rate columns of the rigid-body terms, the gyros' base rate) are skipped."""
    if is_zero(model.base_amplitude):
        zero = np.zeros(3, jnp.result_type(model.base_amplitude))
        return zero, zero
    return _base_motion.rate(model.base_amplitude, model.base_frequency, model.base_phase,
                             t, jnp)


def base_gravity(model: PlantModel, base_rotation, t) -> jnp.ndarray:
    """g_eff (3,) m/s², base axes: R_bᵀ g − a_b(t), the gravity the bodies feel on an
    accelerating base (a_b the base's linear acceleration, components/base_motion.py)."""
    g = matvec(base_rotation.T, model.gravity)
    if is_zero(model.base_accel_amplitude):   # no linear base motion, known at trace time
        return g
    return g - _base_motion.accel(model.base_accel_amplitude, model.base_accel_frequency,
                                  model.base_accel_phase, t, jnp)


def _so3_exp(phi: jnp.ndarray) -> jnp.ndarray:
    """exp([φ]×) (3, 3), Rodrigues: I + (sin θ/θ) K + ((1 − cos θ)/θ²) K², θ = |φ|."""
    th2 = jnp.dot(phi, phi)
    small = th2 < 1e-12
    th = jnp.sqrt(jnp.where(small, 1.0, th2))
    a = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)
    b = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / (th * th))
    k = jnp.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]],
                  dtype=phi.dtype)
    return jnp.eye(3, dtype=phi.dtype) + a * k + b * _so3_mul(k, k)


so3_exp = _so3_exp   # public: the sensors' attitude errors (sim/sensing.py)


def _so3_mul(A, B):
    """A @ B for 3×3 matrices, elementwise (fuses under vmap; see smallmat.py)."""
    return jnp.sum(A[:, :, None] * B[None, :, :], axis=1)


def _linearise(model: PlantModel, state: PlantState, h, k0, r):
    """Rigid-body terms at the state (start of sub-step k0) for the next r sub-steps:
    base rate at the group's midpoint time, gravity in base axes at its start."""
    wb, wbd = base_rate(model, state.t + (state.t_lo + (k0 + 0.5 * r) * h))
    g_base = base_gravity(model, state.base_rotation,   # R_bᵀ g − a_b
                          state.t + (state.t_lo + (k0 + 0.5 * r) * h))
    return rigid_linearisation(model.chain, model.bodies, state.q, state.qd, wb, wbd, g_base)


def _substep(model: PlantModel, state: PlantState, d, voltage, tau_dist, h, k, lin,
             attitude: bool = True):
    """Sub-step k (from the period start ``state.t``) of length h (s): the drive
    sub-step of components/drive_substep.py (steps 2–6 of the module docstring) with
    the rigid terms from ``lin``: a :class:`RigidLinearisation` of the group, or the
    exact (M (n, n), h (n,)) of this sub-step; then the base attitude (step 7).
    d: the period's ``DriveParams``.  Returns (state, per-sub-step diagnostics)."""
    joints = JointArrays(jnp, model.n_joints)
    # Rigid terms per component (M[i][j] separate arrays): see smallmat.inv_components.
    q, qd = joints.split(state.q), joints.split(state.qd)
    if isinstance(lin, RigidLinearisation):
        M, bias = linearised_components(lin, q, qd)
    else:  # exact (M (n, n), h (n,)) at this sub-step
        M, bias = [joints.split(row) for row in lin[0]], joints.split(lin[1])
    x = DriveState(state.q, state.qd, state.theta, state.omega, state.current, state.q_lo,
                   state.theta_lo)
    x, diag = drive_substep(d, x, voltage, tau_dist, M, bias, inv_components, joints)
    if is_zero(model.base_amplitude) or not attitude:   # fixed base (static.py), or the
        rot = state.base_rotation                       # attitude advanced per period
    else:   # base attitude at the sub-step's midpoint rate
        wb, _ = base_rate(model, state.t + (state.t_lo + (k + 0.5) * h))
        rot = _so3_mul(state.base_rotation, _so3_exp(h * wb))
    new = state._replace(q=x.q, qd=x.qd, theta=x.theta, omega=x.omega, current=x.current,
                         base_rotation=rot, q_lo=x.q_lo, theta_lo=x.theta_lo)
    return new, tuple(diag)


def plant_step_info(model: PlantModel, state: PlantState, voltage, disturbance_torque,
                    dt) -> tuple[PlantState, StepInfo]:
    """Advance one control period ``dt`` (s) and report :class:`StepInfo`.

    voltage: (n,) V commanded (clipped to ±supply); disturbance_torque: (n,) N m
    on the load side of each joint axis; both held over the period.
    """
    dtype = state.q.dtype
    voltage = jnp.asarray(voltage, dtype)
    v_sat = jnp.clip(voltage, -model.supply_voltage, model.supply_voltage)
    tau_d = jnp.asarray(disturbance_torque, dtype)
    h = jnp.asarray(dt, dtype) / model.substeps
    d = drive_params(vars(model), h, JointArrays(jnp, model.n_joints))

    r = min(model.rigid_every, model.substeps)
    if model.substeps % r:
        raise ValueError(f"rigid_every ({model.rigid_every}) must divide substeps "
                         f"({model.substeps})")
    # Per-sub-step diagnostics are summed in the carry (no (substeps, n) outputs).
    zero = jnp.zeros_like(state.q)
    acc0 = batched_like((zero, zero, zero, zero, zero, zero, zero,
                         jnp.zeros(state.q.shape, bool)), state.q)  # one batching pass

    def add(acc, d):
        return tuple(a | b if a.dtype == bool else a + b for a, b in zip(acc, d))

    if r == 1:  # exact: M(q), h(q, q̇, t) from the Lagrangian at every sub-step's state
        def body(c, k):
            s, acc = c
            wb, wbd = base_rate(model, s.t + (s.t_lo + (k + 0.5) * h))
            g_base = base_gravity(model, s.base_rotation, s.t + (s.t_lo + (k + 0.5) * h))
            rigid = rigid_body_terms(model.chain, model.bodies, s.q, s.qd, wb, wbd, g_base)
            s, diag = _substep(model, s, d, v_sat, tau_d, h, k, rigid)
            return (s, add(acc, diag)), None

        (state, acc), _ = jax.lax.scan(body, (state, acc0),
                                       jnp.arange(model.substeps, dtype=dtype))
    else:
        # Multirate: rigid-body terms and their q-derivatives once per group of r
        # sub-steps at its start, continued to first order (dynamics.linearised_components).
        def group(c, k0):
            lin = _linearise(model, c[0], h, k0, r)

            def body(c, k):
                s, acc = c
                s, diag = _substep(model, s, d, v_sat, tau_d, h, k, lin, attitude=False)
                return (s, add(acc, diag)), None

            return jax.lax.scan(body, c, k0 + jnp.arange(r, dtype=dtype))[0], None

        starts = jnp.arange(0, model.substeps, r, dtype=dtype)
        t_mid = state.t + (state.t_lo + 0.5 * jnp.asarray(dt, dtype))
        rot0 = state.base_rotation
        (state, acc), _ = jax.lax.scan(group, (state, acc0), starts)
        if not is_zero(model.base_amplitude):   # the attitude once per period (step 7)
            wb, _ = base_rate(model, t_mid)
            rot = _so3_mul(rot0, _so3_exp(jnp.asarray(dt, dtype) * wb))
            # one Newton step of the polar decomposition, R (3I − RᵀR)/2: keeps R
            # orthonormal to second order in its float rounding over long runs
            rot = 0.5 * _so3_mul(rot, 3.0 * jnp.eye(3, dtype=dtype) - _so3_mul(rot.T, rot))
            state = state._replace(base_rotation=rot)
    t_hi, t_lo = two_sum(state.t, state.t_lo, jnp.asarray(dt, dtype))  # t ← t + dt
    state = state._replace(t=t_hi, t_lo=t_lo)
    tau_c, w_abs, w_pos, e_el, e_pos, i_mean, i_sq, limited = acc
    inv_k = 1.0 / model.substeps
    info = StepInfo(tau_drive=tau_c * inv_k, work_abs_J=w_abs, work_pos_J=w_pos,
                    elec_energy_J=e_el, elec_energy_pos_J=e_pos, current_mean=i_mean * inv_k,
                    current_sq_mean=i_sq * inv_k,
                    voltage=v_sat, voltage_saturated=jnp.abs(voltage) > model.supply_voltage,
                    current_limited=limited)
    return state, info


def plant_step(model: PlantModel, state: PlantState, voltage, disturbance_torque,
               dt) -> PlantState:
    """Advance one control period; see :func:`plant_step_info`."""
    return plant_step_info(model, state, voltage, disturbance_torque, dt)[0]


def plant_rollout(model: PlantModel, state: PlantState, voltages, disturbances, dt):
    """Open-loop run: voltages, disturbances (T, n) per control period.

    Returns (final state, states (T, …) after each period, infos (T, …)).
    """
    def body(s, u):
        s, info = plant_step_info(model, s, u[0], u[1], dt)
        return s, (s, info)

    final, (states, infos) = jax.lax.scan(body, state, (voltages, disturbances))
    return final, states, infos


# --------------------------------------------------------------------------- energy

def plant_energy(model: PlantModel, state: PlantState) -> jnp.ndarray:
    """Total mechanical energy (J): links' T + V (inertial frame, gravity), rotors'
    ½ J_m ω², backlash contact springs.  Excludes the inductors' ½ L i²."""
    wb, _ = base_rate(model, state.t + state.t_lo)
    g_base = state.base_rotation.T @ model.gravity
    t_links = kinetic_energy(model.chain, model.bodies, state.q, state.qd, wb)
    v_links = potential_energy(model.chain, model.bodies, state.q, g_base)
    t_rotor = 0.5 * jnp.sum(model.rotor_inertia * state.omega ** 2)
    spring = jnp.sum(backlash_energy(state.theta / model.gear_ratio - state.q,
                                     model.backlash_width, model.backlash_stiffness))
    return t_links + v_links + t_rotor + spring


def magnetic_energy(model: PlantModel, state: PlantState) -> jnp.ndarray:
    """½ Σ L i² (J) stored in the armature inductances."""
    return 0.5 * jnp.sum(model.inductance * state.current ** 2)
