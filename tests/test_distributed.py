"""Sweeps under jax.distributed (issue 15): 2 processes on localhost (CPU) give results
bit-identical to 1 process; a process killed mid-sweep, then the same command again,
gives the same results and keeps the chunks already written.

Every run uses one host device per process, so the two layouts differ only in the
process count (see the report of issue 15: one metric's last bits still depend on the
device count of a process)."""
from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import CONFIGS, REPO

SPEC = f"""\
base_config: {CONFIGS / "two_axis.yaml"}
solvers: [analytic]
scenarios: [S1]
trajectories: [circular]
seeds: 8
simulation: {{duration_s: 0.06}}
chunk_size: 2
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(**extra):
    env = dict(os.environ, GIMBAL_JAX_NO_CACHE="1", GIMBAL_JAX_HOST_DEVICES="1",
               XLA_FLAGS="", **extra)
    for k in [k for k in env if k.startswith(("SLURM_", "OMPI_"))]:
        del env[k]   # a test run inside a cluster job must not pick up its launch
    return env


def _sweep(spec, out, *extra, env=None, log=None):
    return subprocess.Popen([sys.executable, "-m", "gimbal_jax", "sweep", str(spec), "--out",
                             str(out), "--quiet", *map(str, extra)], cwd=REPO,
                            env=env or _env(), stdout=subprocess.DEVNULL,
                            stderr=log if log is not None else subprocess.PIPE, text=True)


def _two(spec, out, tmp_path, tag, kill1_after=None):
    """Processes 0 and 1 of one jax.distributed sweep; stderr into files."""
    port = _free_port()
    procs, logs = [], []
    for i in (0, 1):
        extra = {"_GIMBAL_JAX_TEST_KILL_AFTER_CHUNKS": str(kill1_after)} \
            if i == 1 and kill1_after else {}
        log = open(tmp_path / f"{tag}-p{i}.log", "w")
        logs.append(tmp_path / f"{tag}-p{i}.log")
        procs.append(_sweep(spec, out, "--coordinator", f"localhost:{port}",
                            "--num-processes", 2, "--process-id", i, env=_env(**extra),
                            log=log))
        log.close()
    return procs, logs


def _share(log) -> int:
    """Chunks a process computed, from its ``process I/N: K chunks … written`` line."""
    m = re.search(r"process \d+/2: (\d+) chunks? \(", log.read_text())
    assert m, log.read_text()
    return int(m.group(1))


def _same_store(a, b):
    assert (a / "results.json").read_bytes() == (b / "results.json").read_bytes()
    assert (a / "results.csv").read_bytes() == (b / "results.csv").read_bytes()
    with np.load(a / "traces.npz") as za, np.load(b / "traces.npz") as zb:
        for k in ("case_id", "trace_deg", "los_azel_deg"):
            np.testing.assert_array_equal(za[k], zb[k])


@pytest.mark.slow
def test_two_processes_equal_one_and_resume_after_a_kill(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    # the one-process reference and a full two-process sweep, side by side
    ref = _sweep(spec, tmp_path / "ref")
    procs, logs = _two(spec, tmp_path / "two", tmp_path, "two")
    assert ref.wait(timeout=600) == 0, ref.stderr.read()
    for p, log in zip(procs, logs):
        assert p.wait(timeout=600) == 0, log.read_text()
    assert [_share(log) for log in logs] == [2, 2]   # 4 chunks, 2 per process
    _same_store(tmp_path / "ref", tmp_path / "two")

    # process 1 dies (SIGKILL) after its first chunk; process 0 finishes its share and
    # waits for it; the job is then torn down, as a scheduler would
    cut = tmp_path / "cut"
    procs, logs = _two(spec, cut, tmp_path, "cut", kill1_after=1)
    assert procs[1].wait(timeout=600) == -9
    t0 = time.time()
    while "waiting for the others" not in logs[0].read_text():
        assert procs[0].poll() is None, logs[0].read_text()
        assert time.time() - t0 < 600
        time.sleep(0.1)
    procs[0].kill()
    procs[0].wait()
    chunks = cut / "chunks"
    kept = sorted(p.name for p in chunks.glob("g*-c*.npz"))
    assert len(kept) == 3 and not (cut / "results.json").exists()
    stamps = {n: (chunks / n).stat().st_mtime_ns for n in kept}

    # the same command again: only the missing chunk is computed
    procs, logs = _two(spec, cut, tmp_path, "again")
    for p, log in zip(procs, logs):
        assert p.wait(timeout=600) == 0, log.read_text()
    assert {n: (chunks / n).stat().st_mtime_ns for n in kept} == stamps
    assert sorted(_share(log) for log in logs) == [0, 1]
    _same_store(tmp_path / "ref", cut)
