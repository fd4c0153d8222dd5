"""The controllers (components/controller.py, components/stabilised.py) under
``jax.numpy``, their default gains, and the ``controller:`` config section → arrays."""
from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from ..components import controller as _shared
from ..components.controller import ControllerState, Gains
from ..components.predictor import PredictorParams, predictor_index, PREDICTORS
from ..components.stabilised import StabGains


def default_gains(n_joints: int = 2, dtype=None) -> Gains:
    """Default gains (components/controller.py ``DEFAULT_GAINS``, where their grid is
    described) as (n_joints,) arrays."""
    return Gains(**{k: jnp.full((n_joints,), v, dtype) for k, v in _shared.DEFAULT_GAINS.items()})


#: hand-set stabilised design (no tuning): rate-loop crossover f_w = 40 Hz at 1 kHz
#: (1/25 of the sample rate: ~30° of phase left for the sample-and-hold, the gyro's
#: filter and a one-period delay), track loop a quarter of it, PI zeros a factor 8
#: below each crossover; feed-forward of rate, acceleration, gravity and friction on.
HAND_SET_RATE_HZ = 40.0
#: the reference governor's bandwidth (components/stabilised.py (C0)): it smooths the
#: setpoint's steps at the 50 Hz IK updates within ~1/(2π·50 Hz) = 3 ms
HAND_SET_REF_HZ = 50.0
#: the governor's acceleration limit as a fraction of the stall acceleration: the rest
#: is the feedback's headroom (measured on moving45's instant reversals, two_axis_
#: stabilised.yaml: 0.5 left ~250 saturated steps per 8 s run, 0.25 about 30)
ACCEL_FRACTION = 0.25


def nominal_model(plant) -> dict:
    """The controller's model of the plant (load side, per joint, NumPy (n,)):
    inertia_n = M_jj(q = 0) + N² J_m; coulomb_n = F_c + N k_t I_0 (bearing + motor
    friction); viscous_n = b; fric_width = the plant's tanh width (or 1e-3 rad/s)."""
    import jax

    from ..compiled import cached
    from ..model.dynamics import mass_matrix

    n = plant.n_joints
    # jitted with the chain's values traced: one compile per chain structure and dtype,
    # bit-identical to the op-by-op hessian (measured on every shipped config, float32
    # and 64), which costs ~100 XLA compiles (3-6 s) the first time in a process
    mm = cached(("nominal_mass_matrix",), lambda: jax.jit(mass_matrix))
    M = np.asarray(mm(plant.chain, plant.bodies, jnp.zeros(n, plant.gravity.dtype)))
    N = np.asarray(plant.gear_ratio, float)
    inertia = np.diag(M) + N * N * np.asarray(plant.rotor_inertia, float)
    coulomb = np.asarray(plant.coulomb, float) + N * np.asarray(plant.motor_coulomb, float)
    width = float(np.asarray(plant.friction_width)) or 1e-3
    return dict(inertia_n=inertia, coulomb_n=coulomb,
                viscous_n=np.asarray(plant.viscous, float) + 0.0 * inertia,
                fric_width=np.full(n, max(width, 1e-4)))


def rate_limit(plant) -> float:
    """rad/s: 80 % of the payload gyro's full scale (the rate loop's sensor must not
    clip), or 4 rad/s without a gyro."""
    gy = plant.sensors.gyro
    return 0.8 * float(gy[4]) if gy else 4.0


def stall_torque(plant) -> np.ndarray:
    """(n,) N m at the load: N k_t V_supply / R (the motor at rest, full voltage)."""
    f = lambda k: np.asarray(getattr(plant, k), float)
    return f("gear_ratio") * f("torque_constant") * f("supply_voltage") / f("resistance")


def default_stab_gains(plant, dt: float, dtype=None) -> StabGains:
    """The hand-set stabilised gains: HAND_SET_RATE_HZ, and a reference governor of
    HAND_SET_REF_HZ limited to ACCEL_FRACTION of the stall acceleration (stall torque
    over the nominal inertia)."""
    n = plant.n_joints
    nom = nominal_model(plant)
    w_r = 2.0 * math.pi * HAND_SET_RATE_HZ
    w_p = w_r / 4.0
    f = lambda x: np.full(n, x, float)
    vals = dict(kp_pos=f(w_p), ki_pos=f(w_p * w_p / 8.0), k_ff=f(1.0),
                kp_rate=f(w_r), ki_rate=f(w_r * w_r / 8.0), k_acc=f(1.0), dob_hz=f(0.0),
                k_grav=f(1.0), k_fric=f(1.0), omega_max=f(rate_limit(plant)),
                v_max=np.asarray(plant.supply_voltage, float) + 0.0, **nom,
                ref_hz=f(HAND_SET_REF_HZ),
                accel_max=ACCEL_FRACTION * stall_torque(plant) / nom["inertia_n"])
    return StabGains(**{k: jnp.asarray(vals[k], dtype) for k in StabGains._fields})


@dataclasses.dataclass(frozen=True)
class ControllerSetup:
    """What the ``controller:`` section gives a simulation: kind, predictor (static,
    part of SimSpec), computation delay (s, static), and the gain/predictor arrays
    (part of each Case)."""

    kind: str
    predictor: str
    computation_delay_s: float
    gains: object
    predictor_params: PredictorParams


def controller_from_config(cfg, plant, dt: float, dtype=None) -> ControllerSetup:
    """The controller of a config: defaults for every gain the file leaves out."""
    c = cfg.controller
    n = plant.n_joints
    dtype = dtype or plant.gravity.dtype
    base = default_gains(n, dtype) if c.kind == "cascaded_pi" else default_stab_gains(plant, dt,
                                                                                      dtype)
    given = c.gain_values(n)
    gains = base._replace(**{k: jnp.asarray(v, dtype) for k, v in given.items()})
    pp = c.predictor_params
    params = PredictorParams(alpha=jnp.full(n, pp.alpha, dtype), beta=jnp.full(n, pp.beta, dtype),
                             tracking_index=jnp.full(n, pp.tracking_index, dtype))
    pred = PREDICTORS[predictor_index(c.predictor)]
    return ControllerSetup(c.kind, pred, float(c.computation_delay_s), gains, params)


def gain_fields(kind: str) -> tuple:
    return Gains._fields if kind == "cascaded_pi" else StabGains._fields


def controller_init(q0: jnp.ndarray) -> ControllerState:
    return _shared.controller_init(q0, jnp)


def controller_step(g: Gains, s: ControllerState, q_meas, q_ref, omega_ff, dt,
                    gear_ratio, back_emf):
    """One control period: returns (voltage (n,) V, state, saturated (n,) bool)."""
    return _shared.controller_step(g, s, q_meas, q_ref, omega_ff, dt, gear_ratio, back_emf, jnp)
