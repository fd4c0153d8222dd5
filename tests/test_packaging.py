"""The package runs its own defaults outside the checkout (issue 14, packaging)."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile

import pytest

from conftest import REPO
from gimbal_jax import base as common


def test_shipped_files_resolve_in_the_checkout_and_in_the_package(monkeypatch):
    assert common.default_config_path() == str(REPO / "configs" / "gimbal" / "two_axis.yaml")
    monkeypatch.setattr(common, "checkout_root", lambda: None)   # as an installed wheel
    path = common.default_config_path()
    assert path.endswith(os.path.join("gimbal_jax", "data", "configs", "gimbal", "two_axis.yaml"))
    assert os.path.isfile(path)
    assert os.path.isfile(common.shipped_path("sweeps", "paper.yaml"))


@pytest.mark.slow
def test_wheel_runs_its_defaults_outside_the_repo(tmp_path):
    """pip wheel → the configs and sweeps are in it; installed in a fresh venv and run from
    another folder, `gimbal-jax simulate` and `sweep --dry-run` find their defaults."""
    whl = tmp_path / "whl"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO), "-w", str(whl), "--no-deps",
                    "-q"], check=True, timeout=300)
    wheel = next(whl.glob("gimbal_jax-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "gimbal_jax/data/configs/gimbal/two_axis.yaml" in names
    assert "gimbal_jax/data/sweeps/paper.yaml" in names
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)],
                   check=True, timeout=120)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall",
                    str(wheel)], check=True, timeout=300)
    run = tmp_path / "elsewhere"
    run.mkdir()
    env = dict(os.environ, GIMBAL_JAX_NO_CACHE="1")
    out = subprocess.run([str(py), "-c", "import gimbal_jax, sys; print(gimbal_jax.__file__)"],
                         cwd=run, env=env, capture_output=True, text=True, timeout=120)
    assert str(venv) in out.stdout, out.stdout + out.stderr
    sim = subprocess.run([str(py), "-m", "gimbal_jax.cli.main", "simulate", "--solver",
                          "analytic", "--seeds", "1", "--duration", "0.1", "--json"],
                         cwd=run, env=env, capture_output=True, text=True, timeout=300)
    assert sim.returncode == 0, sim.stderr[-2000:]
    assert "los_error_deg.mean" in sim.stdout
    dry = subprocess.run([str(py), "-m", "gimbal_jax.cli.main", "sweep",
                          str(venv / "lib" / f"python{sys.version_info.major}."
                              f"{sys.version_info.minor}" / "site-packages" / "gimbal_jax" /
                              "data" / "sweeps" / "smoke.yaml"), "--out", str(run / "s"),
                          "--dry-run"], cwd=run, env=env, capture_output=True, text=True,
                         timeout=300)
    assert dry.returncode == 0, dry.stderr[-2000:]
