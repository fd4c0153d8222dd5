"""Lower-layer helpers every layer may use (below ``cli/``, so ``experiments/`` and
``bench/`` need not import the command line): the user-error type, strict-JSON
conversion, where the shipped files (configs/, sweeps/, reference targets) are, and a
digest of the package's own source.

Errors: :class:`GimbalJaxError` (defined in the package root) is the root of every
user-facing error; :class:`UserError` is its plain form, for a mistake that needs no type
of its own."""
from __future__ import annotations

import functools
import hashlib
import math
import os

from . import GimbalJaxError

__all__ = ["GimbalJaxError", "UserError", "json_safe", "checkout_root", "shipped_path",
           "default_config_path", "example_targets_path", "source_digest", "software_versions",
           "versions_text"]

_PACKAGE = os.path.dirname(os.path.abspath(__file__))


class UserError(GimbalJaxError):
    """An error caused by the user's input; printed on one line, exit status 2."""


def json_safe(obj):
    """NaN/inf → None (strict JSON), recursively; NumPy scalars → Python."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def checkout_root() -> str | None:
    """The source checkout this package runs from (it holds configs/ and sweeps/), or
    None for an installed wheel."""
    here = os.path.dirname(_PACKAGE)
    ok = all(os.path.isdir(os.path.join(here, d)) for d in ("configs", "sweeps", "gimbal_jax"))
    return here if ok else None


def shipped_path(*parts: str) -> str:
    """A file of the shipped ``configs/`` or ``sweeps/``: the checkout's when run from one,
    else the copy inside the installed package (gimbal_jax/data/, the same files: the
    wheel packs them through the symlinks gimbal_jax/data/configs, gimbal_jax/data/sweeps)."""
    root = checkout_root()
    if root is not None:
        return os.path.join(root, *parts)
    return os.path.join(_PACKAGE, "data", *parts)


def default_config_path() -> str:
    """configs/gimbal/two_axis.yaml, of the checkout or shipped in the package."""
    return shipped_path("configs", "gimbal", "two_axis.yaml")


def example_targets_path() -> str:
    """The reference targets shipped in the package (gimbal_jax/data/)."""
    return os.path.join(_PACKAGE, "data", "targets_2axis.npz")


@functools.lru_cache(maxsize=None)
def source_digest(package_dir: str = _PACKAGE) -> str:
    """SHA-256 (first 16 hex digits) of the package's Python source: every ``*.py`` under
    ``package_dir`` (gimbal_jax/; not data/ or __pycache__/), relative names and bytes,
    in sorted order.  A sweep folder records it, so a resume by code that changed without
    a new version number is noticed (experiments/run.py)."""
    h = hashlib.sha256()
    for root, dirs, files in os.walk(package_dir):
        dirs[:] = sorted(d for d in dirs if d not in ("__pycache__", "data"))
        for name in sorted(f for f in files if f.endswith(".py")):
            path = os.path.join(root, name)
            h.update(os.path.relpath(path, package_dir).replace(os.sep, "/").encode() + b"\0")
            with open(path, "rb") as fh:
                h.update(fh.read() + b"\0")
    return h.hexdigest()[:16]


#: the software whose version a stored result names (sweep manifests, tune checkpoints)
VERSION_KEYS = ("gimbal_jax", "jax")


def software_versions() -> dict:
    """{"gimbal_jax": …, "jax": …}: the versions that compute a result here (a resume of
    stored results needs the same, experiments/store.py and tune/optimise.py)."""
    import jax

    from . import __version__
    return {"gimbal_jax": __version__, "jax": jax.__version__}


def versions_text(v: dict) -> str:
    """'gimbal_jax X and jax Y' for error messages ('unknown' where a key is missing)."""
    return " and ".join(f"{k} {v.get(k, 'unknown')}" for k in VERSION_KEYS)
