"""Derivative-free baselines of ``gimbal-jax tune``, each given the tuner's budget of
design-loss evaluations (one per optimiser step), scored by the same loss.

* :func:`random_search`: the best of ``budget`` log-uniform draws inside the bounds;
* :func:`nelder_mead`: the Nelder–Mead simplex method (Nelder & Mead, Computer Journal
  7, 1965) with the dimension-adapted coefficients of Gao & Han (Comput. Optim. Appl.
  51, 2012) — reflection 1, expansion 1 + 2/n, contraction 0.75 − 1/(2n), shrink
  1 − 1/n — on the log-gains, projected into the bounds, started from θ₀ with the
  simplex's edges a tenth of each box width.  It stops at the budget, counting every
  evaluation (the initial simplex included).

Each returns (best θ or None, best loss, the loss of every evaluation in order).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["nelder_mead", "random_search"]


def _evaluate(prob, flat, shapes):
    import jax.numpy as jnp
    theta, i = {}, 0
    for k, n in shapes:
        theta[k] = jnp.asarray(flat[i:i + n], jnp.float32)
        i += n
    (loss, _), _ = prob.loss(theta)
    loss = float(loss)
    return (loss if math.isfinite(loss) else math.inf), theta


def _layout(prob):
    shapes = [(k, int(np.size(prob.theta0[k]))) for k in prob.names]
    cat = lambda d: np.concatenate([np.ravel(np.asarray(d[k], np.float64)) for k in prob.names])
    return shapes, cat(prob.theta0), cat(prob.lower), cat(prob.upper)


def random_search(prob, budget: int, seed: int):
    """The best of ``budget`` log-uniform draws inside the bounds."""
    shapes, _, lo, hi = _layout(prob)
    rng = np.random.default_rng(seed)
    best, best_loss, losses = None, math.inf, []
    for _ in range(budget):
        loss, theta = _evaluate(prob, rng.uniform(lo, hi), shapes)
        losses.append(loss)
        if loss < best_loss:
            best, best_loss = theta, loss
    return best, best_loss, losses


def nelder_mead(prob, budget: int):
    """Nelder–Mead on θ within [lower, upper], ``budget`` loss evaluations in all."""
    shapes, x0, lo, hi = _layout(prob)
    n = x0.size
    a, b, c, s = 1.0, 1.0 + 2.0 / n, 0.75 - 0.5 / n, 1.0 - 1.0 / n
    losses, best = [], [math.inf, None]

    def f(x):
        if len(losses) >= budget:
            raise StopIteration
        loss, theta = _evaluate(prob, np.clip(x, lo, hi), shapes)
        losses.append(loss)
        if loss < best[0]:
            best[:] = [loss, theta]
        return loss

    try:
        pts = [np.clip(x0, lo, hi)]
        for i in range(n):
            e = np.zeros(n)
            e[i] = 0.1 * (hi[i] - lo[i])
            p = pts[0] + e
            pts.append(np.clip(p if p[i] <= hi[i] else pts[0] - e, lo, hi))
        vals = [f(p) for p in pts]
        while True:
            order = np.argsort(vals, kind="stable")
            pts, vals = [pts[i] for i in order], [vals[i] for i in order]
            centre = np.mean(pts[:-1], axis=0)
            xr = centre + a * (centre - pts[-1])
            fr = f(xr)
            if vals[0] <= fr < vals[-2]:
                pts[-1], vals[-1] = xr, fr
                continue
            if fr < vals[0]:
                xe = centre + b * (xr - centre)
                fe = f(xe)
                pts[-1], vals[-1] = (xe, fe) if fe < fr else (xr, fr)
                continue
            # contraction: outside when the reflection beat the worst, inside otherwise
            xc = centre + c * ((xr if fr < vals[-1] else pts[-1]) - centre)
            fc = f(xc)
            if fc < min(fr, vals[-1]):
                pts[-1], vals[-1] = xc, fc
                continue
            for i in range(1, n + 1):   # shrink towards the best
                pts[i] = pts[0] + s * (pts[i] - pts[0])
                vals[i] = f(pts[i])
    except StopIteration:
        pass
    return best[1], best[0], losses
