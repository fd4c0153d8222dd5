"""A stepped NumPy gimbal for the device side (no JAX): the plant twin behind an
object with ``step(voltage, dt)`` and ``encoder()``, as a virtual device drives it.

:class:`PlantTwin` runs the full plant twin (:mod:`gimbal_jax.twin.plant`);
:class:`KinematicPlant` has ideal actuators (the joint angle is the clamped
reference), to measure the link and the host loop rather than the gimbal.
"""
from __future__ import annotations

import numpy as np

from ..components import disturbances as _dist
from ..components.drivetrain import parasitic_torque
from ..components.plant_arrays import encoder_decoding_from_arrays
from . import plant as P

__all__ = ["KinematicPlant", "PlantTwin"]


class PlantTwin:
    """The one place that calls the NumPy plant twin (``twin.plant``):
    ``params_from_config``, ``init``, ``step_info``, ``encoder_reading``.

    substeps: optional override of ``plant.substeps`` (fewer is faster and less
    accurate; ``rigid_every`` is reduced to divide it).

    scenario: a disturbance scenario of paper Table 2 (``none``, ``S1``, ``S2``, ``S3``)
    played on the structure as the simulator plays it: at each step the load-side
    torque of components/disturbances.py at the plant's own clock (t = ``steps`` · dt,
    control step ``steps``, counted from power-up; a firmware reset does not restart
    it), S2 drawn with ``scenario_seed`` (uint32) as a sweep's seed.  ``base`` (a
    moving platform) is not a torque: refused."""

    def __init__(self, config, q0=None, substeps: int | None = None, seed: int | None = None,
                 scenario: str = "none", scenario_seed: int = 0):
        p = P.params_from_config(config)
        if substeps is not None:
            k = int(substeps)
            p["substeps"] = k
            r = min(int(p.get("rigid_every", 1)), k)
            while k % r:
                r -= 1
            p["rigid_every"] = r
        self.params = p
        self.decoding = encoder_decoding_from_arrays(p)
        self.n = p["origins"].shape[0]
        self.rng = np.random.default_rng(seed) if seed is not None else None
        self.state = P.init(p, np.zeros(self.n) if q0 is None else q0)
        self.voltage = np.zeros(self.n)
        self.current = np.zeros(self.n)
        self._parasitic = bool(np.any(p.get("cable_stiffness", 0.0))
                               or np.any(p.get("cogging_amplitude", 0.0)))
        k = _dist.scenario_index(scenario)
        if k == _dist.BASE:
            raise ValueError("scenario 'base' moves the platform, not a torque on the joints: "
                             "the device's plant twin plays none, S1, S2 or S3")
        self.scenario = k
        self.scenario_seed = int(scenario_seed) & 0xFFFFFFFF
        #: control periods stepped since power-up: the disturbance's clock
        self.steps = 0
        #: the disturbance torque (n,) N·m of the last step
        self.torque = np.zeros(self.n)

    def disturbance(self, dt: float) -> np.ndarray:
        """(n,) N·m on the load side at this step (components/disturbances.py, the one law)."""
        if self.scenario == _dist.NONE:
            return np.zeros(self.n)
        return np.asarray(_dist.disturbance_torque(
            np.int32(self.scenario), np.float64(self.steps * dt), self.steps,
            np.uint32(self.scenario_seed), self.n, float(dt), 1.0, np), float)

    def step(self, voltage, dt: float):
        p, st = self.params, self.state
        tau = (parasitic_torque(st.q, st.theta, p["cable_stiffness"], p["cogging_amplitude"],
                                p["cogging_periods"], p["gear_ratio"], np)
               if self._parasitic else np.zeros(self.n))   # the cable and cogging, as sim/
        if self.scenario != _dist.NONE:
            self.torque = self.disturbance(dt)
            tau = tau + self.torque
        self.steps += 1
        self.state, info = self._step_info(p, st, voltage, tau, dt)
        self.voltage = np.asarray(info.voltage, float)
        self.current = np.asarray(info.current_mean, float)

    @staticmethod
    def _step_info(p, st, voltage, tau, dt):
        """One period of the plant (``twin.plant.step_info``; firmware/native_plant.py's
        ``NativePlantTwin`` runs it in native code)."""
        return P.step_info(p, st, voltage, tau, dt)

    def encoder(self):
        """(counts (n,) int, load angle (n,) rad)."""
        noisy = self.rng if float(np.max(self.params["encoder_noise_counts"])) > 0 else None
        return P.encoder_reading(self.params, self.state, noisy)

    @property
    def q(self):
        return self.state.q

    @property
    def qd(self):
        return self.state.qd

    def counts_to_angle(self, counts):
        """(n,) rad of load angle for (n,) counts (components EncoderDecoding)."""
        return self.decoding.angle(counts)


class KinematicPlant(PlantTwin):
    """Ideal actuators (the joint angle is the clamped reference, no dynamics): a cheap
    stand-in that measures the link and the host loop, not the gimbal.  It feels no
    torque: a disturbance scenario other than ``none`` is refused."""

    def __init__(self, config, q0=None, substeps: int | None = None, seed: int | None = None,
                 scenario: str = "none", scenario_seed: int = 0):
        if scenario != "none":
            raise ValueError(f"scenario {scenario!r}: the kinematic plant (ideal actuators) "
                             f"feels no torque; play a disturbance on the plant twin")
        super().__init__(config, q0, substeps, seed)

    def step(self, voltage, dt: float):
        self.steps += 1
        ref = getattr(self, "ref", None)
        if ref is not None:
            q = np.asarray(ref, float)
            qd = (q - self.state.q) / dt
            self.state = self.state._replace(q=q, qd=qd, theta=q * self.params["gear_ratio"],
                                             omega=qd * self.params["gear_ratio"])
        self.ref = None
        self.voltage = np.asarray(voltage, float)


# --------------------------------------------------------------------------- controller

#: the stabilised controller's hand-set design (sim/controller.py's constants, repeated
#: here without JAX; tests/test_hil.py checks both give the same gains)
_HAND_SET_RATE_HZ, _HAND_SET_REF_HZ, _ACCEL_FRACTION = 40.0, 50.0, 0.25


def controller_gains(config, tuned=None) -> tuple:
    """``(kind, gains)`` of a config's ``controller:`` section as ``gimbal-jax simulate``
    builds them (sim/controller.py ``controller_from_config``), in NumPy: every gain of
    the kind's set as an (n,) float array — the defaults (components/controller.py's
    for the cascaded PI; the hand-set design rule on the config's plant for the
    stabilised one), the config's ``controller.gains`` over them, then ``tuned``'s (a
    second config, ``gimbal-jax tune``'s tuned.yaml) over those."""
    from ..components import controller as _ctl
    from ..components.stabilised import STAB_GAIN_FIELDS

    c = config.controller
    n = len(config.gimbal.joints) if hasattr(config.gimbal, "joints") else config.gimbal.n_joints
    if c.kind == "cascaded_pi":
        base = {k: np.full(n, float(v)) for k, v in _ctl.DEFAULT_GAINS.items()}
    else:
        base = _default_stab_gains(config, n)
    out = dict(base)
    for src in (config, tuned):
        if src is None:
            continue
        if src.controller.kind != c.kind:
            raise ValueError(f"tuned gains for controller.kind {src.controller.kind!r}, the "
                             f"config's is {c.kind!r}")
        for k, v in src.controller.gain_values(n).items():
            out[k] = np.asarray(v, float)
    names = tuple(_ctl.DEFAULT_GAINS) if c.kind == "cascaded_pi" else STAB_GAIN_FIELDS
    return c.kind, {k: out[k] for k in names}


def _default_stab_gains(config, n) -> dict:
    """sim/controller.py ``default_stab_gains`` in NumPy (nominal model at q = 0)."""
    import math

    p = P.params_from_config(config)
    f = lambda x: np.full(n, float(x))
    M = P.mass_matrix(p, np.zeros(n))
    N = np.asarray(p["gear_ratio"], float)
    inertia = np.diag(M) + N * N * np.asarray(p["rotor_inertia"], float)
    coulomb = np.asarray(p["coulomb"], float) + N * np.asarray(p["motor_coulomb"], float)
    width = float(np.asarray(p["friction_width"])) or 1e-3
    gy = config.hardware.gyro
    omega_max = 0.8 * math.radians(gy.full_scale_deg_s) if gy.present else 4.0
    stall = N * np.asarray(p["torque_constant"], float) * np.asarray(p["supply_voltage"], float) \
        / np.asarray(p["resistance"], float)
    w_r = 2.0 * math.pi * _HAND_SET_RATE_HZ
    w_p = w_r / 4.0
    return dict(kp_pos=f(w_p), ki_pos=f(w_p * w_p / 8.0), k_ff=f(1.0), kp_rate=f(w_r),
                ki_rate=f(w_r * w_r / 8.0), k_acc=f(1.0), dob_hz=f(0.0), k_grav=f(1.0),
                k_fric=f(1.0), inertia_n=inertia, coulomb_n=coulomb,
                viscous_n=np.asarray(p["viscous"], float) + 0.0 * inertia,
                fric_width=f(max(width, 1e-4)), ref_hz=f(_HAND_SET_REF_HZ),
                accel_max=_ACCEL_FRACTION * stall / inertia, omega_max=f(omega_max),
                v_max=np.asarray(p["supply_voltage"], float) + 0.0 * inertia)


def gravity_torque(params, q) -> np.ndarray:
    """(n,) N m holding the payload against gravity at q (the stabilised controller's
    τ_g(q̂), as sim/loop.py gives it)."""
    n = len(q)
    z = np.zeros(3)
    return P.bias_torque(params, np.asarray(q, float), np.zeros(n), z, z,
                         np.asarray(params["gravity"], float))
