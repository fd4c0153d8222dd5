"""Issue 27 item 7: ``simulate --save DIR --trace-rate HZ`` writes per-run time traces
(LOS error, LOS azimuth/elevation) as DIR/traces.csv beside runs.npz / summary.json."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from conftest import assert_one_line_error
from gimbal_jax.cli import traces
from gimbal_jax.cli.common import UserError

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


def test_user_mistakes_are_one_line_before_any_run(tmp_path, run_cli):
    base = ["simulate", "--seeds", "1", "--duration", "0.1"]
    rc, _, err = run_cli(base + ["--save", tmp_path / "a", "--trace-rate", "300"])
    assert_one_line_error(rc, err, "--trace-rate 300", WORKS_1K)
    rc, _, err = run_cli(base + ["--trace-rate", "1000"])
    assert_one_line_error(rc, err, "--trace-rate 1000", "needs --save DIR")
    rc, _, err = run_cli(["simulate", "--seeds", "2000", "--duration", "8", "--save",
                          tmp_path / "b", "--trace-rate", "1000"])
    assert_one_line_error(rc, err, "--trace-rate", "16000000 trace rows", "maximum 10000000")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_help_names_the_csv_and_why_no_mat():
    from gimbal_jax.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if hasattr(a, "choices") and a.choices
               and "simulate" in a.choices)
    text = " ".join(sub.choices["simulate"].format_help().split())
    assert "--trace-rate HZ" in text and "traces.csv" in text and "scipy" in text
    assert ", ".join(traces.COLUMNS) in text


def test_csv_round_trips_and_matches_the_default_traces(tmp_path, run_cli):
    """The CSV, read back with the csv module, holds runs.npz's traces (float32 exactly)
    at the requested rate; its every 10th sample is the default run's trace, and every
    metric (the percentiles too: they are of every control step) is the default run's."""
    args = ["simulate", "--seeds", "2", "--scenario", "S1,none", "--duration", "0.1",
            "--json"]
    rc, out_dense, err = run_cli(args + ["--save", tmp_path / "dense", "--trace-rate",
                                         "1000"])
    assert rc == 0, err
    rc, out_default, err = run_cli(args + ["--save", tmp_path / "default"])
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "default").iterdir()) == ["runs.npz",
                                                                          "summary.json"]
    with open(tmp_path / "dense" / "traces.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == traces.COLUMNS
        rows = list(reader)
    z = dict(np.load(tmp_path / "dense" / "runs.npz"))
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
    # the same runs: the default traces are every 10th sample of the dense ones
    assert np.array_equal(z["trace_deg"][:, 9::10], z0["trace_deg"])
    assert np.array_equal(z["los_azel_deg"][:, 9::10], z0["los_azel_deg"])
    for k in z0:
        if k not in ("trace_deg", "los_azel_deg"):
            num = z0[k].dtype.kind == "f"
            assert np.array_equal(z[k], z0[k], equal_nan=num), k
