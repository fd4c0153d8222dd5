"""Sweep folders that went wrong: a truncated chunk, another --chunk on resume, a stale
temp file, a truncated results.json (issue 14, "Sweep folders" and "Resume")."""
from __future__ import annotations

import glob
import json

import pytest

from conftest import tiny_sweep_spec

@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    from gimbal_jax.experiments.run import run_sweep
    d = tmp_path_factory.mktemp("sw")
    spec = d / "s.yaml"
    spec.write_text(tiny_sweep_spec(4))
    out = d / "out"
    rows = run_sweep(str(spec), str(out), progress=False)
    return spec, out, [r["los_error_deg"] for r in rows]


def test_truncated_chunk_is_recomputed(swept, capsys):
    from gimbal_jax.experiments.run import run_sweep
    spec, out, ref = swept
    chunk = sorted(glob.glob(str(out / "chunks" / "*.npz")))[0]
    data = open(chunk, "rb").read()
    open(chunk, "wb").write(data[: len(data) // 3])              # the disk filled up
    open(str(out / "chunks" / "g000-c00001.npz.tmp-999"), "wb").write(b"x")   # a kill mid-write
    rows = run_sweep(str(spec), str(out), progress=False)
    assert "recomputing it" in capsys.readouterr().out
    assert [r["los_error_deg"] for r in rows] == ref
    assert not glob.glob(str(out / "chunks" / "*.tmp-*"))


def test_resume_with_another_chunk_size_completes(swept):
    from gimbal_jax.experiments.run import run_sweep
    spec, out, ref = swept
    rows = run_sweep(str(spec), str(out), progress=False, chunk_size=3)
    assert [r["los_error_deg"] for r in rows] == ref
    rows = run_sweep(str(spec), str(out), progress=False)       # and back
    assert [r["los_error_deg"] for r in rows] == ref


def test_truncated_results_json_is_one_error(swept, tmp_path):
    from gimbal_jax.experiments.store import StoreError, load_results
    import shutil
    _, out, _ = swept
    d = tmp_path / "copy"
    shutil.copytree(out, d)
    text = (d / "results.json").read_text()
    (d / "results.json").write_text(text[: len(text) // 2])
    with pytest.raises(StoreError, match="results.json: unreadable"):
        load_results(str(d))
    (d / "results.json").write_text(json.dumps({}))
    with pytest.raises(StoreError, match="expected a list"):
        load_results(str(d))


def test_precision_is_in_the_fingerprint():
    from gimbal_jax.config.schema import parse
    from gimbal_jax.experiments.spec import SweepSpec, spec_fingerprint
    sp = parse(SweepSpec, {"base_config": "x.yaml", "solvers": ["analytic"]})
    f32 = spec_fingerprint(sp, "text")
    assert f32 == spec_fingerprint(sp, "text", "float32")
    assert f32 != spec_fingerprint(sp, "text", "float64")
