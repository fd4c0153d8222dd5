"""Choosing the array namespace (NumPy or ``jax.numpy``) from the inputs.

This module must not import JAX: :func:`namespace` imports ``jax.numpy`` lazily,
and only when one of its arguments already is a JAX array or tracer (so JAX is
then loaded anyway).
"""
from __future__ import annotations

import sys
from typing import Any

import numpy as np

__all__ = ["concrete", "is_zero", "namespace", "resolve", "static_flag"]


def _is_jax(x: Any) -> bool:
    """True for a ``jax.Array`` or a tracer, decided without importing JAX."""
    if "jax" not in sys.modules:  # no JAX array can exist without jax loaded
        return False
    get = getattr(type(x), "__array_namespace__", None)
    if get is not None:
        try:
            ns = x.__array_namespace__()
        except Exception:  # an object whose protocol method refuses: look at its type
            ns = None
        if ns is not None:
            return getattr(ns, "__name__", "").startswith("jax")
    return type(x).__module__.split(".", 1)[0] in ("jax", "jaxlib")


def namespace(*arrays: Any):
    """The array namespace for ``arrays``: ``jax.numpy`` if any is a JAX array or
    tracer (``x.__array_namespace__()`` is ``jax.numpy``, or its type comes from
    the ``jax``/``jaxlib`` packages), else ``numpy``.

    Python scalars, NumPy arrays (1.x or 2.x) and ``None`` count as NumPy, so a
    mix of JAX arrays and Python floats resolves to ``jax.numpy``.  Tuples and
    lists (e.g. a NamedTuple state) are searched one level deep.
    """
    for a in arrays:
        if isinstance(a, (tuple, list)):
            if any(_is_jax(b) for b in a):
                import jax.numpy as jnp
                return jnp
        elif _is_jax(a):
            import jax.numpy as jnp
            return jnp
    return np


def resolve(xp: Any, *arrays: Any):
    """``xp`` if given, else :func:`namespace` of ``arrays`` (used by every component)."""
    return namespace(*arrays) if xp is None else xp


def concrete(x: Any):
    """``x`` as a NumPy array when its value is known (NumPy data, or a JAX array
    outside a trace or compiled in as a constant), else None (a tracer).  Lets code
    skip terms that are known at trace time to be off (gimbal_jax/model/static.py);
    JAX-free, the one copy for components/ and model/."""
    try:
        return np.asarray(x)
    except Exception:  # a tracer refuses conversion
        return None


def is_zero(x: Any) -> bool:
    """True when ``x`` is known (:func:`concrete`) and every entry is 0: a term it
    scales can be skipped at trace time — same values, fewer ops."""
    v = concrete(x)
    return v is not None and not np.any(v)


def static_flag(x: Any):
    """True/False when ``x`` (a 0/1 flag) is known (:func:`concrete`), else None."""
    v = concrete(x)
    return None if v is None else bool(np.all(v > 0.5))
