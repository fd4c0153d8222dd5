"""``gimbal-jax export``: parameters, sweep selection, validation errors, the artifact."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from conftest import CONFIGS, assert_one_line_error
from gimbal_jax.config import ConfigError, load_solver_params
from gimbal_jax.config.solver import BOUND_RULE_CHOICES, STRATEGY_CHOICES
from gimbal_jax.deploy.sweep import pick_best
from gimbal_jax.runtime import load_solver, read_artifact

PARAMS = """\
solver:
  name: hybrid
  seed: 3
  de: {F: 0.6, CR: 0.8}
  hybrid: {spread_deg: 1.0}
"""


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """One CLI export with a params file (module scope; in-process)."""
    from gimbal_jax.cli.main import main

    d = tmp_path_factory.mktemp("export")
    params = d / "p.yaml"
    params.write_text(PARAMS)
    out = d / "solver.npz"
    old = os.environ.get("GIMBAL_JAX_NO_CACHE")
    os.environ["GIMBAL_JAX_NO_CACHE"] = "1"
    try:
        rc = main(["export", "--config", str(CONFIGS / "two_axis.yaml"), "--params",
                   str(params), "--out", str(out)])
    finally:
        if old is None:
            del os.environ["GIMBAL_JAX_NO_CACHE"]
        else:
            os.environ["GIMBAL_JAX_NO_CACHE"] = old
    assert rc == 0
    return out, params


def test_artifact_holds_every_parameter(exported):
    out, params = exported
    art = read_artifact(out)
    m = art.metadata
    assert m["format_version"] == 1 and m["source"] == {"kind": "params", "file": str(params)}
    p = m["solver"]
    assert p["name"] == "hybrid" and p["seed"] == 3
    assert p["fabrik"] == {"tol": 1e-4, "max_iterations": 15, "joint_gain": [1.0, 1.0]}
    assert p["de"] == {"strategy": "best1bin", "bound_rule": "reinit", "pop_size": 50,
                       "generations": 25, "F": 0.6, "CR": 0.8, "tol": 1e-4,
                       "stall_generations": 0, "stall_tol": 1e-6}
    assert p["hybrid"] == {"n_spread": 25, "spread": pytest.approx(np.radians(1.0)),
                           "polish_steps": 3}
    assert set(p["weights"]) == {"motion", "smooth", "limit", "margin", "roll", "inertia"}
    assert art.chain["origins"].shape == (2, 3)
    for k in ("targets", "q_prev", "q", "error", "status", "fabrik_q", "de_u", "lm_q"):
        assert f"selftest_{k}" in art.arrays
    assert not [f for f in os.listdir(out.parent) if f.startswith(".tmp")]  # atomic write
    s = load_solver(out)
    assert s.seed == 3 and s.F == 0.6


def test_export_compiles_through_the_one_cache(exported):
    """The exporter's own programs (one DE generation, the LM polish) are held by the
    one bounded compile cache, keyed by what they are specialised on (issue 24)."""
    from gimbal_jax import compiled

    kinds = {k[0] for k in compiled._PROGRAMS if isinstance(k, tuple)}
    assert {"export_de_generation", "export_lm_polish"} <= kinds


def test_example_params_file_is_valid():
    sp = load_solver_params(CONFIGS.parent / "solver" / "hybrid.yaml")
    assert sp.name == "hybrid" and sp.de.pop_size == 50
    assert sp.de.stall_generations == 0            # the stall rule off: the paper's DE


def test_firmware_params_file_is_hybrid_yaml_with_the_stall_rule():
    """hybrid_firmware.yaml (the deployed solver, solver_bench's) is hybrid.yaml's solver
    with DE's stall rule on, nothing else changed."""
    import dataclasses

    base = load_solver_params(CONFIGS.parent / "solver" / "hybrid.yaml")
    fw = load_solver_params(CONFIGS.parent / "solver" / "hybrid_firmware.yaml")
    assert (fw.de.stall_generations, fw.de.stall_tol) == (3, 1e-6)
    assert dataclasses.replace(fw, de=dataclasses.replace(fw.de, stall_generations=0)) == base


def test_config_choices_match_the_solvers():
    from gimbal_jax.runtime.de import BOUND_RULES as RT_B, MUTATIONS, STRATEGIES as RT_S
    from gimbal_jax.solvers.bounds import BOUND_RULES
    from gimbal_jax.solvers.de import STRATEGIES

    assert set(STRATEGY_CHOICES) == set(STRATEGIES) == set(RT_S) == set(MUTATIONS)
    assert set(BOUND_RULE_CHOICES) == set(BOUND_RULES) == set(RT_B)


@pytest.mark.parametrize("body,fragments", [
    ("solver:\n  de: {Fx: 0.5}\n", ("solver.de.Fx", "unknown key", "did you mean 'F'")),
    ("solver:\n  de: {CR: 1.5}\n", ("solver.de.CR", "<= 1.0")),
    ("solver:\n  de: {pop_size: 2}\n", ("solver.de.pop_size", ">= 4")),
    ("solver:\n  name: pso\n", ("solver.name", "expected one of")),
    ("solver:\n  de: {strategy: best2bin}\n", ("solver.de.strategy", "best1bin")),
    ("solver:\n  hybrid: {n_spread: 49}\n", ("solver.hybrid.n_spread", "at most")),
    ("solver:\n  fabrik: {joint_gain: [1, 1, 1]}\n", ("solver.fabrik.joint_gain",
                                                      "1 or 2 values")),
    ("solver: [1, 2]\n", ("solver", "expected a mapping")),
    ("solver:\n  de: {stall_generations: -1}\n", ("solver.de.stall_generations", ">= 0")),
    ("solver:\n  de: {stall_generations: 2.5}\n", ("solver.de.stall_generations",)),
    ("solver:\n  de: {stall_tol: -1.0e-6}\n", ("solver.de.stall_tol", ">= 0")),
])
def test_params_validation_errors(tmp_path, run_cli, body, fragments):
    p = tmp_path / "bad.yaml"
    p.write_text(body)
    rc, _, err = run_cli(["export", "--params", p, "--out", tmp_path / "x.npz"])
    assert_one_line_error(rc, err, *fragments)
    assert not (tmp_path / "x.npz").exists()


def test_cli_usage_errors(tmp_path, run_cli):
    rc, _, err = run_cli(["export", "--out", tmp_path / "x.txt"])
    assert_one_line_error(rc, err, ".npz")
    rc, _, err = run_cli(["export", "--out", tmp_path / "nope" / "x.npz"])
    assert_one_line_error(rc, err, "does not exist")
    rc, _, err = run_cli(["export", "--metric", "m", "--out", tmp_path / "x.npz"])
    assert_one_line_error(rc, err, "--from-sweep")
    rc, _, err = run_cli(["export", "--from-sweep", tmp_path, "--out", tmp_path / "x.npz"])
    assert_one_line_error(rc, err, "no results.csv or results.json")


SWEEP_CSV = """\
scenario,seed,param.de.F,param.de.CR,los_error_deg.mean,time_ms
sin,0,0.8,0.9,0.050,6.0
sin,1,0.8,0.9,0.070,6.1
sin,0,0.5,0.7,0.040,5.9
sin,1,0.5,0.7,0.045,6.4
sin,0,0.6,0.9,0.030,5.0
sin,1,0.6,0.9,0.090,5.1
sin,0,0.3,0.9,nan,5.0
"""


def test_pick_best_groups_rows_and_records(tmp_path):
    (tmp_path / "results.csv").write_text(SWEEP_CSV)
    section, rec = pick_best(tmp_path)
    assert section == {"de": {"F": 0.5, "CR": 0.7}}         # mean 0.0425 beats 0.06, 0.06
    assert rec["rows"] == [2, 3] and rec["value"] == pytest.approx(0.0425)
    assert rec["n_rows"] == 7 and rec["n_groups"] == 3 and rec["file"] == "results.csv"
    section, rec = pick_best(tmp_path, metric="time_ms", maximize=True)
    assert section == {"de": {"F": 0.5, "CR": 0.7}} and rec["direction"] == "max"  # 6.15 ms
    with pytest.raises(ConfigError, match="no metric column 'nope'"):
        pick_best(tmp_path, metric="nope")


def test_pick_best_from_json(tmp_path):
    rows = [{"params": {"de": {"F": 0.7}}, "los_error_deg": {"mean": 0.2}},
            {"params": {"de": {"F": 0.9}}, "los_error_deg": {"mean": 0.1}}]
    (tmp_path / "results.json").write_text(json.dumps({"rows": rows}))
    section, rec = pick_best(tmp_path)
    assert section == {"de": {"F": 0.9}} and rec["rows"] == [1]


def test_cli_from_sweep_records_the_row(tmp_path, run_cli, exported):
    (tmp_path / "results.csv").write_text(SWEEP_CSV)
    out = tmp_path / "s.npz"
    rc, stdout, err = run_cli(["export", "--from-sweep", tmp_path, "--out", out])
    assert rc == 0, err
    assert "best row" in stdout and "[2, 3]" in stdout
    m = read_artifact(out).metadata
    assert m["source"]["kind"] == "sweep" and m["source"]["rows"] == [2, 3]
    assert m["source"]["metric"] == "los_error_deg.mean"
    assert m["solver"]["de"]["F"] == 0.5 and m["solver"]["de"]["CR"] == 0.7


def test_cli_from_sweep_bad_row_is_a_config_error(tmp_path, run_cli):
    (tmp_path / "results.csv").write_text("param.de.CR,los_error_deg.mean\n2.0,0.1\n")
    rc, _, err = run_cli(["export", "--from-sweep", tmp_path, "--out", tmp_path / "x.npz"])
    assert_one_line_error(rc, err, "solver.de.CR", "best row 0")
