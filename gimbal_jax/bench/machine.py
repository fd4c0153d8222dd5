"""Machine and version header shared by every benchmark report."""
from __future__ import annotations

import os
import platform
import time


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def device_info() -> dict:
    """The JAX backend the benchmark ran on: ``backend`` (cpu, gpu, tpu), ``device_kind``
    (e.g. "cpu", "NVIDIA H100 80GB HBM3"), ``device_count`` and, where the device reports
    it, ``device_memory_gb`` (the smallest ``bytes_limit``)."""
    import jax

    devs = jax.devices()
    info = {"backend": jax.default_backend(),
            "device_kind": ", ".join(sorted({d.device_kind for d in devs})),
            "device_count": len(devs)}
    from ..sim.chunking import device_bytes_limit

    limit = device_bytes_limit(devs)
    if limit:
        info["device_memory_gb"] = round(limit / 1e9, 1)
    return info


def machine_info() -> dict:
    import jax
    import numpy as np

    from .. import __version__

    info = {
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "cpu": cpu_model(),
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "python": platform.python_version(),
        "gimbal_jax": __version__,
        "jax": jax.__version__,
        "numpy": np.__version__,
        "devices": [str(d) for d in jax.devices()],
        "x64": bool(jax.config.jax_enable_x64),
        **device_info(),
    }
    from importlib import metadata

    for mod in ("scipy", "evosax"):
        try:
            info[mod] = metadata.version(mod)
        except metadata.PackageNotFoundError:  # optional anchors: report their absence
            info[mod] = "not installed"
    return info


def backend_line(info: dict) -> str:
    """"gpu: 1 × NVIDIA H100 80GB HBM3 (79.1 GB)"; reports written before the backend was
    recorded say "not recorded"."""
    if "backend" not in info:
        return "not recorded"
    mem = f" ({info['device_memory_gb']:g} GB)" if info.get("device_memory_gb") else ""
    return f"{info['backend']}: {info['device_count']} × {info['device_kind']}{mem}"


def header_markdown(info: dict) -> str:
    return "\n".join([
        f"- backend: {backend_line(info)}",
        f"- machine: {info['cpu']}, {info['cores']} cores; devices: {', '.join(info['devices'])}",
        f"- versions: gimbal_jax {info['gimbal_jax']}, jax {info['jax']}, numpy {info['numpy']}, "
        f"scipy {info.get('scipy')}, evosax {info.get('evosax')}, Python {info['python']}",
        f"- run: {info['date_utc']} UTC; float64: {info['x64']}",
    ])


def timed(fn, *args, repeats: int = 3):
    """(first-call seconds, best steady-state seconds, result) of a JAX function."""
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return first, best, out
