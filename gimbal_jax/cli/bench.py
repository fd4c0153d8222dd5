"""``gimbal-jax bench WHAT``: benchmarks written to reports/benchmarks/.

Each benchmark is a module ``gimbal_jax.bench.<what>`` listed in ``BENCHES``
that defines ``HELP``, ``add_arguments(parser)`` and ``run(args, out_dir)``;
modules must not import JAX at import time (the parser is built eagerly).
"""
from __future__ import annotations

import importlib
import os

from .. import limits
from .common import UserError, add_jax_flags, check_chunk, check_duration, check_int, \
    check_out_dir, setup_jax

BENCHES = ("ik", "loop", "runtime", "sim")


def default_out() -> str:
    """The checkout's reports/benchmarks/, or ./reports/benchmarks for an installed package."""
    from .common import checkout_root
    root = checkout_root()
    return os.path.join(root if root is not None else os.path.abspath("."), "reports",
                        "benchmarks")


def _available():
    for name in BENCHES:
        try:
            yield name, importlib.import_module(f"gimbal_jax.bench.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"gimbal_jax.bench.{name}":
                raise


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="run a benchmark and write its report")
    bsub = p.add_subparsers(dest="bench", metavar="WHAT")
    for name, mod in _available():
        b = bsub.add_parser(name, help=mod.HELP)
        b.add_argument("--out", default=None, help="folder (default reports/benchmarks)")
        mod.add_arguments(b)
        add_jax_flags(b)
        b.set_defaults(func=_runner(mod))
    p.set_defaults(func=_missing)


def _missing(args):
    raise UserError(f"bench needs one of: {', '.join(n for n, _ in _available())}")


#: integer flags of the benchmarks (name → accepted range), checked before any work
_COUNTS = {"targets": (1, limits.MAX_TARGET_ROWS), "scipy_targets": (1, 10 ** 5),
           "repeats": (1, 1000), "cold": (1, 10 ** 6), "numpy_runs": (1, 1000),
           "full_check": (0, limits.MAX_CASES), "exact_check": (0, limits.MAX_CASES),
           "isp_batch": (0, limits.MAX_CASES)}


def check_bench_args(args) -> None:
    """Sizes and the output folder of any benchmark, before it measures anything."""
    check_out_dir("--out", args.out)
    for name, (lo, hi) in _COUNTS.items():
        if isinstance(getattr(args, name, None), int):
            check_int("--" + name.replace("_", "-"), getattr(args, name), lo, hi)
    for text in str(getattr(args, "sizes", "") or "").split(","):
        if text.strip().lstrip("-").isdigit():
            check_int("--sizes", int(text), 1, limits.MAX_CASES, "a batch size")
    for text in str(getattr(args, "convergence", "") or "").split(","):
        if text.strip():
            try:
                n = int(text)
            except ValueError:
                raise UserError(f"--convergence {text.strip()!r}: expected a comma list of "
                                f"sub-step counts from 1 to {limits.MAX_SUBSTEPS}") from None
            check_int("--convergence", n, 1, limits.MAX_SUBSTEPS, "a sub-step count")
    if getattr(args, "duration", None) is not None:
        check_duration("--duration", args.duration)
    if getattr(args, "chunk", None) is not None:
        check_chunk("--chunk", args.chunk)


def _runner(mod):
    def run(args):
        check_bench_args(args)
        setup_jax(args)
        return mod.run(args, args.out or default_out())
    return run
