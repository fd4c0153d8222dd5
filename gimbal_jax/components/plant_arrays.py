"""Config → plant arrays, once for the JAX plant and the NumPy twin.

:func:`plant_arrays_from_config` turns a validated top-level ``Config`` into the
plant's constants as float64 NumPy arrays, keyed by the field names of
``gimbal_jax.model.plant.PlantModel`` (bodies as ``mass``/``com``/``inertia``);
``model.plant.plant_model_from_config`` wraps them into a ``PlantModel`` and
``twin.plant.params_from_config`` adds the chain's arrays.  JAX-free.
"""
from __future__ import annotations

import math

from typing import NamedTuple

import numpy as np

from . import base_motion as _base_motion
from . import sensors as _sensors

__all__ = ["BASE_FIELDS", "EncoderDecoding", "base_fields", "encoder_decoding", "encoder_decoding_from_arrays",
           "plant_arrays_from_config"]


def plant_arrays_from_config(config) -> dict:
    """Per-joint (n,) arrays, (3,) vectors, scalars and ``substeps``/``rigid_every``
    ints.  Raises ConfigError (``plant.bodies``) when the bodies do not match."""
    g, hw, pl = config.gimbal, config.hardware, config.plant
    n = g.n_joints
    bodies = pl.bodies_for(n)
    m, gh, enc, drv, fr = hw.motor, hw.gearhead, hw.encoder, hw.driver, pl.friction
    full = lambda x: np.full(n, float(x))
    base = _base_arrays(pl.base_motion)
    return dict(
        mass=np.array([b.mass_kg for b in bodies], dtype=np.float64),
        com=np.array([b.com_m for b in bodies], dtype=np.float64),
        inertia=np.array([b.inertia_tensor for b in bodies], dtype=np.float64),
        gravity=np.array(pl.gravity_m_s2, dtype=np.float64),
        **base_fields(base),
        resistance=full(m.resistance_ohm), inductance=full(m.inductance_H),
        torque_constant=full(m.torque_constant_Nm_per_A),
        back_emf=full(m.back_emf_V_s_per_rad), rotor_inertia=full(m.rotor_inertia_kg_m2),
        # motor friction from the data sheet's no-load current: τ = k_t I_0
        motor_coulomb=full(m.torque_constant_Nm_per_A * m.no_load_current_A),
        gear_ratio=full(gh.ratio), efficiency=full(gh.efficiency),
        backlash_width=full(math.radians(gh.backlash_deg)),
        **_coupling(config, bodies),
        viscous=full(fr.viscous_Nm_s_per_rad),
        coulomb=full(fr.coulomb_Nm + pl.cable.hysteresis_Nm),   # cable hysteresis as Coulomb
        cable_stiffness=full(pl.cable.stiffness_Nm_per_rad),
        cogging_amplitude=full(m.cogging_Nm), cogging_periods=full(m.cogging_periods_per_rev),
        encoder_eccentricity=full(math.radians(enc.eccentricity_arcsec / 3600.0)),
        stribeck=full(fr.stribeck_Nm), stribeck_velocity=full(fr.stribeck_velocity_rad_s),
        friction_smooth=np.array(1.0 if fr.smooth else 0.0),
        friction_width=np.array(fr.smooth_width_rad_s, dtype=np.float64),
        supply_voltage=full(drv.supply_V), current_limit=full(drv.current_limit_A),
        encoder_counts_per_rev=full(enc.cpr * enc.quadrature),
        encoder_on_motor=full(1.0 if enc.side == "motor" else 0.0),
        encoder_noise_counts=full(enc.noise_counts),
        rated_current=full(m.rated_current_A),
        thermal_r1=full(m.thermal_resistance_winding_housing_K_per_W),
        thermal_r2=full(m.thermal_resistance_housing_ambient_K_per_W),
        thermal_tau1=full(m.thermal_time_constant_winding_s),
        thermal_tau2=full(m.thermal_time_constant_housing_s),
        winding_margin=full(m.max_winding_temperature_C - hw.ambient_temperature_C),
        substeps=int(pl.substeps), rigid_every=pl.rigid_every_resolved,
    )


#: the plant fields (model/plant.PlantModel) of a BaseArrays (components/base_motion.py)
BASE_FIELDS = {"rate_amp": "base_amplitude", "rate_freq": "base_frequency",
               "rate_band": "base_band", "rate_phase": "base_phase",
               "accel_amp": "base_accel_amplitude", "accel_freq": "base_accel_frequency",
               "accel_band": "base_accel_band", "accel_phase": "base_accel_phase",
               "random": "base_random"}


def joint_load_inertia(config, bodies) -> np.ndarray:
    """(n,) kg m²: the payload's inertia about each joint axis at the zero pose, the
    bodies outboard of it included: J_i = Σ_{k≥i} a_iᵀ I_k a_i + m_k |a_i × (p_k − o_i)|²
    (o_i the joint's origin, p_k body k's centre of mass, all frames aligned at q = 0)."""
    joints = config.gimbal.joints
    origins = np.cumsum([np.asarray(j.origin, float) for j in joints], axis=0)
    out = []
    for i, j in enumerate(joints):
        a = np.asarray(j.axis, float)
        a = a / np.linalg.norm(a)
        J = 0.0
        for k in range(i, len(joints)):
            b = bodies[k]
            r = origins[k] + np.asarray(b.com_m, float) - origins[i]
            J += a @ np.asarray(b.inertia_tensor, float) @ a + b.mass_kg * np.dot(
                np.cross(a, r), np.cross(a, r))
        out.append(J)
    return np.array(out)


def _coupling(config, bodies) -> dict:
    """The rotor-to-load coupling's stiffness and damping (n,): ``plant.backlash``'s, or
    those that put ``plant.structural_mode`` at its frequency and damping ratio,
    k = (2π f)² μ and c = 2 ζ √(k μ) with μ = J_r J_l / (J_r + J_l), J_r = N² J_m."""
    n = config.gimbal.n_joints
    pl, hw = config.plant, config.hardware
    sm = pl.structural_mode
    if not sm.present:
        return {"backlash_stiffness": np.full(n, float(pl.backlash.stiffness_Nm_per_rad)),
                "backlash_damping": np.full(n, float(pl.backlash.damping_Nm_s_per_rad))}
    J_r = hw.gearhead.ratio ** 2 * hw.motor.rotor_inertia_kg_m2
    J_l = joint_load_inertia(config, bodies)
    mu = J_r * J_l / (J_r + J_l)
    k = (2.0 * math.pi * sm.frequency_hz) ** 2 * mu
    return {"backlash_stiffness": k, "backlash_damping": 2.0 * sm.damping_ratio * np.sqrt(k * mu)}


def _base_arrays(bm):
    """The config's ``plant.base_motion`` as a BaseArrays (components/base_motion.py)."""
    if bm.kind == "none":
        return _base_motion.still()
    if bm.kind == "sinusoid":
        return _base_motion.sinusoid(np.radians(np.array(bm.amplitude_deg_s, np.float64)),
                                     np.array(bm.frequency_hz, np.float64))
    return _base_motion.profile_arrays(bm.psd_profile())   # a PSD profile (config/)


def base_fields(b) -> dict:
    """A BaseArrays as the plant's base_* fields (float64 (3, K) arrays)."""
    return {BASE_FIELDS[k]: np.asarray(v, dtype=np.float64) for k, v in b._asdict().items()}


class EncoderDecoding(NamedTuple):
    """How an incremental encoder's counts become a load angle, per joint: the
    mid-count rule of components/sensors.py eq. (S2), θ̂ = (c + ½)·2π/CPR / N.

    The one decoding of the host, the virtual device, the plant twin and the
    simulator (tests/test_layout.py checks they agree count for count)."""

    counts_per_rev: np.ndarray  #: (n,) counts per revolution of the encoder's shaft (C·Q)
    reduction: np.ndarray       #: (n,) gear ratio N between that shaft and the load (1: load side)

    def angle(self, counts) -> np.ndarray:
        """(n,) rad of load angle for (n,) counts."""
        return _sensors.counts_to_angle(np.asarray(counts, dtype=np.float64),
                                        self.counts_per_rev, self.reduction, np)

    def as_record(self) -> dict:
        """The decoding as a log header records it."""
        return {"counts_per_rev": [float(x) for x in self.counts_per_rev],
                "reduction": [float(x) for x in self.reduction],
                "rule": "angle = (counts + 0.5) * 2*pi / counts_per_rev / reduction"}


def encoder_decoding_from_arrays(arrays) -> EncoderDecoding:
    """From plant arrays (:func:`plant_arrays_from_config` or the twin's params)."""
    on_motor = np.asarray(arrays["encoder_on_motor"]) > 0.5
    cpr = np.asarray(arrays["encoder_counts_per_rev"], dtype=np.float64)
    return EncoderDecoding(cpr, np.where(on_motor, np.asarray(arrays["gear_ratio"],
                                                              dtype=np.float64), 1.0))


def encoder_decoding(config) -> EncoderDecoding:
    """The decoding of a validated config's encoders (host side)."""
    return encoder_decoding_from_arrays(plant_arrays_from_config(config))
