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

from conftest import CONFIGS, REPO, fast_compile_flags
from gimbal_jax.config import load_config
from gimbal_jax.model.plant import plant_model_from_config
from gimbal_jax.sim import SimSpec, make_cases, run_batch
from gimbal_jax.sim.disturbances import disturbance_torque
from gimbal_jax.solvers import get_solver

#: 2.4 s runs reach into the disturbance window [1, 5] s and past S3's step [2, 2.1] s.
SPEC = SimSpec(solver="analytic", duration_s=2.4)


@pytest.fixture(scope="module")
def plant():
    return plant_model_from_config(load_config(CONFIGS / "two_axis.yaml"), dtype=jnp.float32)


def _scenario_cases(plant):
    return make_cases(plant, get_solver("analytic").default_params(),
                      scenarios=("none", "S1", "S2", "S3"), trajectories=("circular",),
                      seeds=(0, 1))


@pytest.fixture(scope="module")
def scenario_pair(plant):
    """(default plant, no backlash) × none/S1/S2/S3 × seeds 0, 1: one batch, one compile
    (the backlash width is a per-case leaf); each half as its own RunMetrics."""
    tight = plant.replace(backlash_width=np.zeros(2))
    cases = jax.tree.map(lambda *xs: np.concatenate(xs),
                         _scenario_cases(plant), _scenario_cases(tight))
    r = run_batch(SPEC, cases, chunk_size=16)
    return (jax.tree.map(lambda x: x[:8], r), jax.tree.map(lambda x: x[8:], r))


@pytest.fixture(scope="module")
def scenario_runs(scenario_pair):
    return scenario_pair[0]


#: the short runs shared by the batch-runner tests below: one compile for all of them
SHORT = SimSpec(solver="analytic", duration_s=0.1)


def _short_cases(plant):
    """S1 and S2 × seeds 0, 1 (scenario-major: S1/0, S1/1, S2/0, S2/1), circular target."""
    return make_cases(plant, get_solver("analytic").default_params(), scenarios=("S1", "S2"),
                      trajectories=("circular",), seeds=(0, 1))


@pytest.fixture(scope="module")
def short_runs(plant):
    """(cases, metrics) of the default plant over :func:`_short_cases`, chunks of 4."""
    cases = _short_cases(plant)
    return cases, run_batch(SHORT, cases, chunk_size=4)


def test_every_disturbance_raises_the_error_over_none(scenario_pair):
    """The encoders see every disturbance raise the error (paired by seed: same initial
    conditions); without backlash so does the true LOS error.  With backlash a steady
    torque preloads the gear against one flank, which can lower the true error (the
    load no longer wanders in the gap) — physics, see the paper report."""
    scenario_runs, tight_runs = scenario_pair
    enc = np.asarray(scenario_runs.encoder_los_error_deg).reshape(4, 2)
    for k, name in enumerate(("S1", "S2", "S3"), start=1):
        assert np.all(enc[k] > enc[0]), (name, enc[k], enc[0])
    err = np.asarray(tight_runs.window_error_deg).reshape(4, 2)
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


def test_results_do_not_depend_on_chunk_size(device_runs):
    """The same 8 FABRIK cases (S2, circular and step targets, 4 seeds) in one chunk of 8
    and in chunks of 3 (3 + 3 + 2 padded), on one device: every metric identical.
    (The runs are those of ``device_runs``: one process, one chunking after the other.)"""
    a, b = device_runs[(1, 8)], device_runs[(1, 3)]
    _assert_every_metric_equal(a, b)


def test_vmap_equals_loop(short_runs):
    """Each lane of the batched runs (S1 and S2, two seeds) against the same case run
    alone, unbatched: the lane function run_batch vmaps (shared leaves compiled in, as
    in the batch), jitted on one case.  (Every leaf per case, batched, is
    test_shared_constants_match_per_case_arrays.)"""
    from gimbal_jax.sim.batch import lane_function

    cases, batched = short_runs
    f, varying = lane_function(SHORT, cases)
    one = jax.jit(f)
    for i in range(4):
        r = one([x[i] for x in varying])
        # float32 round-off (a one-lane program compiles differently) can flip an
        # encoder count; the stable loop keeps it inside the 0.1 % reproducibility
        # contract (issue 11)
        np.testing.assert_allclose(np.asarray(r.los_error_deg), batched.los_error_deg[i],
                                   rtol=1e-3)


#: device count → chunk sizes, one process per device count (``device_runs``)
DEVICE_RUNS = {1: (8, 3), 4: (8,)}

_DEVICE_SCRIPT = """\
import sys, numpy as np, jax
from gimbal_jax.config import load_config
from gimbal_jax.model.plant import plant_model_from_config
from gimbal_jax.sim import SimSpec, make_cases, run_batch
from gimbal_jax.solvers import get_solver
config, n, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
assert len(jax.devices()) == n, jax.devices()
p = plant_model_from_config(load_config(config))
c = make_cases(p, get_solver('fabrik').default_params(), scenarios=('S2',),
               trajectories=('circular', 'step'), seeds=range(4))
for chunk in map(int, sys.argv[4:]):
    r = run_batch(SimSpec(solver='fabrik', duration_s=0.2), c, chunk_size=chunk)
    np.savez(f"{out}_c{chunk}.npz", **{k: np.asarray(v) for k, v in r._asdict().items()})
"""


@pytest.fixture(scope="module")
def device_runs(tmp_path_factory):
    """The same 8 FABRIK cases run by separate processes (default float32, 1 or 4 forced
    host devices; chunks of 8, and of 3 on 1 device), side by side:
    {(devices, chunk): {metric: array}}.  One set of processes serves the device-count
    and the chunk-size tests."""
    d = tmp_path_factory.mktemp("device_runs")
    script = d / "run.py"
    script.write_text(_DEVICE_SCRIPT)
    procs = {}
    try:
        for n, chunks in DEVICE_RUNS.items():
            env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n} "
                       + fast_compile_flags(),
                       JAX_PLATFORMS="cpu", GIMBAL_JAX_NO_CACHE="1",
                       PYTHONPATH=os.pathsep.join(
                           [str(REPO)] + [x for x in [os.environ.get("PYTHONPATH")] if x]))
            procs[n] = subprocess.Popen(
                [sys.executable, str(script), str(CONFIGS / "two_axis.yaml"), str(n),
                 str(d / f"n{n}"), *map(str, chunks)],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
        out = {}
        for n, proc in procs.items():
            _, stderr = proc.communicate(timeout=600)
            assert proc.returncode == 0, stderr[-2000:]
            for chunk in DEVICE_RUNS[n]:
                with np.load(d / f"n{n}_c{chunk}.npz") as z:
                    out[n, chunk] = {k: z[k] for k in z.files}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return out


def _assert_every_metric_equal(a, b):
    """Every field of RunMetrics present in both runs and bit-identical (NaN = NaN)."""
    from gimbal_jax.sim import RunMetrics

    assert set(a) == set(b) == set(RunMetrics._fields)
    for name in RunMetrics._fields:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.mark.slow
def test_bit_identical_across_device_counts(device_runs):
    """The same cases on 1 and on 4 (forced host) devices give identical results: every
    metric (winding_rise_max_K once differed in the last bit, see sim/loop.py)."""
    _assert_every_metric_equal(device_runs[(1, 8)], device_runs[(4, 8)])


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
    from gimbal_jax.twin import closed_loop as npl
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


def test_shared_constants_match_per_case_arrays(short_runs):
    """run_batch compiles leaves equal in every case in as constants; that must not
    change results beyond float round-off, and a leaf that varies stays per case."""
    from gimbal_jax.sim.batch import shared_leaves
    spec = SHORT
    cases, const = short_runs                       # run_batch(spec, cases, chunk_size=4)
    mask, values = shared_leaves(cases)
    assert any(mask) and not all(mask)              # seeds/scenarios vary, the plant does not
    per_case = run_batch(spec, cases, chunk_size=4,
                         shared=(tuple(False for _ in mask), tuple(None for _ in mask)))
    np.testing.assert_allclose(const.los_error_deg, per_case.los_error_deg, rtol=1e-4)
    # (an absolute floor of 1 µJ: a run that coasts in the free play does ~70 µJ of
    # mechanical work, a sum of terms that nearly cancel, where float32 round-off of
    # the contact's timing reaches 0.1 %)
    np.testing.assert_allclose(const.energy_abs_J, per_case.energy_abs_J, rtol=1e-3, atol=1e-6)
    # a varying plant constant: run_batch keeps it per case (not compiled in from case
    # 0), and each case gets its own value.  Run with every leaf per case, which is the
    # program above (one compile fewer); the automatic split is asserted on the mask.
    import dataclasses
    bl = np.asarray(cases.plant.backlash_width).copy()
    bl[0] = 0.0
    varied = cases._replace(plant=dataclasses.replace(cases.plant, backlash_width=bl))
    vmask, _ = shared_leaves(varied)
    leaves = jax.tree_util.tree_leaves_with_path(varied)
    (i_bl,) = [i for i, (path, _) in enumerate(leaves) if "backlash_width" in str(path)]
    assert mask[i_bl] and not vmask[i_bl]
    assert [m for i, m in enumerate(vmask) if i != i_bl] == \
        [m for i, m in enumerate(mask) if i != i_bl]
    out = run_batch(spec, varied, chunk_size=4,
                    shared=(tuple(False for _ in mask), tuple(None for _ in mask)))
    np.testing.assert_allclose(out.los_error_deg[1:], per_case.los_error_deg[1:], rtol=1e-4)
    assert abs(out.los_error_deg[0] - const.los_error_deg[0]) > 1e-3


def test_sensors_in_the_loop(tmp_path, short_runs):
    """A load encoder and a payload gyro, when present, run in the loop and report what
    they see; the motor encoder's delay reaches the controller.  The same cases as
    ``short_runs`` (S1 and S2 × seeds 0, 1), whose default plant has neither sensor."""
    import yaml

    d = yaml.safe_load((CONFIGS / "two_axis.yaml").read_text())
    d["hardware"]["gyro"] = {"present": True}
    d["hardware"]["load_encoder"] = {"present": True, "bits": 18}
    path = tmp_path / "sensors.yaml"
    path.write_text(yaml.safe_dump(d))
    pl = plant_model_from_config(load_config(path), dtype=jnp.float32)
    spec = SHORT
    r = run_batch(spec, _short_cases(pl), chunk_size=4)
    lsb_deg = 360.0 / 2 ** 18
    np.testing.assert_allclose(r.load_encoder_los_error_deg, r.los_error_deg, atol=2 * lsb_deg)
    g = np.asarray(r.gyro_error_rms_deg_s)
    assert np.all(np.isfinite(g)) and np.all(g > 0) and np.all(g < 10.0)   # bias SD 1 deg/s
    assert g[0] != g[1] and g[2] != g[3]                   # bias and noise drawn per seed
    # absent sensors report NaN; a one-period encoder delay changes the run
    _, base = short_runs
    assert np.all(np.isnan(base.gyro_error_rms_deg_s))
    assert np.all(np.isnan(base.load_encoder_los_error_deg))
    np.testing.assert_allclose(base.los_error_deg, r.los_error_deg, rtol=1e-6)
    late = dataclasses.replace(pl, sensors=dataclasses.replace(pl.sensors, encoder_delay_s=1e-3))
    r2 = run_batch(spec, _short_cases(late), chunk_size=4)
    assert not np.allclose(r2.los_error_deg[:2], r.los_error_deg[:2])   # S1, as before
    assert not np.allclose(r2.los_error_deg[2:], r.los_error_deg[2:])
