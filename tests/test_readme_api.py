"""The README's Python API example runs as written (a fresh interpreter, float32 and XLA's
default codegen as a user gets them, from a folder outside the checkout)."""
from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from conftest import REPO, default_codegen_env


def api_blocks() -> list[str]:
    """The ```python blocks of the README's "Python API" section, in order."""
    text = (REPO / "README.md").read_text()
    m = re.search(r"^## Python API\n(.*?)(?=^## )", text, re.S | re.M)
    assert m, "README.md has no '## Python API' section"
    return re.findall(r"^```python\n(.*?)^```", m.group(1), re.S | re.M)


def test_readme_has_the_api_example():
    code = "\n".join(api_blocks())
    for name in ("load_config", "make_cases", "run_batch", "solve_batch", "jax.grad",
                 "simulate"):
        assert name in code, name


@pytest.mark.slow
def test_readme_api_example_runs(tmp_path):
    code = "\n".join(api_blocks())
    env = default_codegen_env({k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"})
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = {ln.split(":", 1)[0]: ln for ln in out.stdout.splitlines()}
    assert {"IK", "LOS error (deg)", "d error / dq", "d error / d kp_pos"} <= set(lines), \
        out.stdout
    assert "nan" not in out.stdout.lower(), out.stdout
