"""Sweeps (issue 6): spec validation, expansion, SIGKILL + resume equals uninterrupted,
report on a finished sweep.  Runs are 0.1 s long and use the analytic solver."""
from __future__ import annotations

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import CONFIGS, REPO, assert_one_line_error, tiny_sweep_spec

BASE = str(CONFIGS / "two_axis.yaml")

GOOD = f"""\
base_config: {BASE}
solvers: [analytic]
scenarios: [S1, S2]
trajectories: [circular]
seeds: 3
simulation: {{duration_s: 0.1}}
axes:
  - {{param: controller.gains.kp_pos, values: [30.0, 50.0]}}
chunk_size: 2
"""


def _write(tmp_path, text, name="spec.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


BAD_SPECS = [
    ("unknown key", GOOD.replace("seeds: 3", "seed: 3"), "seed", "did you mean 'seeds'"),
    ("unknown solver", GOOD.replace("[analytic]", "[hybird]"), "solvers[0]", "did you mean"),
    ("unknown scenario", GOOD.replace("[S1, S2]", "[S1, S9]"), "scenarios[1]", "S9"),
    ("unknown trajectory", GOOD.replace("[circular]", "[circle]"), "trajectories[0]", "circular"),
    ("bad seeds", GOOD.replace("seeds: 3", "seeds: -2"), "seeds", "positive"),
    ("seeds list of strings", GOOD.replace("seeds: 3", "seeds: [a, b]"), "seeds", "integers"),
    ("missing solvers", GOOD.replace("solvers: [analytic]\n", ""), "solvers", "missing"),
    ("missing base", GOOD.replace(f"base_config: {BASE}\n", ""), "base_config", "missing"),
    ("base not found", GOOD.replace(BASE, "/nonexistent/x.yaml"), "base_config", "not found"),
    ("axis without namespace", GOOD.replace("controller.gains.kp_pos", "kp_pos"), "axes[0].param",
     "namespace"),
    ("unknown gain", GOOD.replace("gains.kp_pos", "gains.kp_position"), "axes[0].param",
     "did you mean 'kp_pos'"),
    ("unknown old gain", GOOD.replace("controller.gains.kp_pos", "gains.kp_position"),
     "axes[0].param", "unknown gain"),
    ("unknown config key", GOOD.replace("controller.gains.kp_pos", "hardware.gearhead.backlsh_deg"),
     "axes[0].param", "did you mean 'backlash_deg'"),
    ("config key not swept", GOOD.replace("controller.gains.kp_pos", "hardware.motor.model"),
     "axes[0].param", "does not vary"),
    ("config value out of range", GOOD.replace("controller.gains.kp_pos, values: [30.0, 50.0]",
                                               "hardware.gearhead.backlash_deg, values: [0.5, -1]"),
     "axes[0].values[1]", ">= 0"),
    ("config choice typo", GOOD.replace("controller.gains.kp_pos, values: [30.0, 50.0]",
                                        "controller.predictor, values: [hold, kalmann]"),
     "axes[0].values[1]", "did you mean 'kalman'"),
    ("two axes, one field", GOOD.replace("axes:\n", "axes:\n  - {param: gains.kp_pos, values: [1.0]}\n"),
     "axes[1].param", "keep one of them"),
    ("two value kinds", GOOD.replace("values: [30.0, 50.0]", "values: [1.0], range: [0, 1, 3]"),
     "axes[0]", "exactly one of"),
    ("bad range", GOOD.replace("values: [30.0, 50.0]", "range: [0, 1, 2.5]"), "axes[0].range",
     "integer"),
    ("log range non-positive", GOOD.replace("values: [30.0, 50.0]", "log_range: [0, 1, 3]"),
     "axes[0].log_range", "positive"),
    ("param of no solver", GOOD.replace("controller.gains.kp_pos", "params.de.F"), "axes[0].param",
     "none of the solvers"),
    ("bad mode", GOOD + "mode: cross\n", "mode", "grid"),
    ("zip lengths", GOOD.replace("chunk_size: 2", "mode: zip\nchunk_size: 2").replace(
        "axes:\n", "axes:\n  - {param: controller.gains.ki_pos, values: [1.0, 2.0, 3.0]}\n"), "axes",
     "equal length"),
    ("bad static value", GOOD.replace("[analytic]", "[de]").replace(
        "controller.gains.kp_pos, values: [30.0, 50.0]", "solver.strategy, values: [rand9]"),
     "axes[0].param", "strategy"),
    ("ik rate", GOOD.replace("duration_s: 0.1", "duration_s: 0.1, ik_rate_hz: 33"),
     "simulation.ik_rate_hz", "divid"),
    ("nan value", GOOD.replace("values: [30.0, 50.0]", "values: [.nan]"), "axes[0].values[0]",
     "finite"),
    ("chunk zero", GOOD.replace("chunk_size: 2", "chunk_size: 0"), "chunk_size", "> 0"),
]


@pytest.mark.parametrize("label,text,path,frag", BAD_SPECS, ids=[b[0] for b in BAD_SPECS])
def test_malformed_specs_give_one_line_errors(label, text, path, frag, tmp_path, run_cli):
    spec = _write(tmp_path, text)
    rc, out, err = run_cli(["sweep", spec, "--dry-run"])
    line = assert_one_line_error(rc, err, str(spec), path)
    assert frag.lower() in line.lower(), line


def test_dry_run_counts_cases_and_groups(tmp_path, run_cli):
    rc, out, err = run_cli(["sweep", _write(tmp_path, GOOD), "--dry-run"])
    assert rc == 0, err
    assert "12 cases in 1 compiled groups" in out
    assert "estimated time" in out


def test_shipped_sweeps_are_valid(run_cli):
    for name in ("paper", "de_params", "hybrid_budget", "smoke"):
        rc, out, err = run_cli(["sweep", REPO / "sweeps" / f"{name}.yaml", "--dry-run"])
        assert rc == 0, (name, err)


def _run_sweep(spec, out, cache=None):
    """``gimbal-jax sweep`` in its own process; with ``cache``, the persistent
    compilation cache in that (test-private) folder, else none."""
    env = dict(os.environ, GIMBAL_JAX_NO_CACHE="1")
    if cache is not None:
        del env["GIMBAL_JAX_NO_CACHE"]
        env["GIMBAL_JAX_CACHE_DIR"] = str(cache)
    return subprocess.Popen([sys.executable, "-m", "gimbal_jax", "sweep", str(spec), "--out",
                             str(out), "--quiet"], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    spec = _write(tmp_path, GOOD)
    # The interrupted run compiles for itself into an empty private compilation cache
    # (so the kill still lands part-way through its chunks: the program is written to
    # the cache after its compilation, before the first chunk runs); the uninterrupted
    # reference and the resumed run then read it, side by side (one compilation in all).
    cache = tmp_path / "jax-cache"
    # interrupted: kill -9 once the first chunk has landed
    proc = _run_sweep(spec, tmp_path / "cut", cache=cache)
    chunks = tmp_path / "cut" / "chunks"
    t0 = time.time()
    while time.time() - t0 < 600:
        if chunks.exists() and any(p.suffix == ".npz" for p in chunks.iterdir()):
            break
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    killed = proc.poll() is None
    if killed:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    done_before = sorted(p.name for p in chunks.iterdir() if p.suffix == ".npz")
    assert done_before, "no chunk finished before the kill"
    assert not any(".tmp" in p.name for p in chunks.iterdir() if p.suffix == ".npz")
    stamps = {n: (chunks / n).stat().st_mtime_ns for n in done_before}
    ref = _run_sweep(spec, tmp_path / "ref", cache=cache)
    again = _run_sweep(spec, tmp_path / "cut", cache=cache)
    _, ref_err = ref.communicate(timeout=600)
    assert ref.returncode == 0, ref_err
    assert again.wait(timeout=600) == 0, again.stderr.read()
    # finished chunks were not recomputed
    for n, st in stamps.items():
        assert (chunks / n).stat().st_mtime_ns == st
    a = json.loads((tmp_path / "ref" / "results.json").read_text())
    b = json.loads((tmp_path / "cut" / "results.json").read_text())
    assert a == b
    za, zb = np.load(tmp_path / "ref" / "traces.npz"), np.load(tmp_path / "cut" / "traces.npz")
    np.testing.assert_array_equal(za["trace_deg"], zb["trace_deg"])


def test_resume_into_a_folder_of_another_sweep_is_refused(tmp_path, run_cli):
    spec = _write(tmp_path, tiny_sweep_spec(2))
    rc, out, err = run_cli(["sweep", spec, "--out", tmp_path / "o", "--quiet"])
    assert rc == 0, err
    other = _write(tmp_path, tiny_sweep_spec(3), "other.yaml")
    rc, out, err = run_cli(["sweep", other, "--out", tmp_path / "o", "--quiet"])
    assert_one_line_error(rc, err, "different sweep")
    # report on the finished one (no latency measurement: fast)
    rc, out, err = run_cli(["report", tmp_path / "o", "--no-latency"])
    assert rc == 0, err
    text = (tmp_path / "o" / "report.md").read_text()
    assert "LOS error per solver and scenario" in text
    assert (tmp_path / "o" / "fig1_error_over_time.png").exists()
    # the spec is named relative to the sweep folder, and that path leads to it
    shown = re.search(r"^- sweep: `([^`]+)`", text, re.M).group(1)
    assert not os.path.isabs(shown)
    assert (tmp_path / "o" / shown).resolve() == pathlib.Path(spec).resolve()
    rc, out, err = run_cli(["report", tmp_path / "nothing"])
    assert_one_line_error(rc, err, "no results.json")


def test_export_from_sweep_store_picks_the_best_setting(tmp_path):
    """``export --from-sweep`` reads the store's own columns (solver, solver.X, params.X)."""
    from gimbal_jax.deploy.sweep import pick_best

    d = tmp_path / "store"
    d.mkdir()
    (d / "manifest.json").write_text('{"fingerprint": "x"}')
    rows = []
    for spread, pol, err in ((0.001, 0, 0.9), (0.01, 0, 0.7), (0.001, 3, 0.8), (0.01, 3, 0.75)):
        for seed in (0, 1):
            rows.append({"solver": "hybrid", "scenario": "S1", "trajectory": "circular",
                         "seed": seed, "case": len(rows), "group": 0,
                         "los_error_deg": err + 0.01 * seed, "params.spread": spread,
                         "solver.polish_steps": pol, "gains.kp_pos": ""})
    rows.append({"solver": "analytic", "scenario": "S1", "trajectory": "circular", "seed": 0,
                 "case": 99, "group": 1, "los_error_deg": 0.1, "params.spread": "",
                 "solver.polish_steps": "", "gains.kp_pos": ""})
    import csv
    with open(d / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    section, record = pick_best(d)
    assert section["name"] == "hybrid"                  # analytic is not exportable
    assert section["hybrid"]["polish_steps"] == 0
    assert section["hybrid"]["spread_deg"] == pytest.approx(np.degrees(0.01))
    assert record["rows"] == [2, 3] and record["value"] == pytest.approx(0.705)


def test_reproduce_replaces_a_stale_output_folder(tmp_path):
    """reproduce's own folder left by another spec (e.g. an older committed report) is
    recomputed, not refused."""
    from gimbal_jax.cli.reproduce import _run_fresh_if_changed

    a = _write(tmp_path, tiny_sweep_spec(2), "a.yaml")
    # b differs from a in one more seed: the same compiled program (same chunk shape, the
    # seed the one leaf varying), so the recomputation costs no compile
    b = _write(tmp_path, tiny_sweep_spec(3), "b.yaml")
    out = tmp_path / "run"
    assert len(_run_fresh_if_changed(str(a), str(out))) == 2
    assert len(_run_fresh_if_changed(str(b), str(out))) == 3


def test_report_quotes_a_latency_measured_once(tmp_path, monkeypatch):
    """write_report(latency_ms=…) quotes that measurement in Table 3 (reproduce passes the
    one its claims quote) and times only the solvers it lacks."""
    from gimbal_jax.experiments import report
    from gimbal_jax.experiments.run import run_sweep

    spec = _write(tmp_path, tiny_sweep_spec(2))
    run_sweep(str(spec), str(tmp_path / "o"), progress=False)
    given = {"analytic": {"median_ms": 0.123456, "mean_ms": 0.2, "sd_ms": 0.01, "n": 200}}
    timed = []
    monkeypatch.setattr(report, "latency", lambda solvers: timed.append(list(solvers)) or {
        s: given["analytic"] for s in solvers})
    text = open(report.write_report(str(tmp_path / "o"), latency_ms=given)).read()
    assert timed == []
    row = [ln for ln in text.splitlines() if ln.startswith("| analytic |") and "0.123" in ln]
    assert len(row) == 1 and "0.2 ± 0.01" in row[0], row
    report.write_report(str(tmp_path / "o"), latency_ms={})
    assert timed == [["analytic"]]
