"""The ``solver:`` section: an exportable solver and every parameter it uses.

Names and defaults are those of ``gimbal_jax.solvers`` (paper Table 1: FABRIK
tolerance 1e-4 rad, 15 iterations; DE pop 50, F 0.8, CR 0.9, 25 generations;
best/1/bin with re-initialisation of out-of-bounds components, chosen by
``gimbal-jax bench ik``).  Angles in YAML are degrees where the key says so
(``spread_deg``, ``margin_deg``), radians otherwise (tolerances).  The choices
below repeat ``solvers.de.STRATEGIES`` / ``solvers.bounds.BOUND_RULES`` because
this package must not import JAX; a test keeps them equal.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

from ..limits import SOLVER_STATIC_MAX as _MAX
from .schema import ConfigError, spec

__all__ = ["DESection", "FabrikSection", "HybridSection", "SolverFile", "SolverParams",
           "WeightsSection", "load_solver_params", "EXPORTABLE_SOLVERS"]

EXPORTABLE_SOLVERS = ("hybrid", "fabrik", "de")
from ..names import BOUND_RULES as BOUND_RULE_CHOICES, DE_STRATEGIES as STRATEGY_CHOICES  # noqa: E402


@dataclass(frozen=True)
class FabrikSection:
    tol: float = spec(1e-4, gt=0.0, le=0.1, doc="rad, pointing-error tolerance")
    max_iterations: int = spec(15, ge=1, le=_MAX["max_iterations"],
                               doc="iterations (paper Table 1: 15)")
    joint_gain: tuple[float, ...] = spec((1.0,), min_items=1, gt=0.0, le=2.0,
                                         doc="fraction of each hinge update; 1 or n values")


@dataclass(frozen=True)
class DESection:
    strategy: str = spec("best1bin", choices=STRATEGY_CHOICES)
    bound_rule: str = spec("reinit", choices=BOUND_RULE_CHOICES)
    pop_size: int = spec(50, ge=4, le=_MAX["pop_size"])
    generations: int = spec(25, ge=0, le=_MAX["generations"], doc="maximum generations")
    F: float = spec(0.8, gt=0.0, le=2.0, doc="mutation factor")
    CR: float = spec(0.9, ge=0.0, le=1.0, doc="crossover rate")
    tol: float = spec(1e-4, gt=0.0, le=0.1, doc="rad, early exit when the best error ≤ tol")
    stall_generations: int = spec(0, ge=0, le=_MAX["generations"],
                                  doc="stop after this many generations without an "
                                      "improvement of the best error > stall_tol; 0 = off "
                                      "(components/stall.py)")
    stall_tol: float = spec(1e-6, ge=0.0, le=0.1, doc="rad, the stall rule's least improvement")


@dataclass(frozen=True)
class HybridSection:
    n_spread: int | None = spec(None, ge=0, doc="members seeded around FABRIK (default pop/2)")
    spread_deg: float = spec(0.5, ge=0.0, le=180.0, doc="deg, SD of those members")
    polish_steps: int = spec(3, ge=0, le=_MAX["polish_steps"],
                             doc="LM steps after DE; 0 = the paper's version")


@dataclass(frozen=True)
class WeightsSection:
    motion: float = spec(0.0, ge=0.0, doc="1/rad², inertia-weighted motion")
    smooth: float = spec(0.0, ge=0.0, doc="1/rad², peak joint step")
    limit: float = spec(0.0, ge=0.0, doc="1/rad², joint-limit margin")
    margin_deg: float = spec(5.0, ge=0.0, le=180.0, doc="deg, margin of the limit term")
    roll: float = spec(0.0, ge=0.0, doc="roll error (three-axis chains)")
    inertia: tuple[float, ...] = spec((1.0,), min_items=1, gt=0.0,
                                      doc="relative inertias; 1 or n values")


@dataclass(frozen=True)
class SolverParams:
    name: str = spec("hybrid", choices=EXPORTABLE_SOLVERS)
    seed: int = spec(0, ge=0, lt=2 ** 63, doc="seed of the runtime's NumPy generator")
    fabrik: FabrikSection = spec(FabrikSection())
    de: DESection = spec(DESection())
    hybrid: HybridSection = spec(HybridSection())
    weights: WeightsSection = spec(WeightsSection())

    def __validate__(self, path: str) -> None:
        ns = self.hybrid.n_spread
        if ns is not None and ns > self.de.pop_size - 2:
            where = f"{path}.hybrid.n_spread" if path else "hybrid.n_spread"
            raise ConfigError(where, f"expected at most de.pop_size - 2 = "
                                     f"{self.de.pop_size - 2}, found {ns}")

    def check_joints(self, n_joints: int, path: str = "solver") -> None:
        """Per-joint vectors must have 1 or ``n_joints`` entries (no silent broadcasting)."""
        for where, v in ((f"{path}.fabrik.joint_gain", self.fabrik.joint_gain),
                         (f"{path}.weights.inertia", self.weights.inertia)):
            if len(v) not in (1, n_joints):
                raise ConfigError(where, f"expected 1 or {n_joints} values (one per joint), "
                                         f"found {len(v)}")


@dataclass(frozen=True)
class SolverFile:
    """A solver parameter file: one ``solver:`` section."""

    solver: SolverParams = spec(SolverParams())


def load_solver_params(path: str | os.PathLike) -> SolverParams:
    """Read and validate a solver parameter YAML (``configs/solver/*.yaml``)."""
    from .loader import load_config

    return load_config(path, SolverFile).solver
