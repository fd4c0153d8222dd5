"""The report's "moving base" section (issue 28): the ISP measured the way ISP engineers
measure it, from sweep rows and isolation sweeps (no JAX at import).

* :func:`profile_table`: per base profile × S1–S3, the RMS jitter over 33 ms exposures,
  the mean inside the disturbance window and the p99, each a mean over distinct seeds
  with a nominal 95 % interval (experiments/stats.describe);
* :func:`isolation_figure`: the isolation curves I(f) of both designs (analysis/isolation.py);
* :func:`targets`: the stabilised design against the issue's targets, each with the
  measured figure and, where it is missed, what stops it.
"""
from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from ..experiments.stabilised import _ci, _vals
from ..experiments.stats import INTERVAL_METHOD, coverage_sentence, describe

__all__ = ["PROFILE_KEY", "isolation_figure", "profile_table", "targets"]

PROFILE_KEY = "plant.base_motion.kind"
METRICS = (("los_jitter_33ms_urad", "jitter 33 ms (µrad)", 3),
           ("window_error_deg", "window mean (deg)", 3),
           ("los_error_p99_deg", "p99 (deg)", 3))


def profile_table(designs: dict, solver: str = "hybrid") -> list[str]:
    """Markdown: {design label: sweep rows} → one row per (design, profile, scenario)."""
    md = ["| design | base | scenario | " + " | ".join(lab for _, lab, _ in METRICS)
          + " | n |", "|---|---|---|" + "---|" * (len(METRICS) + 1)]
    ns = []
    for label, rows in designs.items():
        profiles = list(dict.fromkeys(r[PROFILE_KEY] for r in rows))
        scens = list(dict.fromkeys(r["scenario"] for r in rows))
        for prof in profiles:
            for sc in scens:
                cell = [r for r in rows if r[PROFILE_KEY] == prof and r["scenario"] == sc
                        and r["solver"] == solver]
                if not cell:
                    continue
                ds = [describe(_vals(cell, m)) for m, _, _ in METRICS]
                md.append(f"| {label} | {prof} | {sc} | "
                          + " | ".join(_ci(d, dig) for d, (_, _, dig) in zip(ds, METRICS))
                          + f" | {ds[0]['n']} |")
                ns.append(ds[0]["n"])
    return md + ["", f"Means over distinct seeds with nominal 95 % intervals "
                 f"({INTERVAL_METHOD}).  " + coverage_sentence(ns), ""]


def isolation_figure(results: dict, path: str) -> str:
    """Write the isolation curves {label: measure_isolation} as a PNG; returns its name."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for label, r in results.items():
        f, iso = np.asarray(r["freq_hz"]), np.asarray(r["iso_db"])
        ax.semilogx(f, iso, "o-", label=label)
        b = np.asarray(r["bound"], bool)
        if b.any():
            ax.semilogx(f[b], iso[b], "v", color=ax.lines[-1].get_color())
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("base frequency (Hz)")
    ax.set_ylabel("LOS error / base angle (dB)")
    ax.set_title("Base-motion isolation (nonlinear simulator, sine sweeps)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return os.path.basename(path)


def _row(name, target, value, met, note=""):
    verdict = "met" if met else ("not met" if met is not None else "not measured")
    if met is None and not note:
        note = "no run defines it (runs shorter than its window)"
    return f"| {name} | {target} | {value} | {verdict}{' — ' + note if note else ''} |"


def _met(d: dict, limit: float):
    """True/False against an upper limit; None where no run defines the figure."""
    return None if not d["n"] else bool(d["mean"] <= limit)


def _margin_gap(gm: float, pm: float, lin: dict | None) -> str:
    """Why a measured margin misses, from the linear model's figure beside it."""
    if lin is None:
        return ""
    lgm, lpm = lin["gain_margin_db"], lin["phase_margin_deg"]
    if lgm >= 6.0 and lpm >= 40.0:
        return (f"the linear model meets it: the nonlinear loop has {lpm - pm:.0f}° less "
                f"phase and {lgm - gm:.1f} dB less gain margin than the linear model "
                f"(what it does not model: friction, a describing function that moves "
                f"with the probe, analysis/margins.py)")
    return ("the linear model misses it too: the gains trade margin for bandwidth "
            "(gimbal-jax tune with its margin constraints, sweeps/tune_stabilised.yaml)")


def targets(iso: dict, rows: Sequence[dict], delay_rows: Sequence[dict],
            solver: str = "hybrid", iso_nodelay: dict | None = None,
            margins: dict | None = None, linear: dict | None = None,
            margin_note: str = "") -> list[str]:
    """The stabilised design against issue 28's targets: iso (measure_isolation of the
    stabilised design), rows (its moving-base sweep with the camera tracker), delay_rows
    (its +1-period delay check), margins (measure_margins), linear (the linear model's
    prediction of them, tune/design.config_margins); margin_note: why a margin is missed
    when there is no linear model to say."""
    md = ["| target | limit | measured | verdict |", "|---|---|---|---|"]
    f = list(iso["freq_hz"])
    for fz, lim in ((1.0, -40.0), (10.0, -20.0)):
        if fz in f:
            i = f.index(fz)
            v = iso["iso_db"][i]
            bound = "≤ " if iso["bound"][i] else ""
            note = "" if v <= lim else (
                "the rest run's noise floor (sensor noise through the hold and the "
                "track loop) sets the excess" if iso["bound"][i] else
                "the track loop's bandwidth at this frequency")
            md.append(_row(f"isolation at {fz:g} Hz", f"≤ {lim:g} dB", f"{bound}{v:.1f} dB",
                           v <= lim, note))
    mr = [r for r in rows if r.get(PROFILE_KEY) == "multirotor" and r["solver"] == solver]
    if mr:
        d = describe(_vals(mr, "los_jitter_33ms_urad"))
        fmt = lambda f: "≤ " * bool(iso["bound"][f]) + f"{iso['iso_db'][f]:.1f} dB"
        hi = [i for i, fz in enumerate(f) if fz >= 20.0]
        md.append(_row("RMS jitter (33 ms), multirotor, all scenarios", "≤ 50 µrad",
                       f"{_ci(d)} µrad (n={d['n']})", _met(d, 50.0),
                       "" if _met(d, 50.0) else "the isolation from 20 Hz up ("
                       + ", ".join(f"{f[i]:g} Hz: {fmt(i)}" for i in hi)
                       + ", table above) passes the multirotor's 80–250 Hz propeller band"
                       + ("" if iso_nodelay is None else "; with the base IMU's delay set to "
                          "0 it is " + ", ".join(
                              f"{fz:g} Hz: {v:.1f} dB" for fz, v in zip(
                                  iso_nodelay["freq_hz"], iso_nodelay["iso_db"]))
                          + ": the delay through the inertial hold is what limits it")))
    s3 = [r for r in rows if r["scenario"] == "S3" and r["solver"] == solver]
    if s3:
        pk, rc = describe(_vals(s3, "s3_peak_deg")), describe(_vals(s3, "s3_recovery_s"))
        why = "the rate loop's disturbance rejection"
        if margins:
            fcs = " / ".join(f"{m['gain_crossover_hz']:.0f}" for m in margins.values())
            why += (f": its gain crossover ({fcs} Hz by sine sweep) is as high as the "
                    f"margins let it go (gains tuned under them, gimbal-jax tune)")
        md.append(_row("S3 peak", "≤ 0.02°", f"{_ci(pk)}° (n={pk['n']})", _met(pk, 0.02),
                       "" if _met(pk, 0.02) in (True, None) else why))
        md.append(_row("S3 recovery under 0.002°", "≤ 50 ms", f"{_ci(rc)} s",
                       _met(rc, 0.05), "" if _met(rc, 0.05) in (True, None) else
                       "with the base moving the error stays over 0.002° (the window "
                       "mean above)"))
    if margins:
        for joint, m in margins.items():
            gm, pm = m["gain_margin_db"], m["phase_margin_deg"]
            ok = bool(np.isfinite(gm) and np.isfinite(pm) and gm >= 6.0 and pm >= 40.0)
            lin = (linear or {}).get(joint)
            pred = ("" if lin is None else
                    f"; linear model {lin['gain_margin_db']:.1f} dB / "
                    f"{lin['phase_margin_deg']:.1f}° at {lin['gain_crossover_hz']:.0f} Hz")
            md.append(_row(f"gain / phase margin by sine sweep, {joint}", "≥ 6 dB / ≥ 40°",
                           f"{gm:.1f} dB at {m['phase_crossover_hz']:.0f} Hz / {pm:.1f}° at "
                           f"{m['gain_crossover_hz']:.0f} Hz (delay margin "
                           f"{1e3 * m['delay_margin_s']:.2f} ms{pred})", ok,
                           "" if ok else _margin_gap(gm, pm, lin) or margin_note))
    else:
        md.append(_row("gain margin / phase margin by sine sweep", "≥ 6 dB / ≥ 40°", "–",
                       None, "not run"))
    if delay_rows:
        nominal = [r for r in delay_rows if r.get("delay") == "nominal"]
        extra = [r for r in delay_rows if r.get("delay") == "+1 period"]
        a, b = describe(_vals(nominal, "los_error_deg")), describe(_vals(extra, "los_error_deg"))
        sat = sum(float(r.get("saturated_steps", 0) or 0) > 0 for r in extra)
        stable = bool(np.isfinite(b["mean"]) and b["mean"] < 3 * a["mean"] and sat == 0)
        md.append(_row("stable with +1 control period of delay", "stable",
                       f"mean LOS {_ci(b)}° vs {_ci(a)}° nominal, {sat} of {len(extra)} runs "
                       "saturated", stable))
    return md + [""]
