"""Issue 27 item 7: ``simulate --save DIR --trace-rate HZ`` writes per-run time traces
(joint angles, reference, rates, voltage, current, disturbance, LOS error) as
DIR/traces.csv / .npz / .mat beside runs.npz / summary.json, and ``report LOG --csv OUT``
writes a hardware-loop log's telemetry in the same format, under the same column names."""
from __future__ import annotations

import csv
import json
import math
import sys

import numpy as np
import pytest

from conftest import CONFIGS, assert_one_line_error, write_numpy_artifact
from gimbal_jax.cli import traces
from gimbal_jax.cli.common import UserError

JOINTS = ("azimuth", "elevation")   # configs/gimbal/two_axis.yaml (no payload gyro)
#: the simulator's columns on two_axis.yaml, in order
SIM_COLUMNS = (("run", "scenario", "trajectory", "seed", "t_s")
               + tuple(f"{k}_{j}_{u}" for k, u in (("q", "rad"), ("q_enc", "rad"),
                                                   ("q_cmd", "rad"), ("qd", "rad_s"),
                                                   ("v", "V"), ("i", "A"),
                                                   ("tau_dist", "Nm")) for j in JOINTS)
               + ("los_error_deg", "los_error_enc_deg", "los_az_deg", "los_el_deg"))

WORKS_1K = "1000, 500, 250, 200, 100, 50 Hz"


def test_default_every_is_the_simulators():
    from gimbal_jax.sim.loop import SimSpec

    assert traces.DEFAULT_EVERY == SimSpec().trace_every


@pytest.mark.parametrize("rate, every", [(1000, 1), (500, 2), (250, 4), (200, 5), (100, 10),
                                         (50, 20), (25, 40), (50 / 3, 60), (12.5, 80),
                                         (5, 200)])
def test_rates_that_divide_or_are_multiples_of_the_ik_period(rate, every):
    assert traces.trace_every("--trace-rate", rate, 1000.0, 20, 200) == every


@pytest.mark.parametrize("rate", [300, 2000, 0, -5, math.nan, math.inf, 7, 30, 4.9, 1e-3])
def test_other_rates_are_refused_naming_the_rates_that_work(rate):
    with pytest.raises(UserError) as e:
        traces.trace_every("--trace-rate", rate, 1000.0, 20, 200)
    msg = str(e.value)
    assert msg.startswith(f"--trace-rate {rate:g}: ") and "\n" not in msg
    assert WORKS_1K in msg and "50/m Hz for a whole m from 2 to 10" in msg


def test_the_stabilised_rates():
    # 4 kHz control, IK at 50 Hz: 80 steps per IK period; the default 10 steps is 400 Hz
    assert traces.trace_every("--trace-rate", 400, 4000.0, 80, 32000) == 10
    with pytest.raises(UserError, match="4000, 2000, 1000, 800, 500, 400, 250, 200, 100, 50 Hz"):
        traces.trace_every("--trace-rate", 3000, 4000.0, 80, 32000)


def test_user_mistakes_are_one_line_before_any_run(tmp_path, run_cli, monkeypatch):
    base = ["simulate", "--seeds", "1", "--duration", "0.1"]
    rc, _, err = run_cli(base + ["--save", tmp_path / "a", "--trace-rate", "300"])
    assert_one_line_error(rc, err, "--trace-rate 300", WORKS_1K)
    rc, _, err = run_cli(base + ["--trace-rate", "1000"])
    assert_one_line_error(rc, err, "--trace-rate 1000", "needs --save DIR")
    rc, _, err = run_cli(["simulate", "--seeds", "2000", "--duration", "8", "--save",
                          tmp_path / "b", "--trace-rate", "1000"])
    assert_one_line_error(rc, err, "--trace-rate", "16000000 trace rows", "maximum 10000000")
    rc, _, err = run_cli(base + ["--save", tmp_path / "c", "--trace-rate", "1000",
                                 "--trace-format", "csv,xlsx"])
    assert_one_line_error(rc, err, "--trace-format csv,xlsx", "unknown trace format 'xlsx'",
                          "csv, npz, mat")
    rc, _, err = run_cli(base + ["--save", tmp_path / "d", "--trace-format", "npz"])
    assert_one_line_error(rc, err, "--trace-format npz", "needs --save DIR and --trace-rate")
    (tmp_path / "e" / "traces.mat").mkdir(parents=True)   # a folder where the file goes
    rc, _, err = run_cli(base + ["--save", tmp_path / "e", "--trace-rate", "1000",
                                 "--trace-format", "mat"])
    assert_one_line_error(rc, err, "--save", "traces.mat", "is an existing folder")
    monkeypatch.setitem(sys.modules, "scipy", None)       # scipy not installed
    monkeypatch.setitem(sys.modules, "scipy.io", None)
    rc, _, err = run_cli(base + ["--save", tmp_path / "f", "--trace-rate", "1000",
                                 "--trace-format", "csv,mat"])
    assert_one_line_error(rc, err, "--trace-format mat", "needs scipy", "not installed")
    assert not any((tmp_path / d).exists() for d in "abcdf")


def test_help_names_the_columns_and_formats():
    from gimbal_jax.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if hasattr(a, "choices") and a.choices
               and "simulate" in a.choices)
    text = " ".join(sub.choices["simulate"].format_help().split())
    assert "--trace-rate HZ" in text and "traces.csv" in text and "--trace-format" in text
    assert "traces.mat" in text and "scipy" in text
    assert traces.COLUMNS_HELP in text and ", ".join(traces.RUN_COLUMNS) in text
    text = " ".join(sub.choices["report"].format_help().split())
    for frag in ("--csv OUT", "q_enc_J_rad", "q_cmd_J_rad", "los_error_enc_deg",
                 "are left out", "FLAG_GYRO", ".mat"):
        assert frag in text, frag


def test_columns_and_joint_labels():
    sig = {"q": np.zeros((3, 5, 2)), "gyro": None, "los_error": np.ones((3, 5)),
           "v": np.arange(30.0).reshape(3, 5, 2)}
    cols = traces.columns(sig, ["az", "el"])
    assert [c for c, _ in cols] == ["q_az_rad", "q_el_rad", "v_az_V", "v_el_V",
                                    "los_error_deg"]
    assert np.array_equal(cols[3][1], sig["v"][..., 1])
    gy = traces.columns({"gyro": np.zeros((4, 2))}, ["az", "el"])
    assert [c for c, _ in gy] == ["gyro_az_rad_s", "gyro_el_rad_s"]
    assert traces.joint_labels(["azimuth", "elevation"]) == ["azimuth", "elevation"]
    # a name that is no MATLAB identifier: every joint by its index
    assert traces.joint_labels(["yaw", "roll axis"]) == ["joint0", "joint1"]
    with pytest.raises(ValueError, match="3 joints, expected 2"):
        traces.columns({"q": np.zeros((5, 3))}, ["az", "el"])


@pytest.fixture(scope="module")
def dense(tmp_path_factory):
    """``simulate --trace-rate 1000`` (2 seeds × S1, none × 0.1 s) in every format:
    (folder, JSON summary).  The analytic IK: the traces' writing is solver-blind, and its
    closed loop compiles in about half the hybrid's time."""
    import contextlib
    import io
    import os

    from gimbal_jax.cli.main import main

    folder = tmp_path_factory.mktemp("traces") / "dense"
    out = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(out):
        mp.setenv("GIMBAL_JAX_NO_CACHE", "1")   # as run_cli
        mp.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))
        rc = main(["simulate", "--solver", "analytic", "--seeds", "2", "--scenario",
                   "S1,none", "--duration", "0.1", "--json", "--save", str(folder), "--trace-rate", "1000",
                   "--trace-format", "csv,npz,mat"])
    assert rc == 0
    return folder, out.getvalue()


def _read_csv(path):
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        return tuple(reader.fieldnames), list(reader)


def test_csv_round_trips_and_matches_the_default_traces(tmp_path, run_cli, dense):
    """The CSV, read back with the csv module, has units in its header and holds
    runs.npz's traces (float32 exactly) at the requested rate; its every 10th sample is
    the default run's trace, and every metric (the percentiles too: they are of every
    control step) is the default run's."""
    folder, out_dense = dense
    args = ["simulate", "--solver", "analytic", "--seeds", "2", "--scenario", "S1,none",
            "--duration", "0.1", "--json"]
    rc, out_default, err = run_cli(args + ["--save", tmp_path / "default"])
    assert rc == 0, err
    assert json.loads(out_dense) == json.loads(out_default)
    assert sorted(p.name for p in (tmp_path / "default").iterdir()) == ["runs.npz",
                                                                          "summary.json"]
    assert sorted(p.name for p in folder.iterdir()) == ["runs.npz", "summary.json",
                                                        "traces.csv", "traces.mat",
                                                        "traces.npz"]
    head, rows = _read_csv(folder / "traces.csv")
    assert head == SIM_COLUMNS
    z = dict(np.load(folder / "runs.npz"))
    z0 = dict(np.load(tmp_path / "default" / "runs.npz"))
    n_runs, n_t = z["trace_deg"].shape
    assert (n_runs, n_t) == (4, 100) and len(rows) == n_runs * n_t
    assert "trace_t_s" not in z0 and set(z) - set(z0) == {"trace_t_s"}
    np.testing.assert_allclose(z["trace_t_s"], np.arange(1, 101) * 1e-3, rtol=0, atol=1e-15)
    col = lambda k, f=float: np.array([f(r[k]) for r in rows]).reshape(n_runs, n_t)
    assert np.array_equal(col("run", int), np.repeat(np.arange(n_runs), n_t).reshape(n_runs, n_t))
    assert [rows[r * n_t]["scenario"] for r in range(n_runs)] == list(z["scenario"])
    assert [rows[r * n_t]["trajectory"] for r in range(n_runs)] == list(z["trajectory"])
    assert np.array_equal(col("seed", int)[:, 0], z["seed"])
    np.testing.assert_allclose(col("t_s"), np.broadcast_to(z["trace_t_s"], (n_runs, n_t)),
                               rtol=1e-9, atol=0)
    # the traces' own precision (float32, or float64 where a test enabled x64) exactly
    same = lambda k: col(k).astype(z["trace_deg"].dtype)
    assert np.array_equal(same("los_error_deg"), z["trace_deg"])
    assert np.array_equal(same("los_az_deg"), z["los_azel_deg"][..., 0])
    assert np.array_equal(same("los_el_deg"), z["los_azel_deg"][..., 1])
    # the joint signals: the NPZ's arrays exactly; the encoder-seen LOS error at every
    # step averages to the run's encoder_los_error_deg; no disturbance without a scenario
    t = dict(np.load(folder / "traces.npz"))
    assert tuple(t["columns"]) == SIM_COLUMNS
    for k in SIM_COLUMNS[5:]:
        assert t[k].shape == (n_runs, n_t) and np.array_equal(same(k), t[k]), k
    np.testing.assert_allclose(t["los_error_enc_deg"].mean(axis=1),
                               z["encoder_los_error_deg"], rtol=1e-5)
    none = z["scenario"] == "none"
    assert not np.any(t["tau_dist_azimuth_Nm"][none])
    assert np.all(np.isfinite(np.stack([t[k] for k in SIM_COLUMNS[5:]])))
    # the same runs: the default traces are every 10th sample of the dense ones
    assert np.array_equal(z["trace_deg"][:, 9::10], z0["trace_deg"])
    assert np.array_equal(z["los_azel_deg"][:, 9::10], z0["los_azel_deg"])
    for k in z0:
        if k not in ("trace_deg", "los_azel_deg"):
            num = z0[k].dtype.kind == "f"
            assert np.array_equal(z[k], z0[k], equal_nan=num), k


def test_npz_and_mat_round_trip(dense):
    """traces.npz and traces.mat (scipy.io.loadmat) hold the same arrays: every column
    (runs, samples), t_s, run/scenario/trajectory/seed and the CSV header."""
    scipy_io = pytest.importorskip("scipy.io")
    folder, _ = dense
    t = dict(np.load(folder / "traces.npz"))
    m = scipy_io.loadmat(folder / "traces.mat")
    assert set(t) <= set(m)
    text = lambda a: [str(np.asarray(x).reshape(-1)[0]) for x in np.asarray(a).reshape(-1)]
    for k, v in t.items():
        if v.dtype.kind == "U":   # cell arrays of strings in the .mat
            assert text(m[k]) == list(v), k
        else:
            assert m[k].dtype == v.dtype and np.array_equal(m[k].reshape(v.shape), v), k
    assert t["t_s"].shape == (100,) and m["t_s"].shape == (1, 100)   # rows for MATLAB
    assert list(t["scenario"]) == ["S1", "S1", "none", "none"]
    assert np.array_equal(t["seed"], [0, 1, 0, 1]) and np.array_equal(t["run"], np.arange(4))


# ------------------------------------------------------------------ a hardware-loop log

@pytest.fixture(scope="module")
def hil_log(tmp_path_factory):
    """A 0.1 s circular run of the host loop against the in-process virtual device
    (hil/loopback.py, the kinematic plant at the start pose), its log headed as gimbal-jax
    hil heads it (the config's joint names); returns (log path, {device time: the
    reference the firmware followed})."""
    from gimbal_jax.components.plant_arrays import encoder_decoding
    from gimbal_jax.config import load_config
    from gimbal_jax.hil.device import Firmware
    from gimbal_jax.hil.host import HilOptions, run_hil
    from gimbal_jax.hil.loopback import LoopbackLink
    from gimbal_jax.hil.planner import Planner
    from gimbal_jax.runtime import load_solver
    from gimbal_jax.twin.gimbal import KinematicPlant

    class Plant(KinematicPlant):   # the reference the device followed, per period
        def step(self, voltage, dt):
            ref = getattr(self, "ref", None)
            self.followed = None if ref is None else np.array(ref, float)
            super().step(voltage, dt)

    class Recording(Firmware):     # ... by the device time its telemetry carries
        def tick(self):
            out = super().tick()
            if self.plant.followed is not None:
                self.refs[round(self.t, 6)] = self.plant.followed
            return out

    root = tmp_path_factory.mktemp("hil")
    cfg = load_config(CONFIGS / "two_axis.yaml")
    solver = load_solver(write_numpy_artifact(root / "solver.npz", cfg.gimbal))
    fw = Recording(Plant(cfg, q0=Planner(solver, 1, 50.0, 3.0, 1e-4).ik(
        0.0, np.zeros(2))), boot_seed=7)
    fw.refs = {}
    log = str(root / "run.log")
    o = HilOptions(port="loopback", duration_s=0.1, log_path=log, settle_s=0.05)
    names = {"gimbal": {"joints": [{"name": j.name} for j in cfg.gimbal.joints]}}
    summary, error = run_hil(o, solver, encoder_decoding(cfg),
                             header_extra={"effective_config": names},
                             link=LoopbackLink(o, fw, None))
    assert error is None and summary["stopped"] == "completed"
    return log, fw.refs


def test_hil_log_converts_to_the_simulators_columns(tmp_path, run_cli, hil_log, dense):
    """``report LOG --csv OUT``: the log's tracking telemetry under the simulator's column
    names (a subsequence of its header: the columns the log has), values as logged, q_cmd
    the reference the device followed; the same arrays as .npz and .mat."""
    from gimbal_jax.hil.log import read_log

    log, refs = hil_log
    rc, out, err = run_cli(["report", log, "--csv", tmp_path / "hil.csv"])
    assert rc == 0, err
    assert out.startswith(f"wrote {tmp_path / 'hil.csv'} (")
    head, rows = _read_csv(tmp_path / "hil.csv")
    sim_head, _ = _read_csv(dense[0] / "traces.csv")
    shared = ("t_s",) + tuple(f"{k}_{j}_{u}" for k, u in (
        ("q_enc", "rad"), ("q_cmd", "rad"), ("gyro", "rad_s"), ("v", "V"), ("i", "A"))
        for j in JOINTS) + ("los_error_enc_deg",)
    assert head == shared
    # the simulator's header has every column the log has (but the gyro: two_axis.yaml
    # has none), in the same order: the files overlay column by column
    on_sim = [c for c in head if not c.startswith("gyro_")]
    assert [c for c in sim_head if c in on_sim] == on_sim
    # the rows are the tracking telemetry, its values exactly as logged
    recs = read_log(log)
    tel = [r for r in recs if r["type"] == "telemetry" and "err_deg" in r
           and not r.get("recovering") and 0.0 <= r["t_traj"] <= 0.1]
    assert len(rows) == len(tel) >= 95
    for r, rec in zip(rows, tel):
        assert float(r["t_s"]) == rec["t_traj"]
        assert float(r["los_error_enc_deg"]) == rec["err_deg"]
        for k, j in enumerate(JOINTS):
            assert float(r[f"q_enc_{j}_rad"]) == rec["q"][k]
            assert float(r[f"v_{j}_V"]) == rec["voltage"][k]
            assert float(r[f"i_{j}_A"]) == rec["current"][k]
            assert float(r[f"gyro_{j}_rad_s"]) == rec["gyro"][k]
        # the reference the firmware followed over the period before the sample (the
        # setpoint as sent is float32 on the wire, as logged rounded to 1e-7 rad)
        q_cmd = [float(r[f"q_cmd_{j}_rad"]) for j in JOINTS]
        np.testing.assert_allclose(q_cmd, refs[round(rec["t_dev"], 6)], rtol=0, atol=2e-7)
    # the conversion imports no JAX (the hardware-loop room's rule)
    import subprocess

    code = ("import sys; from gimbal_jax.cli.main import main; "
            f"rc = main(['report', {log!r}, '--csv', {str(tmp_path / 'again.csv')!r}]); "
            "sys.exit(rc or 3 * any(m == 'jax' or m.startswith('jax.') for m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "again.csv").read_text() == (tmp_path / "hil.csv").read_text()
    for fmt in ("npz", "mat"):
        if fmt == "mat":
            scipy_io = pytest.importorskip("scipy.io")
        rc, _, err = run_cli(["report", log, "--csv", tmp_path / f"hil.{fmt}"])
        assert rc == 0, err
        z = (dict(np.load(tmp_path / "hil.npz")) if fmt == "npz"
             else scipy_io.loadmat(tmp_path / "hil.mat"))
        for c in head:
            np.testing.assert_array_equal(np.asarray(z[c]).reshape(-1),
                                          [float(r[c]) for r in rows], err_msg=c)


def test_hil_conversion_mistakes_are_one_line(tmp_path, run_cli, hil_log, monkeypatch):
    log, _ = hil_log
    rc, _, err = run_cli(["report", log, "--csv", tmp_path / "no" / "such" / "x.csv"])
    assert_one_line_error(rc, err, "--csv", "does not exist")
    rc, _, err = run_cli(["report", log, "--csv", tmp_path / "x.xlsx"])
    assert_one_line_error(rc, err, "--csv", "unknown trace format 'xlsx'", ".csv, .npz or .mat")
    rc, _, err = run_cli(["report", tmp_path, "--csv", tmp_path / "x.csv"])
    assert_one_line_error(rc, err, "--csv", "only for a hardware-loop log")
    garbage = tmp_path / "garbage.log"
    garbage.write_bytes(b"\x00\xff not a log\n")
    rc, _, err = run_cli(["report", garbage, "--csv", tmp_path / "x.csv"])
    assert_one_line_error(rc, err, str(garbage), "not written")
    damaged = tmp_path / "damaged.log"      # a telemetry record cut down to one joint
    lines = open(log).read().splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith('{"type":"telemetry"')
             and '"err_deg"' in line)
    rec = json.loads(lines[k])
    rec["q"] = rec["q"][:1]
    damaged.write_text("\n".join(lines[:k] + [json.dumps(rec)] + lines[k + 1:]) + "\n")
    rc, _, err = run_cli(["report", damaged, "--csv", tmp_path / "x.csv"])
    assert_one_line_error(rc, err, str(damaged), "q is [", "expected 2 numbers")
    header_only = tmp_path / "header.log"   # a run cut short before tracking
    header_only.write_text(lines[0] + "\n")
    rc, _, err = run_cli(["report", header_only, "--csv", tmp_path / "x.csv"])
    assert_one_line_error(rc, err, "no tracking telemetry")
    monkeypatch.setitem(sys.modules, "scipy", None)   # scipy not installed
    monkeypatch.setitem(sys.modules, "scipy.io", None)
    rc, _, err = run_cli(["report", log, "--csv", tmp_path / "x.mat"])
    assert_one_line_error(rc, err, "--csv", "needs scipy")
    assert not list(tmp_path.glob("x.*"))
