"""Closed loop and batch runner (issue 5): short runs, small batches, shared compiles."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import CONFIGS, REPO
from gimbal_jax.config import load_config
from gimbal_jax.model.plant import plant_model_from_config
from gimbal_jax.sim import SimSpec, make_cases, run_batch, simulate
from gimbal_jax.sim.disturbances import disturbance_torque
from gimbal_jax.solvers import get_solver

#: 2.4 s runs reach into the disturbance window [1, 5] s and past S3's step [2, 2.1] s.
SPEC = SimSpec(solver="analytic", duration_s=2.4)


@pytest.fixture(scope="module")
def plant():
    return plant_model_from_config(load_config(CONFIGS / "two_axis.yaml"), dtype=jnp.float32)


@pytest.fixture(scope="module")
def scenario_runs(plant):
    cases = make_cases(plant, get_solver("analytic").default_params(),
                       scenarios=("none", "S1", "S2", "S3"), trajectories=("circular",),
                       seeds=(0, 1))
    return run_batch(SPEC, cases, chunk_size=8)


def test_every_disturbance_raises_the_error_over_none(plant, scenario_runs):
    """The encoders see every disturbance raise the error (paired by seed: same initial
    conditions); without backlash so does the true LOS error.  With backlash a steady
    torque preloads the gear against one flank, which can lower the true error (the
    load no longer wanders in the gap) — physics, see the paper report."""
    enc = np.asarray(scenario_runs.encoder_los_error_deg).reshape(4, 2)
    for k, name in enumerate(("S1", "S2", "S3"), start=1):
        assert np.all(enc[k] > enc[0]), (name, enc[k], enc[0])
    tight = plant.replace(backlash_width=np.zeros(2))
    cases = make_cases(tight, get_solver("analytic").default_params(),
                       scenarios=("none", "S1", "S2", "S3"), trajectories=("circular",),
                       seeds=(0, 1))
    err = np.asarray(run_batch(SPEC, cases, chunk_size=8).window_error_deg).reshape(4, 2)
    for k, name in enumerate(("S1", "S2", "S3"), start=1):
        assert np.all(err[k] > err[0]), (name, err[k], err[0])
    assert np.all(np.isfinite(np.asarray(scenario_runs.los_error_deg)))


def test_replicates_are_distinct(scenario_runs):
    """Seeds draw the initial conditions: deterministic S1/S3 runs differ per seed, and
    the same seed gives the same run."""
    err = np.asarray(scenario_runs.los_error_deg).reshape(4, 2)
    for k in range(4):
        assert err[k, 0] != err[k, 1], k
    again = np.asarray(scenario_runs.los_error_deg).reshape(4, 2)
    assert np.array_equal(err, again)


def test_metrics_are_consistent(scenario_runs):
    r = scenario_runs
    assert np.all(np.asarray(r.los_error_rms_deg) >= np.asarray(r.los_error_deg) - 1e-6)
    assert np.all(np.asarray(r.los_error_max_deg) >= np.asarray(r.los_error_p95_deg) - 1e-6)
    assert np.all(np.asarray(r.energy_abs_J) >= np.asarray(r.energy_pos_J) - 1e-9)
    assert np.all(np.asarray(r.energy_pos_J) >= 0)
    assert np.all(np.asarray(r.electrical_energy_J) > 0)
    assert r.trace_deg.shape == (8, SPEC.n_trace)
    assert r.los_azel_deg.shape == (8, SPEC.n_trace, 2)
    # not a step trajectory: no settling time
    assert np.all(np.isnan(np.asarray(r.settling_time_s)))


def test_disturbances_follow_table_2():
    t = jnp.asarray(np.arange(0, 8, 1e-3), jnp.float32)
    steps = jnp.arange(t.shape[0])
    f = jax.jit(jax.vmap(lambda sc, tt, s: disturbance_torque(sc, tt, s, jnp.uint32(3), 2, 1e-3),
                         in_axes=(None, 0, 0)))
    s1, s2, s3 = (np.asarray(f(jnp.int32(k), t, steps)) for k in (1, 2, 3))
    tt = np.asarray(t)
    win = (tt >= 1.0) & (tt < 5.0)
    assert np.all(s1[~win] == 0) and np.all(s2[~win] == 0)
    np.testing.assert_allclose(s1[win, 0], 0.05 * np.sin(2 * np.pi * 0.5 * tt[win]), atol=1e-6)
    assert np.max(np.abs(s2)) <= 0.08 and np.max(np.abs(s2)) > 0.079
    assert abs(np.mean(s2[win])) < 0.005                    # uniform, zero mean
    assert not np.allclose(s2[win, 0], s2[win, 1])          # independent per joint
    on = (tt >= 2.0) & (tt < 2.1)
    assert np.all(s3[on] == pytest.approx(0.10)) and np.all(s3[~on] == 0)


def test_s2_is_specified_by_its_psd():
    """S2's one-sided PSD S = 2·Δt·σ² is the same at 1 and 4 kHz (paper: ±0.08 N·m at 1 kHz)."""
    from gimbal_jax.sim.disturbances import S2_PSD_NM2_PER_HZ
    assert S2_PSD_NM2_PER_HZ == pytest.approx(2e-3 * 0.08 ** 2 / 3)
    for dt in (1e-3, 2.5e-4):
        t = jnp.full((20000,), 2.0)
        s = jax.vmap(lambda k: disturbance_torque(jnp.int32(2), t[0], k, jnp.uint32(5), 2, dt))(
            jnp.arange(20000))
        var = float(np.var(np.asarray(s, np.float64)))
        assert 2.0 * dt * var == pytest.approx(S2_PSD_NM2_PER_HZ, rel=0.03), dt


def test_results_do_not_depend_on_chunk_size(plant):
    spec = SimSpec(solver="hybrid", duration_s=0.2)
    cases = make_cases(plant, get_solver("hybrid").default_params(), scenarios=("S2",),
                       trajectories=("circular", "step"), seeds=(0, 1, 2))
    a = run_batch(spec, cases, chunk_size=6)
    b = run_batch(spec, cases, chunk_size=4)       # 4 + 2 (padded)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_vmap_equals_loop(plant):
    spec = SimSpec(solver="analytic", duration_s=0.2)
    cases = make_cases(plant, get_solver("analytic").default_params(), scenarios=("S2",),
                       trajectories=("sinusoidal",), seeds=(5, 6))
    batched = run_batch(spec, cases, chunk_size=2)
    one = jax.jit(lambda c: simulate(spec, c))
    for i in range(2):
        r = one(jax.tree.map(lambda x: x[i], cases))
        # float32 round-off (a one-lane program compiles differently) can flip an
        # encoder count; the stable loop keeps it inside the 0.1 % reproducibility
        # contract (issue 11)
        np.testing.assert_allclose(np.asarray(r.los_error_deg), batched.los_error_deg[i],
                                   rtol=1e-3)


@pytest.mark.slow
def test_bit_identical_across_device_counts(tmp_path):
    """The same cases on 1 and on 4 (forced host) devices give identical results."""
    script = tmp_path / "run.py"
    script.write_text(
        "import sys, json, numpy as np, jax.numpy as jnp\n"
        "from gimbal_jax.config import load_config\n"
        "from gimbal_jax.model.plant import plant_model_from_config\n"
        "from gimbal_jax.sim import SimSpec, make_cases, run_batch\n"
        "from gimbal_jax.solvers import get_solver\n"
        f"p = plant_model_from_config(load_config({str(CONFIGS / 'two_axis.yaml')!r}))\n"
        "c = make_cases(p, get_solver('hybrid').default_params(), scenarios=('S2',),\n"
        "               trajectories=('circular',), seeds=range(8))\n"
        "r = run_batch(SimSpec(solver='hybrid', duration_s=0.1), c, chunk_size=8)\n"
        "import jax; print(json.dumps({'n': len(jax.devices()),\n"
        "  'err': np.asarray(r.los_error_deg).tolist(), 'tr': np.asarray(r.trace_deg).tolist()}))\n")
    out = {}
    for n in (1, 4):
        env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n}",
                   JAX_PLATFORMS="cpu")
        proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                              env=env, cwd=REPO, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        out[n] = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out[1]["n"] == 1 and out[4]["n"] == 4
    assert out[1]["err"] == out[4]["err"]
    assert out[1]["tr"] == out[4]["tr"]


def test_simulate_cli_json_and_errors(run_cli, tmp_path):
    from conftest import assert_one_line_error

    rc, out, err = run_cli(["simulate", "--solver", "analytic", "--scenario", "S1",
                            "--trajectory", "circular", "--seeds", "2", "--duration", "0.2",
                            "--json", "--save", tmp_path / "run"])
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["los_error_deg.n"] == 2
    assert summary["los_error_deg.mean"] > 0
    assert (tmp_path / "run" / "runs.npz").exists()
    rc, out, err = run_cli(["simulate", "--scenario", "S4"])
    assert_one_line_error(rc, err, "--scenario", "S4")
    rc, out, err = run_cli(["simulate", "--trajectory", "circle", "--seeds", "1"])
    assert_one_line_error(rc, err, "did you mean 'circular'")
    rc, out, err = run_cli(["simulate", "--ik-rate", "33", "--seeds", "1"])
    assert_one_line_error(rc, err, "--ik-rate")


def test_numpy_closed_loop_twin_matches_jax():
    """The sim benchmark's NumPy baseline is the same closed loop (float64, 60 steps)."""
    from gimbal_jax.model.plant import plant_model_to_numpy
    from gimbal_jax.runtime import closed_loop as npl
    from gimbal_jax.sim import default_gains

    plant64 = plant_model_from_config(load_config(CONFIGS / "two_axis.yaml"), dtype=jnp.float64)
    spec = SimSpec(solver="analytic", duration_s=0.06, trace_every=1)
    cases = make_cases(plant64, get_solver("analytic").default_params(), scenarios=("S2",),
                       trajectories=("circular",), seeds=(3,))
    jx = run_batch(spec, cases, chunk_size=1)
    g = {k: np.asarray(v, np.float64) for k, v in default_gains(2)._asdict().items()}
    twin = npl.simulate(plant_model_to_numpy(plant64), g, scenario=2, trajectory=1, seed=3,
                        n_steps=60)
    np.testing.assert_allclose(np.degrees(twin["errors_rad"]), np.asarray(jx.trace_deg[0]),
                               rtol=1e-6, atol=1e-9)


def test_shared_constants_match_per_case_arrays(plant):
    """run_batch compiles leaves equal in every case in as constants; that must not
    change results beyond float round-off, and a leaf that varies stays per case."""
    from gimbal_jax.sim.batch import shared_leaves
    spec = SimSpec(solver="analytic", duration_s=0.1)
    cases = make_cases(plant, get_solver("analytic").default_params(), scenarios=("S1", "S2"),
                       trajectories=("circular",), seeds=(0, 1))
    mask, values = shared_leaves(cases)
    assert any(mask) and not all(mask)              # seeds/scenarios vary, the plant does not
    const = run_batch(spec, cases, chunk_size=4)
    per_case = run_batch(spec, cases, chunk_size=4,
                         shared=(tuple(False for _ in mask), tuple(None for _ in mask)))
    np.testing.assert_allclose(const.los_error_deg, per_case.los_error_deg, rtol=1e-4)
    # (an absolute floor of 1 µJ: a run that coasts in the free play does ~70 µJ of
    # mechanical work, a sum of terms that nearly cancel, where float32 round-off of
    # the contact's timing reaches 0.1 %)
    np.testing.assert_allclose(const.energy_abs_J, per_case.energy_abs_J, rtol=1e-3, atol=1e-6)
    # a varying plant constant: each case still gets its own value
    import dataclasses
    bl = np.asarray(cases.plant.backlash_width).copy()
    bl[0] = 0.0
    varied = cases._replace(plant=dataclasses.replace(cases.plant, backlash_width=bl))
    out = run_batch(spec, varied, chunk_size=4)
    np.testing.assert_allclose(out.los_error_deg[1:], const.los_error_deg[1:], rtol=1e-4)
    assert abs(out.los_error_deg[0] - const.los_error_deg[0]) > 1e-3


def test_sensors_in_the_loop(tmp_path):
    """A load encoder and a payload gyro, when present, run in the loop and report what
    they see; the motor encoder's delay reaches the controller."""
    import yaml

    d = yaml.safe_load((CONFIGS / "two_axis.yaml").read_text())
    d["hardware"]["gyro"] = {"present": True}
    d["hardware"]["load_encoder"] = {"present": True, "bits": 18}
    path = tmp_path / "sensors.yaml"
    path.write_text(yaml.safe_dump(d))
    pl = plant_model_from_config(load_config(path), dtype=jnp.float32)
    spec = SimSpec(solver="analytic", duration_s=0.1)
    params = get_solver("analytic").default_params()
    r = run_batch(spec, make_cases(pl, params, scenarios=("S1",), seeds=(0, 1)), chunk_size=2)
    lsb_deg = 360.0 / 2 ** 18
    np.testing.assert_allclose(r.load_encoder_los_error_deg, r.los_error_deg, atol=2 * lsb_deg)
    g = np.asarray(r.gyro_error_rms_deg_s)
    assert np.all(np.isfinite(g)) and np.all(g > 0) and np.all(g < 10.0)   # bias SD 1 deg/s
    assert g[0] != g[1]                                    # bias and noise drawn per seed
    # absent sensors report NaN; a one-period encoder delay changes the run
    base = run_batch(spec, make_cases(plant_model_from_config(load_config(
        CONFIGS / "two_axis.yaml"), dtype=jnp.float32), params, scenarios=("S1",),
        seeds=(0, 1)), chunk_size=2)
    assert np.all(np.isnan(base.gyro_error_rms_deg_s))
    assert np.all(np.isnan(base.load_encoder_los_error_deg))
    np.testing.assert_allclose(base.los_error_deg, r.los_error_deg, rtol=1e-6)
    late = dataclasses.replace(pl, sensors=dataclasses.replace(pl.sensors, encoder_delay_s=1e-3))
    r2 = run_batch(spec, make_cases(late, params, scenarios=("S1",), seeds=(0, 1)),
                   chunk_size=2)
    assert not np.allclose(r2.los_error_deg, r.los_error_deg)
