"""NumPy twin of :mod:`gimbal_jax.solvers.de` (differential evolution, vectorised).

Storn & Price 1997; paper §2.2.2, Algorithm 1 l.13–22.  Strategies:
``rand1bin``  v = x_r1 + F (x_r2 − x_r3); ``best1bin``  v = x_best + F (x_r1 − x_r2);
``current_to_best1bin``  v = x_i + F (x_best − x_i) + F (x_r1 − x_r2);
binomial crossover (u_j = v_j if rand ≤ CR or j = j_rand); out-of-bounds
components by a named rule (``reinit``, ``reflect``, ``midpoint``, ``clip``);
greedy selection f(u) ≤ f(x).  The population is joint-major, x (n, P).

One generation consumes one (4 + 2n, P) block of uniforms laid out exactly
as the JAX solver's (rows 0–2 the donor indices, 3 j_rand, 4…4+n crossover,
the rest the bound rule), so a generation can be compared with the JAX one
on the same numbers; the runtime draws them from its NumPy ``Generator``.
"""
from __future__ import annotations

import numpy as np

from .kinematics import FastChain

__all__ = ["BOUND_RULES", "Objective", "STRATEGIES", "apply_bounds", "de_generation",
           "distinct_indices", "run_de"]

from ..names import BOUND_RULES, DE_STRATEGIES as STRATEGIES  # noqa: E402


def distinct_indices(u: np.ndarray, pop: int, need_r3: bool = True):
    """r1, r2, r3 (P,) distinct and ≠ i, from three uniform rows u (3, P).

    Offsets o1 ∈ 1..P−1, o2 ∈ 1..P−2 skipping o1, o3 ∈ 1..P−3 skipping both, r = (i + o) mod P
    (the JAX solver's formula, all rows in one call).
    """
    k = 3 if need_r3 else 2
    o = 1 + np.floor(u[:k] * _SPAN[pop][:k]).astype(np.int64)
    o[1] += o[1] >= o[0]
    if need_r3:
        a, b = np.minimum(o[0], o[1]), np.maximum(o[0], o[1])
        o[2] += o[2] >= a
        o[2] += o[2] >= b
    r = (_ARANGE[pop] + o) % pop
    return r[0], r[1], (r[2] if need_r3 else None)


class _Cache(dict):
    def __init__(self, make):
        super().__init__()
        self._make = make

    def __missing__(self, pop):
        v = self[pop] = self._make(pop)
        return v


_SPAN = _Cache(lambda pop: np.array([[pop - 1.0], [pop - 2.0], [pop - 3.0]]))
_ARANGE = _Cache(lambda pop: np.arange(pop))


def apply_bounds(rule: str, x, parent, lo, hi, u):
    """Bring trial vectors x (n, P) inside [lo, hi] (n, 1); u: uniforms like x."""
    if rule == "clip":
        return np.clip(x, lo, hi)
    if rule == "reinit":
        out = (x < lo) | (x > hi)
        return np.where(out, lo + u * (hi - lo), x) if out.any() else x
    if rule == "reflect":
        width = hi - lo
        y = np.mod(x - lo, 2.0 * width)
        y = np.where(y > width, 2.0 * width - y, y)
        return np.clip(lo + y, lo, hi)
    if rule == "midpoint":
        x = np.where(x < lo, 0.5 * (parent + lo), x)
        x = np.where(x > hi, 0.5 * (parent + hi), x)
        return np.clip(x, lo, hi)
    raise ValueError(f"unknown bound rule {rule!r}; expected one of {BOUND_RULES}")


class Objective:
    """f(q) of ``gimbal_jax.solvers.objective`` for a population, (f, e) each (P,).

    f = e + w_motion Σ I_i Δq_i² + w_smooth max Δq_i² + w_limit Σ relu(m0 − margin_i)²
    (+ w_roll |roll| for n ≥ 3), Δq = q − q_prev; e the pointing error (rad).
    With all weights 0 (the paper's objective) f is e and only e is computed.
    """

    def __init__(self, fc: FastChain, weights: dict):
        self.fc = fc
        n = fc.n
        self.motion = float(weights.get("motion", 0.0))
        self.smooth = float(weights.get("smooth", 0.0))
        self.limit = float(weights.get("limit", 0.0))
        self.margin = float(weights.get("margin", np.radians(5.0)))
        self.roll = float(weights.get("roll", 0.0)) if n >= 3 else 0.0
        self.inertia = np.broadcast_to(np.asarray(weights.get("inertia", 1.0), np.float64),
                                       (n,)).reshape(n, 1).copy()
        self.pure = self.motion == 0.0 and self.smooth == 0.0 and self.limit == 0.0 \
            and self.roll == 0.0

    def set_target(self, target, q_prev) -> None:
        t = np.asarray(target, np.float64)
        self._t = t
        self._t9 = np.concatenate([t[[2, 0, 1]], t[[1, 2, 0]], t]).reshape(9, 1)
        self._M = self.fc.error_matrix(self._t9)
        self._q_prev = np.asarray(q_prev, np.float64).reshape(-1, 1)

    def __call__(self, x: np.ndarray):
        e = self.fc.population_error_w(x, self._M)
        if self.pure:
            return e, e
        dq = x - self._q_prev
        dq2 = dq * dq
        f = e + self.motion * (self.inertia * dq2).sum(axis=0) + self.smooth * dq2.max(axis=0)
        if self.limit:
            margin = np.minimum(x - self.fc.lo_col, self.fc.hi_col - x)
            f = f + self.limit * (np.maximum(self.margin - margin, 0.0) ** 2).sum(axis=0)
        if self.roll:
            f = f + self.roll * np.abs(self.roll_error(x))
        return f, e

    def roll_error(self, x: np.ndarray) -> np.ndarray:
        """Signed roll (P,) rad of the image about the LOS w.r.t. the base +z horizon."""
        _, los, up = self.fc.population_ray(x, with_up=True)
        ref = -los[2] * los                     # world up (0,0,1) projected ⊥ LOS
        ref[2] += 1.0
        cr = np.stack([ref[1] * up[2] - ref[2] * up[1], ref[2] * up[0] - ref[0] * up[2],
                       ref[0] * up[1] - ref[1] * up[0]])
        return np.arctan2((cr * los).sum(axis=0), (ref * up).sum(axis=0))


def de_generation(objective: Objective, x, f, e, F: float, CR: float, strategy: str,
                  bound_rule: str, u: np.ndarray):
    """One generation: (x (n, P), f (P,), e (P,)) → the same, with uniforms u (4 + 2n, P)."""
    n, pop = x.shape
    r1, r2, r3 = distinct_indices(u, pop, need_r3=strategy == "rand1bin")
    if strategy == "best1bin":
        b = int(np.argmin(f))
        v = x[:, b:b + 1] + F * (x[:, r1] - x[:, r2])
    elif strategy == "rand1bin":
        v = x[:, r1] + F * (x[:, r2] - x[:, r3])
    elif strategy == "current_to_best1bin":
        b = int(np.argmin(f))
        v = x + F * (x[:, b:b + 1] - x) + F * (x[:, r1] - x[:, r2])
    else:
        raise ValueError(f"unknown DE strategy {strategy!r}; expected one of {STRATEGIES}")
    j_rand = np.floor(u[3] * n).astype(np.int64)
    cross = u[4:4 + n] <= CR
    cross[j_rand, _ARANGE[pop]] = True
    trial = np.where(cross, v, x)
    trial = apply_bounds(bound_rule, trial, x, objective.fc.lo_col, objective.fc.hi_col,
                         u[4 + n:])
    f_t, e_t = objective(trial)
    better = f_t <= f
    f_new = np.where(better, f_t, f)
    return (np.where(better, trial, x), f_new,
            f_new if objective.pure else np.where(better, e_t, e))


def _block_draws(u: np.ndarray, pop: int, n: int, CR: float, need_r3: bool):
    """Donor indices (G, k, P), crossover masks (G, n, P) for G generations' uniforms
    u (G, 4 + 2n, P): :func:`distinct_indices` and the crossover of
    :func:`de_generation`, on a whole block in a few NumPy calls."""
    G = u.shape[0]
    k = 3 if need_r3 else 2
    o = 1 + (u[:, :k] * _SPAN[pop][:k]).astype(np.int64)   # u·span ≥ 0: trunc = floor
    o[:, 1] += o[:, 1] >= o[:, 0]
    if need_r3:
        a, b = np.minimum(o[:, 0], o[:, 1]), np.maximum(o[:, 0], o[:, 1])
        o[:, 2] += o[:, 2] >= a
        o[:, 2] += o[:, 2] >= b
    r = (_ARANGE[pop] + o) % pop
    j_rand = (u[:, 3] * n).astype(np.int64)
    cross = u[:, 4:4 + n] <= CR
    cross[np.arange(G)[:, None], j_rand, _ARANGE[pop]] = True
    return r, cross


def run_de(objective: Objective, x, F: float, CR: float, tol: float, generations: int,
           strategy: str, bound_rule: str, rng: np.random.Generator):
    """Generations until the best member's pointing error ≤ tol (or the budget).

    Returns (x, f, e, generations run); the initial population x (n, P) is evaluated here.

    Same numbers as calling :func:`de_generation` once per generation with
    ``rng.random((4 + 2n, P))``: the uniforms of the whole budget are drawn in one
    call (the same stream, generation after generation) and the generator is moved
    back by the draws of the generations an early exit leaves unused, so the next
    solve sees the same stream as before.
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown DE strategy {strategy!r}; expected one of {STRATEGIES}")
    if bound_rule not in BOUND_RULES:
        raise ValueError(f"unknown bound rule {bound_rule!r}; expected one of {BOUND_RULES}")
    n, pop = x.shape
    f, e = objective(x)
    b = int(f.argmin())
    if generations <= 0 or not e[b] > tol:
        return x, f, e, 0
    rows = 4 + 2 * n
    if not hasattr(rng.bit_generator, "advance"):   # cannot hand draws back: one a generation
        gen = 0
        while gen < generations and e[int(np.argmin(f))] > tol:
            x, f, e = de_generation(objective, x, f, e, F, CR, strategy, bound_rule,
                                    rng.random((rows, pop)))
            gen += 1
        return x, f, e, gen
    u = rng.random((generations, rows, pop))
    r, cross = _block_draws(u, pop, n, CR, strategy == "rand1bin")
    lo, hi = objective.fc.lo_col, objective.fc.hi_col
    reinit = bound_rule == "reinit"
    if reinit:
        fresh = lo + u[:, 4 + n:] * (hi - lo)               # (G, n, P)
        lo_p = np.ascontiguousarray(np.broadcast_to(lo, (n, pop)))
        hi_p = np.ascontiguousarray(np.broadcast_to(hi, (n, pop)))
    pure = objective.pure
    if pure:        # f = e: the pointing error alone, without the call through __call__
        error, M = objective.fc.population_error_w, objective._M
    where = np.where
    gen = 0
    while True:
        xr = x.take(r[gen], axis=1)                         # (n, k, P) donors
        if strategy == "best1bin":
            v = x[:, b:b + 1] + F * (xr[:, 0] - xr[:, 1])
        elif strategy == "rand1bin":
            v = xr[:, 0] + F * (xr[:, 1] - xr[:, 2])
        else:
            v = x + F * (x[:, b:b + 1] - x) + F * (xr[:, 0] - xr[:, 1])
        trial = where(cross[gen], v, x)
        if reinit:
            out = trial < lo_p
            out |= trial > hi_p
            np.copyto(trial, fresh[gen], where=out)
        else:
            trial = apply_bounds(bound_rule, trial, x, lo, hi, None)
        if pure:
            f_t = e_t = error(trial, M)
        else:
            f_t, e_t = objective(trial)
        better = f_t <= f
        x = where(better, trial, x)
        f = where(better, f_t, f)
        e = f if pure else where(better, e_t, e)
        gen += 1
        b = int(f.argmin())
        if gen >= generations or not e[b] > tol:
            break
    if gen < generations:   # hand back the unused draws (same stream as one block a generation)
        rng.bit_generator.advance(-(generations - gen) * rows * pop)
    return x, f, e, gen
