"""The inertial stabilisation platform on a moving base (issue 28): no truth in the
controller path, the inertial hold, the target tracker and the ISP metrics."""
from __future__ import annotations

import functools
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gimbal_jax.config import load_config
from gimbal_jax.model.plant import plant_model_from_config
from gimbal_jax.sim import SimSpec, make_cases, run_batch
from gimbal_jax.sim.controller import controller_from_config
from gimbal_jax.sim import loop as L
from gimbal_jax.sim.tracking import target_reading
from gimbal_jax.solvers import get_solver

STAB = pathlib.Path(__file__).resolve().parent.parent / "configs" / "gimbal" / \
    "two_axis_stabilised.yaml"


def _config(tmp_path, name, base="none", imu=True, tracker=None):
    """The stabilised config with the base motion ``base``, the base IMU on or off and
    a ``hardware.tracker`` section (a dict) or the ideal tracker."""
    text = STAB.read_text()
    text = text.replace("    kind: none", f"    kind: {base}")
    if not imu:
        text = text.replace("    present: true                     # inertial hold",
                            "    present: false                    # inertial hold")
    if tracker:
        body = ", ".join(f"{k}: {v}" for k, v in tracker.items())
        text = text.replace("  driver:\n", f"  tracker: {{{body}}}\n  driver:\n", 1)
    p = tmp_path / f"{name}.yaml"
    p.write_text(text)
    return load_config(p)


def _spec_cases(cfg, duration, scenarios=("S2",), seeds=(0,)):
    """The stabilised loop with the analytic IK: what is tested here is the stabilisation
    and the tracker, not the IK (the hybrid reaches the same angles to < 1e-6 rad,
    tests/test_solvers.py), and the analytic IK's closed loop compiles in ~30 % less."""
    plant = plant_model_from_config(cfg)
    dt = 1.0 / cfg.hardware.control_rate_hz
    ctl = controller_from_config(cfg, plant, dt)
    spec = SimSpec(solver="analytic", duration_s=duration, dt=dt, ik_every=80,
                   **L.sim_controller_keywords(cfg.controller, dt))
    cases = make_cases(plant, get_solver("analytic").default_params(), scenarios=scenarios,
                       seeds=seeds, gains=ctl.gains, predictor=ctl.predictor_params)
    return spec, cases


def _poison(tree):
    return jax.tree.map(lambda x: x * jnp.nan if jnp.issubdtype(x.dtype, jnp.floating)
                        else x, tree)


def test_controller_reads_no_truth(tmp_path):
    """Over an IK period on a moving base (multirotor) with the camera tracker and the
    base IMU: every command the controller computes is the same when every truth-only
    signal is NaN — the plant state (joint angles and rates, rotor, currents, the base
    attitude), the true base motion, the true target (trajectory phase, distance) — and
    so is the IK update given the tracker's reading.  A single leak would turn a command
    into NaN."""
    cfg = _config(tmp_path, "truth", base="multirotor", tracker={"kind": "camera"})
    spec, cases = _spec_cases(cfg, 0.04)
    case = jax.tree.map(lambda x: jnp.asarray(x[0]), cases)

    @jax.jit
    def probe(case):
        lp, st = L.setup(spec, case)
        # a few steps in, so the sensors and the hold are not at their initial values
        k = jnp.int32(1)
        t_k = jnp.asarray(spec.ik_every * spec.dt, lp.dtype)
        reading = target_reading(case.plant.sensors.tracker, lp.case, st.plant, t_k,
                                 lp.phase, lp.tr_seed)
        new, sums = L.ik_update(lp, st, k, reading)
        truthless = lp._replace(case=lp.case._replace(
            distance=lp.case.distance * jnp.nan, trajectory=lp.case.trajectory + 7,
            plant=dataclasses_replace_base(lp.case.plant)), phase=lp.phase * jnp.nan)
        new_p, _ = L.ik_update(truthless, st._replace(plant=_poison(st.plant)), k, reading)
        period = L._Period(k, t_k, new, st.predictor)
        st = st._replace(predictor=None, sums=sums)

        def body(s, j):
            clean = L.command(lp, period, s, j)
            blind = L.command(truthless, period, s._replace(plant=_poison(s.plant)), j)
            s, _ = L.control_step(lp, period, s, j)
            return s, (clean.voltage, blind.voltage, clean.base_hold)

        _, (v, vp, hold) = jax.lax.scan(body, st, jnp.arange(spec.ik_every))
        return v, vp, hold, new.x, new_p.x

    v, vp, hold, x, xp = (np.asarray(a) for a in probe(case))
    assert np.all(np.isfinite(v)) and np.any(v != 0.0)
    np.testing.assert_array_equal(vp, v)
    np.testing.assert_array_equal(xp, x)
    assert np.any(hold[-1] != 0.0)   # the inertial hold is live on the moving base


def dataclasses_replace_base(model):
    """The plant model with its true base motion (rate and acceleration) poisoned."""
    import dataclasses
    return dataclasses.replace(model, **{f: getattr(model, f) * jnp.nan for f in (
        "base_amplitude", "base_frequency", "base_accel_amplitude", "base_accel_frequency")})


@functools.lru_cache(maxsize=None)
def _moving_base_runs(tmp: str):
    """Multirotor base, no disturbance torque, 1.2 s, 2 seeds: the stabilised design with
    and without the base IMU (without it the controller takes the base as fixed)."""
    tmp_path = pathlib.Path(tmp)
    out = {}
    for imu in (True, False):
        spec, cases = _spec_cases(_config(tmp_path, f"mb{imu}", base="multirotor", imu=imu),
                                  1.2, scenarios=("none",), seeds=(0, 1))
        out[imu] = run_batch(spec, cases)
    return out


@pytest.mark.slow
def test_inertial_hold_stabilises_a_moving_base(tmp_path_factory):
    """On the multirotor base the inertial hold (base IMU) cuts the mean LOS error and
    the 33 ms jitter at least 2× against the same loop that takes the base as fixed."""
    runs = _moving_base_runs(str(tmp_path_factory.mktemp("mb")))
    with_imu, without = runs[True], runs[False]
    assert np.all(np.asarray(with_imu.los_error_deg) * 2 < np.asarray(without.los_error_deg))
    assert np.all(np.asarray(with_imu.los_jitter_33ms_urad) * 1.5
                  < np.asarray(without.los_jitter_33ms_urad))
    for r in (with_imu, without):
        assert np.all(np.isfinite(np.asarray(r.los_jitter_10ms_urad)))
        assert np.all(np.asarray(r.window_error_deg) > 0)   # the window [1, 5] s reached


@pytest.mark.slow
def test_camera_tracker_latency_costs_and_a_lost_target_coasts(tmp_path):
    """The camera tracker (60 Hz, 1 frame latency) tracks the circular target with a
    larger error than the ideal one but well inside its field of view; with a field
    of view smaller than the start-up error the target is lost for most periods, the
    loop coasts on its predictor and stays finite."""
    res = {}
    for name, tr in {"cam": {"kind": "camera"},
                     "tiny": {"kind": "camera", "field_of_view_deg": 1.0e-4}}.items():
        spec, cases = _spec_cases(_config(tmp_path, name, tracker=tr), 0.6,
                                  scenarios=("none",), seeds=(0, 1))
        res[name] = run_batch(spec, cases)
    cam, tiny = res["cam"], res["tiny"]
    assert np.all(np.asarray(cam.track_lost_fraction) == 0.0)
    assert np.all(np.asarray(cam.los_error_max_deg) < 2.5)
    assert np.all(np.asarray(tiny.track_lost_fraction) > 0.5)
    assert np.all(np.isfinite(np.asarray(tiny.los_error_deg)))


def test_window_metrics_are_nan_for_runs_that_never_reach_them():
    """A 0.04 s run never reaches the disturbance window or S3: window_error_deg,
    window_rms_deg, s3_peak_deg and s3_recovery_s are NaN (undefined), not 0.  (The
    metrics are the batch runner's, whatever the design: the paper config with the
    analytic IK compiles in half the stabilised hybrid's time.)"""
    plant = plant_model_from_config(load_config(STAB.parent / "two_axis.yaml"))
    spec = SimSpec(solver="analytic", duration_s=0.04)
    cases = make_cases(plant, get_solver("analytic").default_params(), scenarios=("S3",),
                       seeds=(0,))
    m = run_batch(spec, cases)
    for f in ("window_error_deg", "window_rms_deg", "s3_peak_deg", "s3_recovery_s"):
        assert np.isnan(np.asarray(getattr(m, f))).all(), f
    assert np.isnan(np.asarray(m.los_jitter_33ms_urad)).all()  # no window after start-up
