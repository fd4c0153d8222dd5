"""The one cache of compiled programs: a bounded LRU keyed by static configuration.

Every jitted entry point built on demand (batched solving, warm-started
tracking, the batch runner's ``jit(shard_map(vmap(simulate)))``) is stored
here under a hashable key naming what it was specialised on.  ``jax.jit``
already caches traces per function object; this cache keeps the *function
objects* alive for reuse and bounds how many are held, so a long sweep over
many static configurations does not grow memory without end (the least
recently used program is dropped first).
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Callable, Hashable, Iterable

import numpy as np

#: programs held at once (each holds its XLA executables); a sweep group needs one
MAX_PROGRAMS = 64

_PROGRAMS: "OrderedDict[Hashable, Callable]" = OrderedDict()


def cached(key: Hashable, build: Callable[[], Callable]) -> Callable:
    """The program stored under ``key``, built by ``build()`` on the first request."""
    fn = _PROGRAMS.get(key)
    if fn is not None:
        _PROGRAMS.move_to_end(key)
        return fn
    fn = _PROGRAMS[key] = build()
    while len(_PROGRAMS) > MAX_PROGRAMS:
        _PROGRAMS.popitem(last=False)
    return fn


def value_key(arrays: Iterable) -> tuple:
    """A hashable key for concrete array values compiled into a program as constants
    (a chain's leaves): (dtype, shape, bytes) per array, so equal values share a program."""
    out = []
    for a in arrays:
        a = np.asarray(a)
        out.append((a.dtype.str, a.shape, a.tobytes()))
    return tuple(out)


def clear() -> None:
    """Drop every stored program (tests; freeing memory between large jobs)."""
    _PROGRAMS.clear()


def size() -> int:
    return len(_PROGRAMS)
