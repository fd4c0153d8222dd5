"""Sweep folders that went wrong: a truncated chunk, another --chunk on resume, a stale
temp file, a truncated results.json (issue 14, "Sweep folders" and "Resume")."""
from __future__ import annotations

import glob
import json
import os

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


def _copy_with_manifest(out, dest, **changes):
    """A copy of the sweep folder ``out`` whose manifest has ``changes``."""
    import shutil
    shutil.copytree(out, dest)
    path = dest / "manifest.json"
    m = json.loads(path.read_text())
    m.update(changes)
    path.write_text(json.dumps(m))
    return dest


@pytest.mark.parametrize("key", ["gimbal_jax", "jax"])
def test_resume_by_another_version_is_refused(swept, tmp_path, run_cli, key):
    """Chunks computed by another gimbal_jax or JAX version are not mixed with this one's:
    one line naming both versions, the folder left as it was."""
    from conftest import assert_one_line_error
    spec, out, _ = swept
    d = _copy_with_manifest(out, tmp_path / "old", **{key: "0.0.1"})
    before = sorted((p.name, p.stat().st_mtime_ns) for p in (d / "chunks").iterdir())
    rc, _, err = run_cli(["sweep", spec, "--out", d, "--quiet"])
    line = assert_one_line_error(rc, err, f"{key} 0.0.1", "a resume would mix the two",
                                 "use a new --out folder")
    assert "this is gimbal_jax " in line
    assert sorted((p.name, p.stat().st_mtime_ns) for p in (d / "chunks").iterdir()) == before


def test_resume_by_other_source_keeps_the_chunks_and_says_so(swept, tmp_path, capsys):
    """Same version numbers, other source digest (a developer's edit): the finished chunks
    are reused, with a one-line note naming both digests."""
    from gimbal_jax.base import source_digest
    from gimbal_jax.experiments.run import run_sweep
    spec, out, ref = swept
    d = _copy_with_manifest(out, tmp_path / "edited", source="0123456789abcdef")
    before = sorted((p.name, p.stat().st_mtime_ns) for p in (d / "chunks").iterdir())
    capsys.readouterr()
    rows = run_sweep(str(spec), str(d), progress=False)
    note = [ln for ln in capsys.readouterr().out.splitlines() if "note:" in ln]
    assert len(note) == 1 and "0123456789abcdef" in note[0] and source_digest() in note[0]
    assert [r["los_error_deg"] for r in rows] == ref
    assert sorted((p.name, p.stat().st_mtime_ns) for p in (d / "chunks").iterdir()) == before
    # the manifest of a fresh sweep records this source
    assert json.loads((out / "manifest.json").read_text())["source"] == source_digest()


def test_reproduce_recomputes_its_folder_left_by_another_version(swept, tmp_path, capsys):
    from gimbal_jax.cli.reproduce import _run_fresh_if_changed
    spec, out, ref = swept
    d = _copy_with_manifest(out, tmp_path / "old", gimbal_jax="0.0.1")
    rows = _run_fresh_if_changed(str(spec), str(d))
    assert "gimbal_jax 0.0.1" in capsys.readouterr().out
    assert [r["los_error_deg"] for r in rows] == ref
    assert json.loads((d / "manifest.json").read_text())["gimbal_jax"] != "0.0.1"


def test_source_digest_follows_the_code_not_the_caches(tmp_path):
    import shutil
    from gimbal_jax import base
    pkg = tmp_path / "gimbal_jax"
    shutil.copytree(os.path.dirname(base.__file__), pkg,
                    ignore=shutil.ignore_patterns("data", "__pycache__"))
    assert base.source_digest(str(pkg)) == base.source_digest()
    (pkg / "__pycache__").mkdir(exist_ok=True)
    (pkg / "__pycache__" / "x.pyc").write_bytes(b"cache")
    (pkg / "notes.txt").write_text("not source")
    base.source_digest.cache_clear()
    assert base.source_digest(str(pkg)) == base.source_digest()
    with open(pkg / "sim" / "loop.py", "a") as fh:
        fh.write("\n")
    base.source_digest.cache_clear()
    assert base.source_digest(str(pkg)) != base.source_digest()
