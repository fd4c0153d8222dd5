"""IK solvers on one protocol, and their registry by name."""
from __future__ import annotations

import difflib
from typing import Callable

from .. import GimbalJaxError
from .analytic import UnsupportedGeometry, analytic_ik, check_supported, make_analytic
from .base import Problem, Solver, SolveResult
from .batch import batched_solve, solve_batch, specialised_solve
from .ccd import make_ccd
from .de import make_de
from .dls import make_dls
from .fabrik import make_fabrik
from .ga import make_ga
from .hybrid import make_hybrid
from .pso import make_pso
from .tracking import track, tracker

#: name -> factory(**static_config) -> Solver
REGISTRY: dict[str, Callable[..., Solver]] = {
    "analytic": make_analytic,
    "fabrik": make_fabrik,
    "de": make_de,
    "hybrid": make_hybrid,
    "pso": make_pso,
    "ga": make_ga,
    "dls": make_dls,
    "ccd": make_ccd,
}


class UnknownSolver(GimbalJaxError, KeyError):
    def __str__(self) -> str:  # KeyError quotes its message; we want plain text
        return self.args[0]


def get_solver(name: str, **static) -> Solver:
    """The solver registered as ``name``, built with its static configuration."""
    try:
        factory = REGISTRY[name]
    except KeyError:
        hint = difflib.get_close_matches(name, list(REGISTRY), n=1)
        extra = f" (did you mean {hint[0]!r}?)" if hint else ""
        raise UnknownSolver(f"unknown solver {name!r}{extra}; available: "
                            f"{', '.join(sorted(REGISTRY))}") from None
    return factory(**static)


__all__ = ["Problem", "REGISTRY", "Solver", "SolveResult", "UnknownSolver",
           "UnsupportedGeometry", "analytic_ik", "batched_solve", "check_supported",
           "get_solver", "make_analytic", "solve_batch", "specialised_solve", "track",
           "tracker"]
