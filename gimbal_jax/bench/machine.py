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
    }
    from importlib import metadata

    for mod in ("scipy", "evosax"):
        try:
            info[mod] = metadata.version(mod)
        except metadata.PackageNotFoundError:  # optional anchors: report their absence
            info[mod] = "not installed"
    return info


def header_markdown(info: dict) -> str:
    return "\n".join([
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
