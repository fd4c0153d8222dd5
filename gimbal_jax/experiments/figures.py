"""Report figures (matplotlib, headless Agg): each with a title, labelled axes (units) and legend."""
from __future__ import annotations

import os

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return os.path.basename(path)


def error_over_time(curves: dict, dt_s: float, title: str, path: str) -> str:
    """Figure 1 analogue: mean LOS error (deg) over time per solver; curves: name → (runs, T).
    The disturbance window [1, 5] s is shaded where the runs reach it."""
    from ..components.disturbances import WINDOW_S

    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    t_end = 0.0
    for name, tr in curves.items():
        t = (np.arange(tr.shape[1]) + 1) * dt_s
        t_end = max(t_end, float(t[-1]) if len(t) else 0.0)
        m = np.nanmean(tr, axis=0)
        ax.plot(t, m, label=f"{name} (n={tr.shape[0]})", lw=1.2)
    lo, hi = WINDOW_S
    if t_end > lo:
        ax.axvspan(lo, min(hi, t_end), color="0.9",
                   label=f"disturbance window [{lo:g}, {hi:g}] s"
                   + ("" if t_end >= hi else f" (runs end at {t_end:g} s)"))
    ax.set(title=title, xlabel="time (s)", ylabel="LOS error, mean over seeds (deg)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    return _save(fig, path)


def convergence(histories: dict, path: str) -> str:
    """Figure 2 analogue: median best pointing error per iteration (IK on reference targets)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, h in histories.items():
        ax.plot(np.arange(1, h.shape[1] + 1), np.median(h, axis=0), marker=".", label=name)
    ax.axhline(1e-4, color="k", ls=":", label="tolerance 1e-4 rad")
    ax.set(title="IK convergence on the reference targets (median over targets)",
           xlabel="iteration / generation", ylabel="best pointing error (rad)", yscale="log")
    ax.legend(fontsize=8)
    return _save(fig, path)


def tracking_paths(paths: dict, targets: dict, path: str, title: str) -> str:
    """Figure 3 analogue: LOS azimuth/elevation paths (deg), each beside its own run's
    target path (dashed, same colour; a run starts at its seed's trajectory phase).
    paths, targets: label → (T, 2) deg; runs of one target path share it (targets keyed
    by the label of the first such run, the others absent)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 5))
    for name, p in paths.items():
        line, = ax.plot(p[:, 0], p[:, 1], lw=1, label=name)
        if name in targets:
            tg = targets[name]
            ax.plot(tg[:, 0], tg[:, 1], "--", lw=2, color=line.get_color(), alpha=0.6,
                    label=f"target of {name}")
    ax.set(title=title, xlabel="azimuth (deg)", ylabel="elevation of the LOS, up positive (deg)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def histograms(samples: dict, path: str) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    allv = np.concatenate([v[np.isfinite(v)] for v in samples.values()])
    bins = np.linspace(0, np.percentile(allv, 99.5), 60)
    for name, v in samples.items():
        ax.hist(v, bins=bins, histtype="step", density=True, label=name)
    ax.set(title="Distribution of LOS error samples (all runs, 100 Hz trace)",
           xlabel="LOS error (deg)", ylabel="density (1/deg)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def tradeoff(points: dict, path: str) -> str:
    """Accuracy versus compute: mean LOS error vs median time per solve."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, (ms, err) in points.items():
        ax.scatter(ms, err, s=40)
        ax.annotate(name, (ms, err), textcoords="offset points", xytext=(5, 3))
    ax.set(title="Accuracy vs compute", xlabel="time per solve, median (ms, JAX single solve)",
           ylabel="mean LOS error over all runs (deg)", xscale="log")
    return _save(fig, path)


def heatmap(grid: np.ndarray, xs, ys, xlabel, ylabel, title, path) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    tick = lambda v: f"{v:.3g}" if isinstance(v, (int, float)) else str(v)
    ax.set_xticks(range(len(xs)), [tick(x) for x in xs])
    ax.set_yticks(range(len(ys)), [tick(y) for y in ys])
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            txt = f"{grid[i, j]:.3g}" if np.isfinite(grid[i, j]) else "n/a"
            ax.text(j, i, txt, ha="center", va="center", color="w", fontsize=7)
    fig.colorbar(im, ax=ax, label="mean LOS error (deg)")
    ax.set(xlabel=xlabel, ylabel=ylabel)
    ax.set_title(title, fontsize=9)
    return _save(fig, path)
