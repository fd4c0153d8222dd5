"""Unmodelled dynamics and sensor errors as config keys (issue 28 item 4): the structural
mode's coupling against the rigid-body mass matrix, the encoder's eccentricity, the
cable and cogging torques, and their config errors."""
from __future__ import annotations

import math
import pathlib

import jax.numpy as jnp
import numpy as np
import pytest

from gimbal_jax.components.plant_arrays import joint_load_inertia, plant_arrays_from_config
from gimbal_jax.config import ConfigError, load_config
from gimbal_jax.model.dynamics import mass_matrix
from gimbal_jax.model.encoders import encoder_reading
from gimbal_jax.model.plant import plant_init, plant_model_from_config

CONFIGS = pathlib.Path(__file__).resolve().parent.parent / "configs" / "gimbal"
STAB = load_config(CONFIGS / "two_axis_stabilised.yaml")


def test_structural_mode_sits_at_its_frequency():
    """The payload inertia per joint is the rigid-body mass matrix's diagonal at q = 0
    (an independent computation: autodiff of the links' kinetic energy), and the
    coupling puts the two-mass mode ω² = k (1/J_r + 1/J_l) at the configured frequency
    with the configured damping ratio."""
    bodies = STAB.plant.bodies_for(2)
    J_l = joint_load_inertia(STAB, bodies)
    m = plant_model_from_config(STAB)
    M0 = np.asarray(mass_matrix(m.chain, m.bodies, jnp.zeros(2)), np.float64)
    np.testing.assert_allclose(J_l, np.diag(M0), rtol=1e-5)
    a = plant_arrays_from_config(STAB)
    sm = STAB.plant.structural_mode
    assert sm.present
    J_r = STAB.hardware.gearhead.ratio ** 2 * STAB.hardware.motor.rotor_inertia_kg_m2
    f = np.sqrt(a["backlash_stiffness"] * (1 / J_r + 1 / J_l)) / (2 * math.pi)
    np.testing.assert_allclose(f, sm.frequency_hz, rtol=1e-12)
    mu = J_r * J_l / (J_r + J_l)
    np.testing.assert_allclose(a["backlash_damping"] / (2 * np.sqrt(a["backlash_stiffness"] * mu)),
                               sm.damping_ratio, rtol=1e-12)


def test_encoder_eccentricity_is_a_once_per_turn_error():
    m = plant_model_from_config(STAB)
    e = float(m.encoder_eccentricity[0])
    assert e == pytest.approx(math.radians(10.0 / 3600.0))
    lsb = 2 * math.pi / float(m.encoder_counts_per_rev[0])
    for q in (0.0, 0.4, math.pi / 2, 2.5):
        st = plant_init(m, jnp.asarray([q, -q]))
        got = np.asarray(encoder_reading(m, st).angle, np.float64)
        np.testing.assert_allclose(got - [q, -q], [e * math.sin(q), e * math.sin(-q)],
                                   atol=0.51 * lsb)


def test_cable_and_cogging_enter_the_plant_arrays():
    a = plant_arrays_from_config(STAB)
    c = STAB.plant
    np.testing.assert_allclose(a["cable_stiffness"], c.cable.stiffness_Nm_per_rad)
    np.testing.assert_allclose(a["coulomb"], c.friction.coulomb_Nm + c.cable.hysteresis_Nm)
    np.testing.assert_allclose(a["cogging_amplitude"], STAB.hardware.motor.cogging_Nm)
    from gimbal_jax.sim.loop import _parasitic_torque
    m = plant_model_from_config(STAB)
    st = plant_init(m, jnp.asarray([0.2, -0.1]))._replace(theta=jnp.asarray([0.01, 0.02]))
    tau = np.asarray(_parasitic_torque(m, st), np.float64)
    want = (-c.cable.stiffness_Nm_per_rad * np.array([0.2, -0.1])
            - STAB.hardware.motor.cogging_Nm * np.sin(84 * np.array([0.01, 0.02])))
    np.testing.assert_allclose(tau, want, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("old, new, key", [
    ("    frequency_hz: 400.0 ", "    frequency_hz: -4.0 ", "plant.structural_mode.frequency_hz"),
    ("    damping_ratio: 0.02 ", "    damping_ratio: 5.0 ", "plant.structural_mode.damping_ratio"),
    ("    misalignment_deg: 0.5 ", "    misalignment_deg: -1 ", "hardware.gyro.misalignment_deg"),
    ("    cogging_periods_per_rev: 84 ", "    cogging_periods_per_rev: 0 ",
     "hardware.motor.cogging_periods_per_rev"),
    ("    stiffness_Nm_per_rad: 0.01 ", "    stiffness_Nm_per_rad: 1.0e6 ",
     "plant.cable.stiffness_Nm_per_rad"),
    ("    eccentricity_arcsec: 10.0 ", "    eccentricity_arcsec: -3 ",
     "hardware.encoder.eccentricity_arcsec"),
])
def test_bad_values_name_the_key(tmp_path, old, new, key):
    text = (CONFIGS / "two_axis_stabilised.yaml").read_text()
    assert old in text, old
    p = tmp_path / "c.yaml"
    p.write_text(text.replace(old, new))
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(p)
