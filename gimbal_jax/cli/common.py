"""Shared CLI plumbing: user errors, JAX set-up, output helpers."""
from __future__ import annotations

import json
import os
import sys


class UserError(Exception):
    """An error caused by the user's input; printed on one line, exit status 2."""


def user_error_types() -> tuple[type, ...]:
    """Exception types that are the user's mistake (never shown as a traceback)."""
    from ..config import ConfigError
    from ..io.targets import InputFileError
    from ..solvers import UnknownSolver, UnsupportedGeometry
    from ..runtime.artifact import ArtifactError
    from ..experiments.store import StoreError
    return (UserError, ConfigError, InputFileError, UnknownSolver, UnsupportedGeometry,
            ArtifactError, StoreError)


def host_device_count() -> int:
    """CPU devices to expose: ``GIMBAL_JAX_HOST_DEVICES``, else one per usable core (≤ 8).

    XLA's CPU backend runs one program on about one core; separate host devices
    run the shards of a batch (``sim.batch.run_batch``) on separate threads —
    measured 1.6× the closed-loop throughput on the 2-core machine.
    """
    env = os.environ.get("GIMBAL_JAX_HOST_DEVICES")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise UserError(f"GIMBAL_JAX_HOST_DEVICES={env!r}: expected a positive integer") \
                from None
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(cores, 8))


def setup_jax(args) -> None:
    """Host devices, float precision and the persistent compilation cache (DESIGN.md:
    Compilation).  The device count only takes effect before JAX's first computation
    and only where XLA_FLAGS does not set it already; GPUs are unaffected."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " --xla_force_host_platform_device_count="
                                   f"{host_device_count()}").strip()
    import jax

    if getattr(args, "x64", False):
        jax.config.update("jax_enable_x64", True)
    if not getattr(args, "no_cache", False) and not os.environ.get("GIMBAL_JAX_NO_CACHE"):
        cache = os.environ.get("GIMBAL_JAX_CACHE_DIR") or os.path.join(
            os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"),
            "gimbal_jax", "jax")
        try:
            os.makedirs(cache, exist_ok=True)
            jax.config.update("jax_compilation_cache_dir", cache)
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        except OSError:
            pass  # an unwritable cache only costs compile time


def add_jax_flags(p) -> None:
    p.add_argument("--x64", action="store_true", help="compute in float64 (default float32)")
    p.add_argument("--no-cache", action="store_true",
                   help="do not use the persistent JAX compilation cache")


def json_safe(obj):
    """NaN/inf → None (strict JSON), recursively; NumPy scalars → Python."""
    import math

    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def print_json(obj) -> None:
    json.dump(json_safe(obj), sys.stdout, indent=2, sort_keys=False, allow_nan=False)
    sys.stdout.write("\n")


def default_config_path() -> str:
    """configs/gimbal/two_axis.yaml of the checkout, if run from it."""
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return os.path.join(here, "configs", "gimbal", "two_axis.yaml")


def example_targets_path() -> str:
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        "data", "targets_2axis.npz")
