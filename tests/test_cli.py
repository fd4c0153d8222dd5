"""``gimbal-jax solve``: target formats, outputs, summaries and one-line user errors."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import (CONFIGS, N_SMALL, REPO, assert_one_line_error, numpy_venv_env,
                      write_numpy_artifact)

CONFIG = CONFIGS / "two_axis.yaml"


@pytest.fixture(scope="module")
def targets() -> np.ndarray:
    """N_SMALL reachable targets in front of the example gimbal (metres, base frame)."""
    rng = np.random.default_rng(42)
    az = rng.uniform(-2.5, 2.5, N_SMALL)
    el = rng.uniform(-0.5, 1.2, N_SMALL)
    d = rng.uniform(0.5, 20.0, N_SMALL)
    return np.stack([d * np.cos(el) * np.cos(az), d * np.cos(el) * np.sin(az),
                     0.06 - d * np.sin(el)], axis=1)


def write_targets(path, arr, kind):
    if kind == "npy":
        np.save(path, arr)
    elif kind == "npz":
        np.savez(path, targets=arr, other=np.zeros(2))
    elif kind == "csv-header":
        np.savetxt(path, arr, delimiter=",", header="x_m,y_m,z_m", comments="")
    elif kind == "csv":
        np.savetxt(path, arr, delimiter=", ", fmt="%.17g")
    elif kind == "csv-comments":
        with open(path, "w") as fh:
            fh.write("# targets for a test\n\nx, y, z\n")
            for row in arr:
                fh.write(";".join(repr(float(v)) for v in row) + "  # a point\n")
    return path


def solve_args(tmp_path, targets_path, *extra):
    return ["solve", "--config", CONFIG, "--targets", targets_path,
            "--out", tmp_path / "q.npy", *extra]


@pytest.mark.parametrize("kind, ext", [("npy", "npy"), ("npz", "npz"), ("csv", "csv"),
                                       ("csv-header", "csv"), ("csv-comments", "csv")])
def test_solve_formats_write_angles_and_summary(tmp_path, run_cli, targets, kind, ext):
    path = write_targets(tmp_path / f"targets.{ext}", targets, kind)
    rc, out, err = run_cli(solve_args(tmp_path, path))
    assert rc == 0, err
    q = np.load(tmp_path / "q.npy")
    assert q.shape == (N_SMALL, 2) and q.dtype == np.float64
    assert np.all(np.isfinite(q))
    lines = out.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"{N_SMALL} targets, solver analytic: pointing error median")
    assert f"status: ok {N_SMALL}" in lines[0] and "wrote" in lines[0]
    assert not (tmp_path / "q.npy.tmp.npy").exists()


def test_all_formats_give_the_same_angles(tmp_path, run_cli, targets):
    results = []
    for kind, ext in [("npy", "npy"), ("npz", "npz"), ("csv", "csv"), ("csv-header", "csv")]:
        path = write_targets(tmp_path / f"t_{kind}.{ext}", targets, kind)
        out = tmp_path / f"q_{kind}.npy"
        rc, _, err = run_cli(["solve", "--config", CONFIG, "--targets", path, "--out", out])
        assert rc == 0, err
        results.append(np.load(out))
    for q in results[1:]:
        np.testing.assert_allclose(q, results[0], atol=1e-12)


def test_json_summary(tmp_path, run_cli, targets):
    path = write_targets(tmp_path / "t.npy", targets, "npy")
    rc, out, err = run_cli(["solve", "--config", CONFIG, "--targets", path, "--json"])
    assert rc == 0, err
    summary = json.loads(out)
    assert {"count", "error_deg", "status", "solver"} <= set(summary)
    assert summary["count"] == N_SMALL
    assert summary["solver"] == "analytic"
    assert set(summary["error_deg"]) == {"median", "p95", "max"}
    assert 0 <= summary["error_deg"]["median"] <= summary["error_deg"]["p95"] \
        <= summary["error_deg"]["max"] < 1e-6
    assert summary["status"] == {"ok": N_SMALL}


def test_statuses_are_counted_in_the_summary(tmp_path, run_cli, targets):
    bad = targets.copy()
    bad[0] = [np.nan, 0.0, 0.0]
    bad[1] = [-5.0, 0.0, 0.06]
    path = write_targets(tmp_path / "t.npy", bad, "npy")
    rc, out, err = run_cli(["solve", "--config", CONFIG, "--targets", path, "--json"])
    assert rc == 0, err
    assert json.loads(out)["status"] == {"ok": N_SMALL - 2, "clamped": 1, "invalid": 1}


def test_default_targets_are_the_shipped_reference(run_cli):
    rc, out, err = run_cli(["solve", "--config", CONFIG, "--json"])
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["count"] == 2000
    assert summary["status"] == {"ok": 2000}
    assert summary["error_deg"]["max"] < 1e-6


def test_single_target_row_is_accepted(tmp_path, run_cli, targets):
    # a 1-D (3,) array is one target; the batch shape differs from N_SMALL, so
    # this compiles once more (kept tiny)
    path = tmp_path / "one.npy"
    np.save(path, targets[0])
    rc, out, err = run_cli(["solve", "--config", CONFIG, "--targets", path, "--out",
                            tmp_path / "q.npy"])
    assert rc == 0, err
    assert np.load(tmp_path / "q.npy").shape == (1, 2)


def _bad_targets(tmp_path, case):
    p = tmp_path
    if case == "missing":
        return p / "nope.npy", ["file not found"]
    if case == "wrong-shape":
        np.save(p / "t.npy", np.zeros((4, 2)))
        return p / "t.npy", ["(N, 3)", "(4, 2)"]
    if case == "wrong-rank":
        np.save(p / "t.npy", np.zeros((2, 4, 3)))
        return p / "t.npy", ["(N, 3)", "(2, 4, 3)"]
    if case == "zero-rows":
        np.save(p / "t.npy", np.zeros((0, 3)))
        return p / "t.npy", ["at least one target"]
    if case == "text-in-npy":
        (p / "t.npy").write_text("this is not numpy\n")
        return p / "t.npy", ["cannot read"]
    if case == "empty-npy":
        (p / "t.npy").write_bytes(b"")
        return p / "t.npy", ["cannot read"]
    if case == "object-npy":
        np.save(p / "t.npy", np.array([[1, "a", None]], dtype=object), allow_pickle=True)
        return p / "t.npy", ["cannot read"]
    if case == "bool-npy":
        np.save(p / "t.npy", np.ones((3, 3), bool))
        return p / "t.npy", ["real numbers", "bool"]
    if case == "complex-npy":
        np.save(p / "t.npy", np.ones((3, 3), complex))
        return p / "t.npy", ["real numbers"]
    if case == "npz-without-targets":
        np.savez(p / "t.npz", points=np.zeros((3, 3)))
        return p / "t.npz", ["'targets'", "points"]
    if case == "garbage-npz":
        (p / "t.npz").write_bytes(b"PK\x03\x04 broken zip")
        return p / "t.npz", ["cannot read"]
    if case == "corrupt-npz-member":
        np.savez_compressed(p / "t.npz", targets=np.linspace(0, 1, 600).reshape(200, 3))
        raw = bytearray((p / "t.npz").read_bytes())
        raw[1000:1020] = bytes(20)
        (p / "t.npz").write_bytes(bytes(raw))
        return p / "t.npz", ["cannot read"]
    if case == "wrong-extension":
        (p / "t.txt").write_text("1, 2, 3\n")
        return p / "t.txt", ["unsupported extension '.txt'"]
    if case == "no-extension":
        (p / "targets").write_text("1, 2, 3\n")
        return p / "targets", ["unsupported extension"]
    if case == "empty-csv":
        (p / "t.csv").write_text("")
        return p / "t.csv", ["at least one target"]
    if case == "header-only-csv":
        (p / "t.csv").write_text("x,y,z\n")
        return p / "t.csv", ["at least one target"]
    if case == "garbage-csv":
        (p / "t.csv").write_text("hello world\nthis is not a table\n")
        return p / "t.csv", ["line 2", "expected 3 numbers"]
    if case == "two-columns-csv":
        (p / "t.csv").write_text("x,y\n1,2\n3,4\n")
        return p / "t.csv", ["line 2", "3 columns", "found 2"]
    if case == "bad-cell-csv":
        (p / "t.csv").write_text("1,2,3\n4,five,6\n")
        return p / "t.csv", ["line 2", "'4,five,6'"]
    if case == "binary-csv":
        (p / "t.csv").write_bytes(b"\xff\xfe\x00garbage")
        return p / "t.csv", ["cannot read"]
    if case == "directory":
        (p / "dir.npy").mkdir()
        return p / "dir.npy", ["cannot read"]
    raise AssertionError(case)


BAD_TARGET_CASES = ["missing", "wrong-shape", "wrong-rank", "zero-rows", "text-in-npy",
                    "empty-npy", "object-npy", "bool-npy", "complex-npy",
                    "npz-without-targets", "garbage-npz", "corrupt-npz-member",
                    "wrong-extension", "no-extension", "empty-csv", "header-only-csv",
                    "garbage-csv", "two-columns-csv", "bad-cell-csv", "binary-csv",
                    "directory"]


@pytest.mark.parametrize("case", BAD_TARGET_CASES)
def test_bad_targets_file_exits_2_with_one_line(tmp_path, run_cli, case):
    path, fragments = _bad_targets(tmp_path, case)
    rc, out, err = run_cli(solve_args(tmp_path, path))
    assert_one_line_error(rc, err, str(path), *fragments)
    assert out == ""
    assert not (tmp_path / "q.npy").exists()


def test_unknown_solver_did_you_mean(tmp_path, run_cli, targets):
    path = write_targets(tmp_path / "t.npy", targets, "npy")
    rc, out, err = run_cli(solve_args(tmp_path, path, "--solver", "analytc"))
    assert_one_line_error(rc, err, "unknown solver 'analytc'", "did you mean 'analytic'",
                          "available:")
    assert not (tmp_path / "q.npy").exists()


def test_out_into_missing_folder(tmp_path, run_cli, targets):
    path = write_targets(tmp_path / "t.npy", targets, "npy")
    out_path = tmp_path / "no" / "such" / "q.npy"
    rc, out, err = run_cli(["solve", "--config", CONFIG, "--targets", path,
                            "--out", out_path])
    assert_one_line_error(rc, err, "--out", "does not exist")
    assert not out_path.parent.exists()


def test_out_with_wrong_extension(tmp_path, run_cli, targets):
    path = write_targets(tmp_path / "t.npy", targets, "npy")
    rc, out, err = run_cli(["solve", "--config", CONFIG, "--targets", path,
                            "--out", tmp_path / "q.txt"])
    assert_one_line_error(rc, err, "--out", ".npy", ".npz", ".csv")
    assert not (tmp_path / "q.txt").exists()


def test_no_command_and_bad_flags_exit_2(run_cli):
    rc, out, err = run_cli([])
    assert rc == 2 and "usage" in out.lower()
    rc, out, err = run_cli(["solve", "--no-such-flag"])
    assert rc == 2 and "Traceback" not in err
    rc, out, err = run_cli(["frobnicate"])
    assert rc == 2 and "Traceback" not in err


def test_version(run_cli):
    rc, out, err = run_cli(["--version"])
    assert rc == 0 and out.startswith("gimbal-jax ")


def test_console_script_prints_one_line_and_exits_2(tmp_path):
    """The installed ``gimbal-jax`` entry point (a real process): no traceback, status 2."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("gimbal:\n  joints:\n    - {name: az, axis: [0, 0, 0]}\n")
    exe = shutil.which("gimbal-jax")
    cmd = [exe] if exe else [sys.executable, "-m", "gimbal_jax"]
    env = {**os.environ, "GIMBAL_JAX_NO_CACHE": "1", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([*cmd, "solve", "--config", str(bad)], capture_output=True,
                          text=True, cwd=REPO, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines == [f"gimbal-jax: error: {bad}: gimbal.joints[0].axis: expected a unit "
                     f"vector, found the zero vector [0.0, 0.0, 0.0]"]
    assert proc.stdout == ""


# ------------------------------------------------------------------ one error root, no JAX

def test_every_user_facing_error_has_one_root():
    """Each error class a user can meet derives from gimbal_jax.GimbalJaxError (what the
    command line catches) and keeps the standard base callers may catch."""
    from gimbal_jax import GimbalJaxError
    from gimbal_jax.base import UserError
    from gimbal_jax.config import ConfigError
    from gimbal_jax.deploy.export import ExportError
    from gimbal_jax.experiments.distributed import DistributedError
    from gimbal_jax.experiments.store import ForeignStore, StoreError
    from gimbal_jax.hil.host import DeviceFault
    from gimbal_jax.hil.link import LinkError
    from gimbal_jax.hil.protocol import ProtocolError
    from gimbal_jax.io.targets import InputFileError
    from gimbal_jax.runtime.artifact import ArtifactError
    from gimbal_jax.solvers import UnknownSolver, UnsupportedGeometry
    from gimbal_jax.tune.optimise import TuneError

    bases = {UserError: (), TuneError: (UserError,), ConfigError: (ValueError,),
             ArtifactError: (ValueError,), InputFileError: (ValueError,),
             UnsupportedGeometry: (ValueError,), StoreError: (ValueError,),
             ForeignStore: (StoreError,), DistributedError: (StoreError,),
             ProtocolError: (ValueError,), UnknownSolver: (KeyError,),
             ExportError: (RuntimeError,), LinkError: (), DeviceFault: ()}
    for cls, also in bases.items():
        assert issubclass(cls, GimbalJaxError), cls
        for b in also:
            assert issubclass(cls, b), (cls, b)
    assert str(UnknownSolver("unknown solver 'x'")) == "unknown solver 'x'"  # not quoted


@pytest.mark.slow
def test_hil_commands_in_a_numpy_only_venv_give_one_line(numpy_venv, tmp_path):
    """The command line's path for ``hil``, ``hil-report``, ``report`` of a log and
    ``virtual-device`` imports no JAX: in a venv with NumPy alone (plus pyyaml and
    pyserial, linked from here; no JAX) a missing solver file, a port that does not open,
    a bad log and a missing config each end in one line on stderr and exit status 2, and
    the virtual device serves."""
    from gimbal_jax.config import load_config

    solver = write_numpy_artifact(tmp_path / "solver.npz", load_config(CONFIG).gimbal)
    bad_log = tmp_path / "bad.log"
    bad_log.write_text('{"type": "sample", "t": 0.1}\n')
    env = numpy_venv_env(REPO, host_packages=("yaml", "serial"), links=tmp_path / "deps")
    probe = subprocess.run([str(numpy_venv), "-c", "import importlib.util as u; "
                            "print(u.find_spec('jax'), u.find_spec('yaml') is not None)"],
                           capture_output=True, text=True, env=env, timeout=120)
    assert probe.stdout.split() == ["None", "True"], probe.stdout + probe.stderr
    port = tmp_path / "ttyNONE"
    cases = [(["hil", "--port", port, "--solver", tmp_path / "missing.npz"],
              ["--solver", "missing.npz", "file not found"]),
             (["hil", "--port", port, "--solver", solver, "--duration", "1"],
              ["cannot open port", "ttyNONE"]),
             (["hil-report", bad_log], ["bad.log", "not a gimbal-jax hil log"]),
             (["report", bad_log], ["bad.log", "not a gimbal-jax hil log"]),
             (["virtual-device", "--config", tmp_path / "missing.yaml"],
              ["missing.yaml", "file not found"])]
    for args, fragments in cases:
        out = subprocess.run([str(numpy_venv), "-m", "gimbal_jax.cli.main", *map(str, args)],
                             capture_output=True, text=True, env=env, cwd=tmp_path,
                             timeout=120)
        assert_one_line_error(out.returncode, out.stderr, *fragments)
    served = subprocess.run([str(numpy_venv), "-m", "gimbal_jax.cli.main", "virtual-device",
                             "--max-seconds", "0.2"], capture_output=True, text=True, env=env,
                            cwd=tmp_path, timeout=120)
    assert served.returncode == 0 and "ticks" in served.stderr, served.stderr


# ------------------------------------------------------------------ CLI polish (issue 27, 9)

def _subparsers(parser):
    import argparse
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                yield name, sp
                yield from ((f"{name} {n}", s) for n, s in _subparsers(sp))


def test_every_help_shows_its_defaults():
    """Each option with a default (not None, not a false flag) shows it in --help."""
    import argparse

    from gimbal_jax.cli.main import build_parser

    seen = 0
    for name, sp in _subparsers(build_parser()):
        text = "".join(sp.format_help().split())   # wrapping aside
        for a in sp._actions:
            if not a.option_strings or a.default in (None, False, argparse.SUPPRESS):
                continue
            shown = sp._get_formatter()._expand_help(a)
            assert "default" in shown.lower(), (name, a.option_strings, shown)
            assert "".join(shown.split()) in text
            seen += 1
    assert seen > 20


def test_solver_help_lists_the_registry():
    from gimbal_jax.cli.common import SOLVER_NAMES
    from gimbal_jax.cli.main import build_parser
    from gimbal_jax.solvers import REGISTRY

    assert sorted(SOLVER_NAMES) == sorted(REGISTRY)
    helps = dict(_subparsers(build_parser()))
    for cmd in ("solve", "simulate"):
        text = " ".join(helps[cmd].format_help().split())
        assert all(s in text for s in SOLVER_NAMES), cmd


def test_scenario_and_trajectory_names_in_any_case():
    from gimbal_jax.cli.common import UserError, canonical_names
    from gimbal_jax.names import SCENARIOS, TRAJECTORIES

    assert canonical_names("s1, BASE,None", SCENARIOS, "--scenario") == ["S1", "base", "none"]
    assert canonical_names("Circular", TRAJECTORIES, "--trajectory") == ["circular"]
    with pytest.raises(UserError, match=r"--scenario 's4': unknown; expected one of none, S1"):
        canonical_names("s4", SCENARIOS, "--scenario")
    with pytest.raises(UserError, match=r"unknown \(did you mean 'circular'\?\)"):
        canonical_names("Circel", TRAJECTORIES, "--trajectory")


@pytest.mark.parametrize("ext", ["csv", "npz", "npy"])
def test_solve_out_writes_angles_and_status_per_target(tmp_path, run_cli, targets, ext):
    import csv

    bad = targets.copy()
    bad[1] = [0.0, 0.0, 5.0]                      # on the azimuth axis: singular
    path = write_targets(tmp_path / "t.npy", bad, "npy")
    out = tmp_path / f"q.{ext}"
    rc, text, err = run_cli(["solve", "--config", CONFIG, "--targets", path, "--out", out])
    assert rc == 0, err
    ref = tmp_path / "ref.npy"
    assert run_cli(["solve", "--config", CONFIG, "--targets", path, "--out", ref])[0] == 0
    q_ref = np.load(ref)
    if ext == "csv":
        with open(out, newline="") as fh:
            rows = list(csv.reader(fh))
        assert rows[0] == ["q_azimuth_rad", "q_elevation_rad", "error_rad", "status"]
        q = np.array([[float(x) for x in r[:2]] for r in rows[1:]])
        status = [r[3] for r in rows[1:]]
    elif ext == "npz":
        with np.load(out, allow_pickle=False) as z:
            q, status, codes = z["q"], list(z["status"]), z["status_code"]
            assert z["error_rad"].shape == (N_SMALL,)
        assert codes[1] == 3
    else:
        q = np.load(out)
        status = list(np.load(tmp_path / "q.status.npy", allow_pickle=False))
        assert "q.status.npy" in text
    np.testing.assert_array_equal(q, q_ref)
    assert len(status) == N_SMALL and status[1] == "singular"
    assert status.count("ok") == N_SMALL - 1
