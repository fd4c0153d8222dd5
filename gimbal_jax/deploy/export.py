"""Export a solver (JAX side): parameters + geometry + self-test vectors → one artifact.

The self-test vectors are computed here by the JAX solver in float64 (x64 must
be on) and checked once by the NumPy runtime before the file is written, so an
artifact that its own runtime would refuse is never produced.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .. import GimbalJaxError
from ..config.solver import SolverParams
from ..runtime.artifact import write_artifact
from ..runtime.kinematics import chain_arrays_from_config, forward

__all__ = ["ExportError", "build_artifact", "export_artifact", "jax_solver", "resolved_params",
           "selftest_problems"]


class ExportError(GimbalJaxError, RuntimeError):
    """The exporter's own check failed (a bug, not a user error)."""


def resolved_params(sp: SolverParams, n_joints: int) -> dict:
    """The artifact's ``solver`` metadata: every parameter explicit, angles in rad."""
    sp.check_joints(n_joints)
    per_joint = lambda v: [float(x) for x in np.broadcast_to(np.asarray(v, float), (n_joints,))]
    pop = sp.de.pop_size
    return {
        "name": sp.name,
        "seed": int(sp.seed),
        "fabrik": {"tol": sp.fabrik.tol, "max_iterations": sp.fabrik.max_iterations,
                   "joint_gain": per_joint(sp.fabrik.joint_gain)},
        "de": {"strategy": sp.de.strategy, "bound_rule": sp.de.bound_rule, "pop_size": pop,
               "generations": sp.de.generations, "F": sp.de.F, "CR": sp.de.CR,
               "tol": sp.de.tol, "stall_generations": sp.de.stall_generations,
               "stall_tol": sp.de.stall_tol},
        "hybrid": {"n_spread": pop // 2 if sp.hybrid.n_spread is None else sp.hybrid.n_spread,
                   "spread": math.radians(sp.hybrid.spread_deg),
                   "polish_steps": sp.hybrid.polish_steps},
        "weights": {"motion": sp.weights.motion, "smooth": sp.weights.smooth,
                    "limit": sp.weights.limit, "margin": math.radians(sp.weights.margin_deg),
                    "roll": sp.weights.roll, "inertia": per_joint(sp.weights.inertia)},
    }


def jax_solver(p: dict):
    """(registered JAX solver, its params pytree) for resolved parameters ``p``."""
    import jax.numpy as jnp

    from ..solvers import get_solver
    from ..solvers.de import DEParams
    from ..solvers.fabrik import FabrikParams
    from ..solvers.hybrid import HybridParams
    from ..solvers.objective import Weights

    f, d, h, w = p["fabrik"], p["de"], p["hybrid"], p["weights"]
    a = lambda v: jnp.asarray(v, jnp.float64)
    fab = FabrikParams(tol=a(f["tol"]), joint_gain=a(f["joint_gain"]))
    weights = Weights(motion=a(w["motion"]), smooth=a(w["smooth"]), limit=a(w["limit"]),
                      margin=a(w["margin"]), roll=a(w["roll"]), inertia=a(w["inertia"]))
    de = DEParams(F=a(d["F"]), CR=a(d["CR"]), tol=a(d["tol"]), weights=weights)
    if p["name"] == "fabrik":
        return get_solver("fabrik", max_iterations=f["max_iterations"]), fab
    # the stall rule only where it is on: an artifact without it compiles what it did before
    stall = ({"stall_generations": d["stall_generations"], "stall_tol": d["stall_tol"]}
             if d.get("stall_generations") else {})
    if p["name"] == "de":
        return get_solver("de", pop_size=d["pop_size"], generations=d["generations"],
                          strategy=d["strategy"], bound_rule=d["bound_rule"], **stall), de
    solver = get_solver("hybrid", pop_size=d["pop_size"], generations=d["generations"],
                        fabrik_iterations=f["max_iterations"], polish_steps=h["polish_steps"],
                        n_spread=h["n_spread"], strategy=d["strategy"],
                        bound_rule=d["bound_rule"], **stall)
    return solver, HybridParams(fabrik=fab, de=de, spread=a(h["spread"]))


def selftest_problems(chain: dict, seed: int = 7):
    """(targets (K, 3) m, q_prev (K, n) rad, kinds [K]): 8 ordinary, 6 hard targets."""
    rng = np.random.default_rng(seed)
    lim = chain["limits"]
    n = lim.shape[0]
    margin = np.radians(2.0)
    targets, q_prev, kinds = [], [], []
    for i in range(8):  # reachable: T = C(q) + s LOS(q), s log-uniform in [0.5, 20] m
        q = rng.uniform(lim[:, 0] + margin, lim[:, 1] - margin)
        pose = forward(chain, q)
        targets.append(pose.camera + np.exp(rng.uniform(np.log(0.5), np.log(20.0))) * pose.los)
        qp = q + np.radians(rng.normal(0.0, 2.0, n)) if i % 2 else np.zeros(n)
        q_prev.append(np.clip(qp, lim[:, 0], lim[:, 1]))
        kinds.append("tracking" if i % 2 else "cold")
    o0, a0 = chain["origins"][0], chain["axes"][0]
    pose0 = forward(chain, np.zeros(n))
    side = np.cross(a0, pose0.los)
    side = side / max(np.linalg.norm(side), 1e-12)
    hard = [
        ("azimuth axis", o0 + 5.0 * a0),
        ("near camera", pose0.camera + 0.03 * pose0.los + 0.02 * side),
        ("behind (outside the limits)", o0 - 5.0 * pose0.los + 0.01 * side),
        ("zero", np.zeros(3)),
        ("huge 1e12 m", 1e12 * np.array([0.6, 0.0, 0.8])),
        ("nan", np.array([np.nan, 1.0, 0.0])),
    ]
    for kind, t in hard:
        targets.append(np.asarray(t, np.float64))
        q_prev.append(np.zeros(n))
        kinds.append(kind)
    return np.array(targets), np.array(q_prev), kinds


def _generation_program(chain, strategy: str, bound_rule: str):
    """jit of one JAX DE generation from a population x0 (n, P) for (target, q_prev),
    on the hash uniforms of seed 12345: returns (uniforms (4 + 2n, P), x1, f1).  One
    program, not one per operation (eagerly: ~100 small compiles); the chain compiled in."""
    import jax
    import jax.numpy as jnp

    from ..solvers import Problem
    from ..solvers.de import de_generation, evaluate_population
    from ..solvers.rng import uniform

    @jax.jit
    def one_generation(x0, target, q_prev, de_params):
        prob = Problem(chain, target, q_prev)
        seed = jnp.uint32(12345)
        state = evaluate_population(prob, x0, de_params, seed)
        u = uniform(seed, state.gen, (4 + 2 * x0.shape[0], x0.shape[1]), jnp.float64)
        state1 = de_generation(prob, state, de_params, strategy, bound_rule)
        return u, state1.x, state1.f

    return one_generation


def _polish_program(chain, steps: int):
    """jit(vmap) of the JAX LM polish (``steps`` steps): (targets (K, 3), q0 (K, n)) → q."""
    import jax

    from ..solvers.least_squares import lm_polish

    return jax.jit(jax.vmap(lambda t, q: lm_polish(chain, t, q, steps)[0]))


def build_artifact(gimbal, sp: SolverParams, source: dict, config_file: str | None = None):
    """(chain dict, arrays, metadata) of an artifact; JAX in float64."""
    import jax
    import jax.numpy as jnp

    from .. import __version__
    from ..compiled import cached, value_key
    from ..model import chain_from_config
    from ..model.geometry import camera_ray
    from ..solvers import solve_batch
    from ..solvers.fabrik import FabrikParams

    if not jax.config.jax_enable_x64:
        raise ExportError("the exporter needs float64 (jax_enable_x64)")
    chain_np = chain_arrays_from_config(gimbal)
    n = chain_np["origins"].shape[0]
    p = resolved_params(sp, n)
    chain = chain_from_config(gimbal, dtype=jnp.float64)
    chain_key = value_key(chain)   # the programs below compile the chain in as constants
    solver, params = jax_solver(p)
    targets, q_prev, kinds = selftest_problems(chain_np)
    arrays = {"selftest_targets": targets, "selftest_q_prev": q_prev}
    rng = np.random.default_rng(11)
    lim = chain_np["limits"]
    # forward kinematics
    fk_q = rng.uniform(lim[:, 0], lim[:, 1], size=(6, n))
    cam, los = camera_ray(chain, jnp.asarray(fk_q))
    arrays.update(selftest_fk_q=fk_q, selftest_fk_camera=np.asarray(cam),
                  selftest_fk_los=np.asarray(los))
    # full solve
    res = solve_batch(solver, chain, targets, q_prev, seed=int(p["seed"]), params=params)
    arrays.update(selftest_q=np.asarray(res.q), selftest_error=np.asarray(res.error),
                  selftest_status=np.asarray(res.status, np.int32),
                  selftest_iterations=np.asarray(res.iterations, np.int32))
    if p["name"] in ("fabrik", "hybrid"):
        from ..solvers import get_solver

        fab = get_solver("fabrik", max_iterations=p["fabrik"]["max_iterations"])
        fp = FabrikParams(tol=jnp.asarray(p["fabrik"]["tol"]),
                          joint_gain=jnp.asarray(p["fabrik"]["joint_gain"]))
        arrays["selftest_fabrik_q"] = np.asarray(
            solve_batch(fab, chain, targets, q_prev, params=fp).q)
    if p["name"] in ("de", "hybrid"):
        d = p["de"]
        de_params = params if p["name"] == "de" else params.de
        pop = d["pop_size"]
        x0 = rng.uniform(lim[:, :1], lim[:, 1:], size=(n, pop))
        one_generation = cached(("export_de_generation", d["strategy"], d["bound_rule"],
                                 chain_key),
                                lambda: _generation_program(chain, d["strategy"],
                                                            d["bound_rule"]))
        u, x1, f1 = one_generation(jnp.asarray(x0), jnp.asarray(targets[0]),
                                   jnp.asarray(q_prev[0]), de_params)
        arrays.update(selftest_de_x=x0, selftest_de_u=np.asarray(u),
                      selftest_de_target=targets[0], selftest_de_q_prev=q_prev[0],
                      selftest_de_x1=np.asarray(x1), selftest_de_f1=np.asarray(f1))
    if p["name"] == "hybrid" and p["hybrid"]["polish_steps"]:
        steps = p["hybrid"]["polish_steps"]
        q0 = np.clip(arrays["selftest_fabrik_q"][:3] + np.radians(1.0), lim[:, 0], lim[:, 1])
        polish = cached(("export_lm_polish", steps, chain_key),
                        lambda: _polish_program(chain, steps))
        arrays.update(selftest_lm_q0=q0, selftest_lm_target=targets[:3],
                      selftest_lm_q=np.asarray(polish(jnp.asarray(targets[:3]),
                                                       jnp.asarray(q0))))
    metadata = {
        "solver": p,
        "source": source,
        "config_file": config_file,
        "n_joints": n,
        "joint_names": [j.name for j in gimbal.joints],
        "selftest": {"kinds": kinds},
        "exporter": {"gimbal_jax": __version__, "jax": jax.__version__,
                     "numpy": np.__version__},
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    return chain_np, arrays, metadata


def export_artifact(gimbal, sp: SolverParams, out: str, source: dict,
                    config_file: str | None = None) -> dict:
    """Build, check with the NumPy runtime, and write atomically.  Returns a summary."""
    from ..runtime.selftest import run_selftest
    from ..runtime.solver import RuntimeSolver

    chain_np = chain_arrays_from_config(gimbal)
    # the runtime's bounds (limits.py) first: refused before anything is compiled
    RuntimeSolver(chain_np, resolved_params(sp, chain_np["origins"].shape[0]))
    chain, arrays, metadata = build_artifact(gimbal, sp, source, config_file)
    rt = RuntimeSolver(chain, metadata["solver"])
    failures = run_selftest(rt, arrays)
    if failures:
        raise ExportError("the NumPy runtime disagrees with the JAX solver on the self-test "
                          f"vectors: {failures[0]}" + (f" (+{len(failures) - 1} more)"
                                                       if len(failures) > 1 else ""))
    digest = write_artifact(out, chain, arrays, metadata)
    return {"out": out, "checksum": digest, "solver": metadata["solver"]["name"],
            "source": source, "selftest_vectors": int(arrays["selftest_targets"].shape[0])}
