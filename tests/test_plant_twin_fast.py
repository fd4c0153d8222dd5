"""The NumPy plant twin's scalar fast path for two joints
(``twin.plant.step_info_two_axis``) against its general NumPy path
(``step_info_general``, the reference): equal to round-off, ≤ 1e-12 relative to each
field's range, on random states over the plant's options.  No timing here (the
per-period cost is measured by hand, see the commit message)."""
from __future__ import annotations

import pathlib
from fractions import Fraction

import numpy as np
import pytest

from gimbal_jax.components.base_motion import profile_arrays, sinusoid
from gimbal_jax.components.plant_arrays import base_fields
from gimbal_jax.config import load_config
from gimbal_jax.config.base_profile import load_profile
from gimbal_jax.twin import plant as P

CONFIGS = pathlib.Path(__file__).resolve().parent.parent / "configs" / "gimbal"
BASE = P.params_from_config(load_config(CONFIGS / "two_axis.yaml"))
TOL = 1e-12


def _variant(**changes):
    p = dict(BASE)
    p.update({k: np.asarray(v) for k, v in changes.items()})
    return p


VARIANTS = {
    "default": _variant(),                                  # rigid terms once a period
    "rigid_every_1": _variant(rigid_every=1),               # exact rigid terms each sub-step
    "rigid_every_2_substeps_4": _variant(substeps=4, rigid_every=2),
    "smooth_friction": _variant(friction_smooth=1.0),
    "smooth_stribeck_exact": _variant(friction_smooth=1.0, stribeck=[0.002, 0.003],
                                      rigid_every=1),
    "stribeck": _variant(stribeck=[0.002, 0.003]),
    "base_motion": _variant(**base_fields(sinusoid([0.2, -0.15, 0.3], [1.3, 2.0, 0.7]))),
    "base_profile": _variant(**base_fields(profile_arrays(load_profile("multirotor")[0])._replace(
        rate_phase=np.full((3, 32), 0.3), accel_phase=np.full((3, 32), -0.2)))),
    "no_backlash": _variant(backlash_width=[0.0, 0.01]),
    "current_limit": _variant(current_limit=[0.3, 0.2]),
}


def _random_rotation(rng):
    qv = rng.normal(size=4)
    w, x, y, z = qv / np.linalg.norm(qv)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _random_state(p, rng):
    """A state anywhere: in the gap or on a flank, moving or near rest, base tilted."""
    N = p["gear_ratio"]
    q = rng.uniform(-1.5, 1.5, 2)
    qd = rng.choice([0.0, 1e-4, 0.5], 2) * rng.normal(size=2)
    gap = rng.uniform(-0.8, 0.8, 2) * p["backlash_width"] + rng.normal(size=2) * 1e-4
    s = P.init(p, q, qd)
    return s._replace(theta=N * (q + gap), omega=N * (qd + rng.normal(size=2) * 0.05),
                      current=rng.uniform(-0.5, 0.5, 2), t=float(rng.uniform(0, 10)),
                      t_lo=float(rng.normal() * 1e-17),
                      base_rotation=_random_rotation(rng) if rng.random() < 0.5 else np.eye(3),
                      q_lo=rng.normal(size=2) * 1e-17, theta_lo=rng.normal(size=2) * 1e-16)


_PAIR = {"q_lo": "q", "theta_lo": "theta", "t_lo": "t"}  # compensation terms: vs their sums


def _assert_close(ref, fast, what):
    """Every field of (state, info) equal to TOL relative to the field's range."""
    (s_ref, i_ref), (s_fast, i_fast) = ref, fast
    fields = {**s_ref._asdict(), **i_ref._asdict()}
    got = {**s_fast._asdict(), **i_fast._asdict()}
    for name, a in fields.items():
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(got[name], dtype=np.float64)
        assert a.shape == b.shape, (what, name)
        scale = float(np.max(np.abs(np.asarray(fields[_PAIR.get(name, name)], np.float64))))
        err = float(np.max(np.abs(a - b)))
        assert err <= TOL * max(scale, 1e-300) or err == 0.0, (what, name, err, scale, a, b)
    assert type(s_fast.t) is type(s_ref.t) or isinstance(s_fast.t, float)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_fast_path_equals_general_path_on_random_states(name):
    p = VARIANTS[name]
    rng = np.random.default_rng(sorted(VARIANTS).index(name))
    for trial in range(40):
        s = _random_state(p, rng)
        v = rng.uniform(-16.0, 16.0, 2)          # beyond the 12 V supply now and then
        d = rng.normal(size=2) * 0.02
        ref = P.step_info_general(p, s, v, d, 1e-3)
        _assert_close(ref, P.step_info_two_axis(p, s, v, d, 1e-3), (name, trial))
        _assert_close(ref, P.step_info(p, s, v, d, 1e-3), (name, trial, "dispatch"))


def test_fast_path_follows_general_path_over_a_rollout():
    """200 periods open loop (the backlash rattling): the two paths stay together."""
    p = VARIANTS["default"]
    rng = np.random.default_rng(7)
    volts = rng.uniform(-6, 6, (200, 2))
    dist = rng.normal(size=(200, 2)) * 0.01
    s_ref = s_fast = P.init(p, [0.1, 0.2], [0.5, -0.3])
    for k in range(200):
        s_ref, i_ref = P.step_info_general(p, s_ref, volts[k], dist[k], 1e-3)
        s_fast, i_fast = P.step_info_two_axis(p, s_fast, volts[k], dist[k], 1e-3)
    _assert_close((s_ref, i_ref), (s_fast, i_fast), "rollout")


def test_dispatch_general_path_for_three_axes():
    p = P.params_from_config(load_config(CONFIGS / "three_axis.yaml"))
    with pytest.raises(ValueError, match="two joints"):
        P.step_info_two_axis(p, P.init(p), np.zeros(3), np.zeros(3), 1e-3)
    s, info = P.step_info(p, P.init(p), np.ones(3), np.zeros(3), 1e-3)
    s_ref, info_ref = P.step_info_general(p, P.init(p), np.ones(3), np.zeros(3), 1e-3)
    np.testing.assert_array_equal(s.q, s_ref.q)


def test_inverse_2x2_and_fma():
    """The 2×2 inverse rounded as LAPACK's gesv (np.linalg.inv): equal to round-off
    everywhere (bit for bit on the OpenBLAS kernels it was written against); the
    fused multiply-add emulation exact."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        m = rng.normal(size=4) * 10.0 ** rng.uniform(-4, 2, 4)
        ref = np.linalg.inv(m.reshape(2, 2)).ravel()
        np.testing.assert_allclose(P._inv2(*m.tolist()), ref, rtol=1e-9,
                                   atol=1e-13 * np.max(np.abs(ref)))
        a, b, c = (rng.normal(size=3) * 10.0 ** rng.uniform(-5, 5, 3)).tolist()
        assert P._fma(a, b, c) == float(Fraction(a) * Fraction(b) + Fraction(c))


def test_fast_linearisation_equals_numpy_linearisation():
    p = VARIANTS["base_motion"]
    rng = np.random.default_rng(11)
    c = P._FastPlant(p)
    for _ in range(20):
        q, qd = rng.uniform(-1.5, 1.5, 2), rng.normal(size=2)
        wb, wbd, g = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3) * 9.81
        ref = P.linearisation(p, q, qd, wb, wbd, g)
        got = c.linearisation(q.tolist(), qd.tolist(), tuple(wb.tolist()), tuple(wbd.tolist()),
                              tuple(g.tolist()))
        for key in ("mass", "dmass", "bias", "coriolis_coef", "stiffness", "gyroscopic"):
            a = np.asarray(ref[key])
            np.testing.assert_allclose(np.asarray(got[key]), a, rtol=0,
                                       atol=TOL * np.max(np.abs(a)), err_msg=key)
        M, h = c.rigid_terms(q.tolist(), qd.tolist(), tuple(wb.tolist()), tuple(wbd.tolist()),
                             tuple(g.tolist()))
        M_ref, h_ref = P._rigid_body_terms(p, q, qd, wb, wbd, g)
        np.testing.assert_allclose(M, M_ref, rtol=0, atol=TOL * np.max(np.abs(M_ref)))
        np.testing.assert_allclose(h, h_ref, rtol=0, atol=TOL * np.max(np.abs(h_ref)))


@pytest.mark.parametrize("name", ["default", "smooth_stribeck_exact", "current_limit",
                                  "no_backlash"])
def test_drive_substep_floats_equal_arrays(name):
    """One sub-step sequence, two joint layouts (components/drive_substep.py): per joint on
    Python floats (the twin) and once on (n,) NumPy arrays (the layout of the JAX plant)
    give the same state and diagnostics, to round-off (libm vs NumPy tanh/exp)."""
    from gimbal_jax.components import drive_substep as S
    p = VARIANTS[name]
    rng = np.random.default_rng(5)
    h = 1e-4
    floats, arrays = S.JointFloats(2), S.JointArrays(np, 2)
    d_f, d_a = S.drive_params(p, h, floats), S.drive_params(p, h, arrays)
    inv = P._FastPlant(p).inv
    for trial in range(20):
        s = _random_state(p, rng)
        fields = [np.asarray(getattr(s, k), np.float64) for k in S.DriveState._fields]
        x_a = S.DriveState(*fields)
        x_f = [S.DriveState(*v) for v in zip(*(a.tolist() for a in fields))]
        L = rng.normal(size=(2, 2)) * 0.05
        M = (L @ L.T + 0.01 * np.eye(2)).tolist()
        bias = (rng.normal(size=2) * 0.05).tolist()
        u = np.clip(rng.uniform(-16, 16, 2), -p["supply_voltage"], p["supply_voltage"])
        tau_d = rng.normal(size=2) * 0.02
        state_a, diag_a = S.drive_substep(d_a, x_a, u, tau_d, M, bias, inv, arrays)
        out_f = S.drive_substep(d_f, x_f, u.tolist(), tau_d.tolist(), M, bias, inv, floats)
        for k, (a, f) in enumerate(zip((*state_a, *diag_a), zip(*(sf + df for sf, df in out_f)))):
            a, f = np.asarray(a, np.float64), np.asarray(f, np.float64)
            np.testing.assert_allclose(f, a, rtol=1e-14, atol=1e-300, err_msg=(name, trial, k))
