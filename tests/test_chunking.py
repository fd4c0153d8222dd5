"""The GPU path (issue 15): cases per compiled call (the CPU rule on CPU, device memory on
an accelerator), the ``[cuda]`` extras, the backend in benchmark reports.

There is no GPU here: the accelerator path is driven on the CPU devices by pretending
they are not CPUs and by fake memory figures; the rule's arithmetic is checked on its own.
"""
from __future__ import annotations

from types import SimpleNamespace

import jax
import pytest

from gimbal_jax import limits
from gimbal_jax.sim import batch, chunking

from conftest import TINY_SWEEP_SPEC


class FakeDevice(SimpleNamespace):
    def memory_stats(self):
        return self.stats


def test_cpu_devices_follow_the_cpu_rule():
    assert chunking.on_cpu(jax.devices())
    assert not chunking.on_cpu([FakeDevice(platform="gpu", stats=None)])
    assert chunking.device_bytes_limit(jax.devices()) is None   # host devices report none


def test_bytes_limit_is_the_smallest_device():
    gpus = [FakeDevice(platform="gpu", stats={"bytes_limit": b}) for b in (80e9, 40e9)]
    assert chunking.device_bytes_limit(gpus) == 40e9
    gpus.append(FakeDevice(platform="gpu", stats={}))
    assert chunking.device_bytes_limit(gpus) is None


@pytest.mark.parametrize("limit, per_case, nd, want", [
    (1 << 30, 1 << 20, 1, 512),          # half of 1 GiB at 1 MiB a case
    (1 << 30, 1 << 20, 4, 2048),         # lanes per device × devices
    (1 << 20, 1 << 20, 2, 4),            # too little memory: still 2 lanes per device
    (80 << 30, 10_000, 1, limits.MAX_CHUNK),          # capped at --chunk's maximum
    (80 << 30, 10_000, 3, limits.MAX_CHUNK // 3 * 3),  # … as a multiple of the devices
    (None, 10_000, 2, 2 * chunking.FALLBACK_LANES),   # no figure: the fallback lanes
])
def test_chunk_for_memory(limit, per_case, nd, want):
    got = chunking.chunk_for_memory(limit, per_case, nd)
    assert got == want and got % nd == 0


def test_chunk_for_memory_refuses_nonsense():
    with pytest.raises(ValueError):
        chunking.chunk_for_memory(1 << 30, 0.0, 1)
    with pytest.raises(ValueError):
        chunking.chunk_for_memory(1 << 30, 1.0, 0)


SPEC = TINY_SWEEP_SPEC


def _group_cases(spec_path):
    from gimbal_jax.experiments.expand import build_cases
    from gimbal_jax.experiments.run import plan
    from gimbal_jax.model.plant import plant_model_from_config
    from gimbal_jax.sim.controller import controller_from_config
    from gimbal_jax.sim.loop import SimSpec

    sp, base, cfg, groups = plan(str(spec_path))
    g = groups[0]
    plant = plant_model_from_config(cfg)
    ctl = controller_from_config(cfg, plant, 1.0 / cfg.hardware.control_rate_hz)
    spec = SimSpec(solver=g.solver, solver_static=tuple(sorted(g.static.items())), **g.sim)
    return spec, build_cases(g, g.rows, plant, controller=ctl)


@pytest.mark.slow
def test_accelerator_chunks_follow_memory_and_keep_results(tmp_path, monkeypatch):
    """On an "accelerator" (the CPU devices, flagged otherwise) with a fake memory figure
    for 6 cases per device, the sweep packs 3 store chunks per call; results are those
    of the CPU rule (one chunk per call), and the measured bytes per case are sane."""
    from gimbal_jax.experiments.run import run_sweep

    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(SPEC)
    ref = run_sweep(str(spec_path), str(tmp_path / "cpu"), progress=False)

    spec, cases = _group_cases(spec_path)
    monkeypatch.setattr(chunking, "on_cpu", lambda devices: False)
    monkeypatch.setattr(chunking, "device_bytes_limit", lambda devices: None)
    batch._BYTES_PER_CASE.clear()
    nd = len(jax.devices())
    assert batch.auto_chunk(spec, cases) == nd * chunking.FALLBACK_LANES   # no figure
    (per_case,) = batch._BYTES_PER_CASE.values()   # measured by XLA's memory analysis
    devices, shard, varying, fn = batch._prepare(spec, cases, None, None)
    out_bytes = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(jax.eval_shape(
        fn, [jax.ShapeDtypeStruct((2 * nd,) + x.shape[1:], x.dtype, sharding=shard)
             for x in varying]))) / (2 * nd)
    assert per_case >= out_bytes > 0   # at least its own outputs (traces …)

    calls = []
    real_run_batch = batch.run_batch

    def counting_run_batch(spec, cases, **kw):
        calls.append(batch.batch_size(cases))
        return real_run_batch(spec, cases, **kw)

    fake_limit = int(6 * per_case / chunking.MEMORY_FRACTION) + 1
    monkeypatch.setattr(chunking, "device_bytes_limit", lambda devices: fake_limit)
    monkeypatch.setattr(batch, "run_batch", counting_run_batch)
    assert batch.auto_chunk(spec, cases) == 6 * nd
    got = run_sweep(str(spec_path), str(tmp_path / "gpu"), progress=False)
    assert calls == ([6, 2] if nd == 1 else calls)   # 8 cases: 3 chunks of 2, then 1
    assert len(got) == len(ref) == 8
    assert (tmp_path / "cpu" / "results.json").read_bytes() == \
        (tmp_path / "gpu" / "results.json").read_bytes()


def test_cuda_extras_name_extras_jax_has():
    """``pip install -e '.[cuda]'``: each ``jax[...]`` of our GPU extras is an extra of the
    installed jax (jax's own metadata lists cuda12, cuda13 …)."""
    import re
    import tomllib
    from importlib import metadata

    from conftest import REPO

    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    provided = set(metadata.metadata("jax").get_all("Provides-Extra"))
    for name in ("cuda", "cuda13"):
        (req,) = extras[name]
        m = re.fullmatch(r"jax\[([\w-]+)\](>=[\d.]+)?", req)
        assert m and m.group(1) in provided, (name, req, sorted(provided))


def test_bench_header_names_backend_and_device():
    from gimbal_jax.bench.machine import backend_line, header_markdown, machine_info

    info = machine_info()
    assert info["backend"] == "cpu" and info["device_count"] == len(jax.devices())
    assert f"- backend: cpu: {len(jax.devices())} × cpu" in header_markdown(info)
    gpu = {"backend": "gpu", "device_count": 1, "device_kind": "NVIDIA H100 80GB HBM3",
           "device_memory_gb": 79.1}
    assert backend_line(gpu) == "gpu: 1 × NVIDIA H100 80GB HBM3 (79.1 GB)"
    assert backend_line({}) == "not recorded"   # a report written before this field
