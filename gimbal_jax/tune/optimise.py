"""Gradient descent on the design loss with optax, with guard rails.

* gradient clipping (``optax.clip_by_global_norm``) before the optimiser
  (Adam by default; any of spec.OPTIMIZERS), and the bounds as a projection;
* a non-finite loss, gradient or parameter stops the run with a :class:`TuneError`
  naming the step and the parameter (gain and joint) — the last checkpoint stays;
* a checkpoint every ``checkpoint_every`` steps (``DIR/checkpoint.npz``, written
  atomically: parameters, optimiser state, loss history, spec fingerprint, the
  gimbal_jax and JAX versions); a run started again on the same DIR, by the same
  versions, resumes from it, bit for bit the same trajectory as an uninterrupted
  run (the update is deterministic).
"""
from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..base import UserError, software_versions, versions_text
from .design import Problem

CHECKPOINT = "checkpoint.npz"


class TuneError(UserError):
    """A tuning run stopped for a reason the user can act on (exit status ``exit_code``)."""

    def __init__(self, message: str, code: int = 2):
        super().__init__(message)
        self.exit_code = code


def make_optimizer(opt) -> optax.GradientTransformation:
    make = getattr(optax, opt.name)
    return optax.chain(optax.clip_by_global_norm(opt.clip_norm), make(opt.learning_rate))


def _project(prob: Problem, theta: dict) -> dict:
    return {k: jnp.clip(v, prob.lower[k], prob.upper[k]) for k, v in theta.items()}


def _first_bad(names, tree) -> str | None:
    for k in names:
        v = np.asarray(tree[k])
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            return f"{k}[{int(bad[0])}] (joint {int(bad[0])})"
    return None


def save_checkpoint(path: str, step: int, theta, opt_state, history: list, fingerprint: str):
    leaves = jax.tree.leaves(opt_state)
    arrays = {f"opt_{i}": np.asarray(x) for i, x in enumerate(leaves)}
    arrays.update({f"theta_{k}": np.asarray(v) for k, v in theta.items()})
    meta = json.dumps({"step": step, "history": history, "fingerprint": fingerprint,
                       "n_opt": len(leaves), "versions": software_versions()})
    tmp = path + ".tmp"
    with open(tmp, "wb") as fh:
        np.savez(fh, meta=np.asarray(meta), **arrays)
    os.replace(tmp, path)


def load_checkpoint(path: str, prob: Problem, opt_state0, fingerprint: str):
    """(step, θ, optimiser state, history) from a checkpoint of the same spec, written by
    the same gimbal_jax and JAX versions (else one TuneError line: a resumed optimisation
    would continue another version's trajectory)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            theta = {k: jnp.asarray(z[f"theta_{k}"]) for k in prob.names}
            leaves = [jnp.asarray(z[f"opt_{i}"]) for i in range(meta["n_opt"])]
    except (OSError, KeyError, ValueError) as e:
        raise TuneError(f"{path}: not a readable tune checkpoint ({e}); delete it to start "
                        f"again") from None
    if meta.get("fingerprint") != fingerprint:
        raise TuneError(f"{path} is the checkpoint of a different spec or config; use another "
                        f"--out folder, or --restart to discard it")
    was = meta.get("versions")
    if not isinstance(was, dict) or was != software_versions():
        raise TuneError(f"{path} was written by "
                        f"{versions_text(was if isinstance(was, dict) else {})}, this is "
                        f"{versions_text(software_versions())}; use another --out folder, or "
                        f"--restart to discard it")
    treedef = jax.tree.structure(opt_state0)
    if treedef.num_leaves != len(leaves):
        raise TuneError(f"{path}: the optimiser state does not match this spec's optimiser; "
                        f"use --restart")
    return int(meta["step"]), theta, jax.tree.unflatten(treedef, leaves), list(meta["history"])


def optimise(prob: Problem, opt_spec, out_dir: str, *, fingerprint: str, checkpoint_every: int,
             restart: bool = False, log=print, stop_after: int | None = None):
    """Run the optimiser; returns (θ, history).  history: one dict per step (loss and
    its terms).  stop_after: stop (with a checkpoint) after this many steps of this
    call — used to test resuming."""
    tx = make_optimizer(opt_spec)
    theta = {k: jnp.asarray(v, jnp.float32) for k, v in prob.theta0.items()}
    state = tx.init(theta)
    step, history = 0, []
    ck = os.path.join(out_dir, CHECKPOINT)
    if os.path.exists(ck) and not restart:
        step, theta, state, history = load_checkpoint(ck, prob, state, fingerprint)
        log(f"tune: resuming from {ck} at step {step}")

    @jax.jit
    def update(theta, state, grads):
        upd, state = tx.update(grads, state, theta)
        return _project(prob, optax.apply_updates(theta, upd)), state

    done_here = 0
    try:
        while step < opt_spec.steps:
            (loss, parts), grads = prob.loss(theta)
            loss = float(loss)
            if not np.isfinite(loss):
                raise TuneError(
                    f"step {step}: the loss is {loss} (the linearised loop is unstable or "
                    f"its variance overflows) at "
                    + ", ".join(f"{k}={np.exp(np.asarray(theta[k])).round(4).tolist()}"
                                for k in prob.names)
                    + "; start from stable gains, lower optimizer.learning_rate or narrow "
                      "bounds_factor" + _resume_hint(history))
            bad = _first_bad(prob.names, grads)
            if bad:
                raise TuneError(f"step {step}: the gradient of {bad} is not finite; lower "
                                f"optimizer.learning_rate or narrow bounds_factor"
                                + _resume_hint(history))
            history.append({"step": step, "loss": loss,
                            **{k: float(v) for k, v in parts.items()}})
            theta, state = update(theta, state, grads)
            bad = _first_bad(prob.names, theta)
            if bad:
                raise TuneError(f"step {step}: parameter {bad} became non-finite"
                                + _resume_hint(history))
            step += 1
            done_here += 1
            if step % checkpoint_every == 0 or step == opt_spec.steps:
                save_checkpoint(ck, step, theta, state, history, fingerprint)
            if step % max(1, opt_spec.steps // 10) == 0:
                log(f"tune: step {step}/{opt_spec.steps} loss {loss:.4g}")
            if stop_after is not None and done_here >= stop_after:
                save_checkpoint(ck, step, theta, state, history, fingerprint)
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        save_checkpoint(ck, step, theta, state, history, fingerprint)
        raise TuneError(f"interrupted at step {step}/{opt_spec.steps}; the checkpoint "
                        f"{ck} is saved: run the same command again to resume",
                        code=130) from None
    return theta, history


def _resume_hint(history) -> str:
    return f" (last good step {history[-1]['step']}, loss {history[-1]['loss']:.4g})" \
        if history else ""
