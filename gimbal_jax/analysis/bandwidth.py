"""Closed-loop tracking bandwidth measured through the nonlinear simulator (sine sweeps),
beside the linear model's prediction (issue 28 item 6).

A small sine d(t) = A sin(2πft) is added to one joint's reference angle q_r — the
rate and acceleration feed-forward untouched, so the transfer is the one
``gimbal-jax linearise`` reads its bandwidth from (q_r → q, no feed-forward) —
while the gimbal holds an inertially fixed target (the ``step`` trajectory after its
step at 0.5 s; ``SimSpec.probe_signal = "reference"``).  After ``SETTLE_S`` the
simulator accumulates the lock-in sums of d and of the joint's true load angle q after
each control step (sim/loop.py, the sums analysis/margins.py reads).  Every frequency
runs twice with the same seed — with the sine and with A = 0 — so the same noise draws
and the step's own transient cancel in the difference of the two q sums, and the
measured closed-loop response is

    T(e^{jωΔt}) = e^{−jωΔt} (Q_A − Q_0) / D                                    (B1)

(q after the step is the sample one period after the sine's: the factor e^{−jωΔt}
makes it the transfer of the linear model, q_k against q_r,k).  The lock-in window is a
whole number of periods of every frequency of the grid (f · (duration − settle) an
integer), so a constant leaks nothing into the sums.

The bandwidth (B2) is the lowest frequency at which |T| falls 3 dB below its
low-frequency gain — |T| at the grid's lowest frequency for a measured curve, the DC
gain |T(1)| for the linear model — interpolated linearly in (log f, dB) between the two
grid points around the crossing (NaN: the curve never falls that far on the grid).

The linear prediction (B3) is ``gimbal-jax linearise``'s model itself
(cli/linearise.linear_models at the pose the measurement holds): T(z) = C_q (zI − Φ)⁻¹
Γ_r, evaluated by linearise's own loop_response, and its bandwidth by linearise's own
closed_loop_bandwidth (the figure ``linearise`` prints) besides B2 on the measured grid.

Base-motion isolation (analysis/isolation.py, I1) beside the linear model: the linear
loop has no base-motion input (its inputs are the load torque, the gyro's and the
encoder's noise and the reference).  What it gives instead is the sensitivity

    S(f) = |1 − T(f)|                                                          (B4)

per joint: the LOS error per unit of base angle of a loop whose reference carries the
base's exact counter-rotation at once (no 50 Hz IK sampling, no rate feed-forward, the
base's torque on the payload left out) — the isolation a loop reaches by following its
reference alone.  It is a reference curve, not a bound: the stabilised design's gyro and
inertial hold, the payload's own inertia and the IK's sampling move the measured curve
either way from it.
"""
from __future__ import annotations

import math

import numpy as np

from .margins import phasors

__all__ = ["AMPLITUDES_DEG", "DESIGNS", "DURATION_S", "FREQUENCIES_HZ", "SETTLE_S", "bandwidth_figure",
           "bandwidth_from_response", "bandwidth_section", "bandwidth_table",
           "isolation_beside_designs", "isolation_beside_linear", "isolation_linear_table",
           "linear_sensitivity", "linear_tracking", "measure_designs", "measure_tracking",
           "response_from_sums", "response_table", "step_pose"]

#: the sweep's frequencies, Hz (each an integer number of periods in the lock-in window)
FREQUENCIES_HZ = (1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 70.0, 100.0,
                  150.0, 200.0)
#: the sine's amplitude on the reference (deg) by design label: small against each
#: design's travel, larger than the paper design's 1° of gear backlash (the stabilised
#: design is a direct drive)
AMPLITUDES_DEG = {"paper design": 2.0, "stabilised design": 0.05}
DURATION_S = 2.0
SETTLE_S = 1.0    # the step at 0.5 s settled; the window [1, 2) s is 1 s long
DB3 = 20.0 * math.log10(math.sqrt(0.5))   # −3.01 dB


def response_from_sums(probe_dft, rest_dft, freq_hz, dt: float):
    """T (complex, (...,)) of B1 from the lock-in sums (..., 4) of the probed runs and of the
    same seeds' runs without the sine (RunMetrics.probe_dft of a reference probe: Σ d cos,
    Σ d sin, Σ q cos, Σ q sin); freq_hz broadcasts against (...,)."""
    d, q = phasors(probe_dft)
    _, q0 = phasors(rest_dft)
    w = 2.0 * math.pi * np.asarray(freq_hz, float) * dt
    return np.exp(-1j * w) * (q - q0) / d                                     # (B1)


def bandwidth_from_response(freq_hz, T, dc_gain=None) -> dict:
    """B2 on a grid: {"bandwidth_hz" (NaN: no −3 dB crossing on the grid — never that far
    down, or below already at its lowest frequency), "dc_gain" (the reference
    gain: ``dc_gain`` or |T| at the lowest frequency), "peak_gain_db" (max |T| over the
    reference, dB)}.  freq_hz ascending (F,), T complex (F,)."""
    f = np.asarray(freq_hz, float)
    mag = np.abs(np.asarray(T, complex))
    ref = float(mag[0] if dc_gain is None else dc_gain)
    out = {"bandwidth_hz": math.nan, "dc_gain": ref, "peak_gain_db": math.nan}
    if not (math.isfinite(ref) and ref > 0):
        return out
    db = 20.0 * np.log10(np.maximum(mag, 1e-300) / ref)
    out["peak_gain_db"] = float(np.max(db))
    below = np.nonzero(db < DB3)[0]
    if below.size and below[0] > 0:
        i = below[0]
        a = (db[i - 1] - DB3) / (db[i - 1] - db[i])
        out["bandwidth_hz"] = float(math.exp(math.log(f[i - 1])
                                             + a * (math.log(f[i]) - math.log(f[i - 1]))))
    return out


def step_pose(cfg) -> np.ndarray:
    """(n,) rad: the joint angles that point at the ``step`` trajectory's target after its
    step (the analytic IK on the config's chain), the pose the measurement holds."""
    import jax
    import jax.numpy as jnp

    from ..model.plant import plant_model_from_config
    from ..sim.trajectories import STEP_TIME_S, target_point, trajectory_index
    from ..solvers import get_solver
    from ..solvers.base import Problem

    plant = plant_model_from_config(cfg)
    solver = get_solver("analytic")
    tgt = target_point(trajectory_index("step"), jnp.asarray(STEP_TIME_S + 1.0))
    res = solver.solve(Problem(plant.chain, tgt, jnp.zeros(plant.n_joints)),
                       jax.random.key(0), solver.default_params())
    return np.asarray(res.q, np.float64)


def measure_tracking(cfg, freqs=FREQUENCIES_HZ, amplitude_deg: float = 0.05, seeds=(0,),
                     solver: str = "hybrid", duration_s: float = DURATION_S,
                     settle_s: float = SETTLE_S, ik_rate_hz: float = 50.0,
                     chunk_size=None, joints=None) -> dict:
    """B1/B2 of a config's closed loop, per joint: {joint name: {"freq_hz", "T_re", "T_im",
    "gain_db", "phase_deg" (of T averaged over the seeds, (F,)), "bandwidth_hz",
    "dc_gain", "peak_gain_db" (B2 of that mean), "bandwidth_hz_seeds" (B2 of each seed's
    T), "bandwidth_ci" (stats.describe of those: n, mean, ci_low, ci_high; None for one
    seed), "saturated_runs"}}, plus "_meta" (amplitude, run length, window, seeds, solver).

    freqs: ascending Hz, each a whole number of periods in [settle_s, duration_s); seeds:
    distinct replicates (initial joint error, backlash gap position, noise draws); one
    batch per joint of 2·len(freqs)·len(seeds) runs (with and without the sine); joints:
    the joint indices to probe (default every joint)."""
    import jax

    from ..model.plant import plant_model_from_config
    from ..sim import SimSpec, make_cases, run_batch
    from ..sim.controller import controller_from_config
    from ..sim.loop import sim_controller_keywords
    from ..experiments.stats import describe
    from ..solvers import get_solver

    freqs = [float(f) for f in freqs]
    window = duration_s - settle_s
    for f in freqs:
        if abs(f * window - round(f * window)) > 1e-6:
            raise ValueError(f"frequency {f:g} Hz: not a whole number of periods in the "
                             f"{window:g} s lock-in window")
    if any(b <= a for a, b in zip(freqs, freqs[1:])):
        raise ValueError("frequencies must ascend")
    dt = 1.0 / cfg.hardware.control_rate_hz
    plant = plant_model_from_config(cfg)
    ctl = controller_from_config(cfg, plant, dt)
    amp = math.radians(amplitude_deg)
    seeds = tuple(int(x) for x in seeds)
    n, n_s = len(freqs), len(seeds)
    if not n_s:
        raise ValueError("expected at least one seed")
    out = {}
    for j, joint in enumerate(cfg.gimbal.joints):
        if joints is not None and j not in joints:
            continue
        spec = SimSpec(solver=solver, duration_s=duration_s, dt=dt,
                       ik_every=round(cfg.hardware.control_rate_hz / ik_rate_hz),
                       probe_joint=j, probe_signal="reference", probe_settle_s=settle_s,
                       **sim_controller_keywords(cfg.controller, dt))
        cases = make_cases(plant, get_solver(solver).default_params(), scenarios=("none",),
                           trajectories=("step",), seeds=seeds, gains=ctl.gains,
                           predictor=ctl.predictor_params)
        # rows (with/without the sine, frequency, seed), the seed fastest
        cases = jax.tree.map(lambda x: np.asarray(x)[np.tile(np.arange(n_s), 2 * n)], cases)
        probe = np.stack([np.repeat(np.r_[np.full(n, amp), np.zeros(n)], n_s),
                          np.repeat(np.r_[freqs, freqs], n_s)], axis=1)
        cases = cases._replace(probe=probe.astype(np.asarray(cases.distance).dtype))
        m = run_batch(spec, cases, chunk_size=chunk_size)
        s = np.asarray(m.probe_dft, np.float64).reshape(2, n, n_s, 4)
        Ts = response_from_sums(s[0], s[1], np.asarray(freqs)[:, None], dt)   # (F, seeds)
        T = Ts.mean(axis=1)
        res = bandwidth_from_response(freqs, T)
        per_seed = [bandwidth_from_response(freqs, Ts[:, i])["bandwidth_hz"]
                    for i in range(n_s)]
        ci = None
        if n_s >= 2:
            d = describe(per_seed)
            ci = {k: d[k] for k in ("n", "mean", "ci_low", "ci_high")}
        res.update(freq_hz=freqs, T_re=T.real.tolist(), T_im=T.imag.tolist(),
                   gain_db=(20 * np.log10(np.abs(T))).tolist(),
                   phase_deg=_phase_deg(T).tolist(), bandwidth_hz_seeds=per_seed,
                   bandwidth_ci=ci,
                   saturated_runs=int(np.sum(np.asarray(m.saturated_steps)[:n * n_s] > 0)))
        out[joint.name] = res
    out["_meta"] = dict(amplitude_deg=amplitude_deg, duration_s=duration_s, settle_s=settle_s,
                        seeds=list(seeds), solver=solver, ik_rate_hz=ik_rate_hz,
                        control_rate_hz=cfg.hardware.control_rate_hz,
                        backlash_deg=float(cfg.hardware.gearhead.backlash_deg))
    return out


#: the shipped designs: report label → config name (configs/gimbal/)
DESIGNS = {"paper design": "two_axis", "stabilised design": "two_axis_stabilised"}


def measure_designs(freqs=FREQUENCIES_HZ, solver: str = "hybrid", seeds=(0,),
                    fine_points: int = 200, amplitudes=None, chunk_size=None) -> dict:
    """Both shipped designs: {label: {"measured": measure_tracking (at AMPLITUDES_DEG),
    "linear": linear_tracking on freqs, "linear_fine": linear_tracking on ``fine_points``
    log-spaced frequencies from 0.5 Hz to 0.98 Nyquist (the figure's curve),
    "wall_s"}} — the argument of :func:`bandwidth_section` and :func:`bandwidth_figure`."""
    import time

    from ..base import shipped_path
    from ..config import load_config

    amplitudes = dict(AMPLITUDES_DEG, **(amplitudes or {}))
    out = {}
    for label, name in DESIGNS.items():
        t0 = time.perf_counter()
        cfg = load_config(shipped_path("configs", "gimbal", f"{name}.yaml"))
        pose = step_pose(cfg)
        fine = np.geomspace(0.5, 0.98 * 0.5 * cfg.hardware.control_rate_hz, fine_points)
        out[label] = {"measured": measure_tracking(cfg, freqs, amplitudes[label], seeds, solver,
                                                   chunk_size=chunk_size),
                      "linear": linear_tracking(cfg, freqs, pose),
                      "linear_fine": linear_tracking(cfg, fine, pose),
                      "wall_s": time.perf_counter() - t0}
    return out


def isolation_beside_designs(iso: dict) -> dict:
    """{label: isolation_beside_linear} for {label: measure_isolation} of the shipped
    designs (labels of :data:`DESIGNS`)."""
    from ..base import shipped_path
    from ..config import load_config

    return {label: isolation_beside_linear(r, load_config(shipped_path(
        "configs", "gimbal", f"{DESIGNS[label]}.yaml"))) for label, r in iso.items()}


def _phase_deg(T):
    """∠T unwrapped from the lowest frequency, deg, starting in (−180, 180]."""
    ph = np.degrees(np.unwrap(np.angle(np.asarray(T, complex))))
    return ph - 360.0 * np.round(ph[0] / 360.0)


def linear_tracking(cfg, freqs=FREQUENCIES_HZ, pose=None) -> dict:
    """B3: linearise's model of a config at ``pose`` (default :func:`step_pose`), per joint
    {"freq_hz", "T_re", "T_im", "gain_db", "phase_deg", "bandwidth_hz" (linearise's
    printed figure, closed_loop_bandwidth), "grid_bandwidth_hz" (B2 on ``freqs``),
    "dc_gain", "peak_gain_db"}, plus "_meta" (pose)."""
    from ..cli.linearise import closed_loop_bandwidth, linear_models, loop_response

    pose = step_pose(cfg) if pose is None else np.asarray(pose, np.float64)
    models = linear_models(cfg, pose)
    dt = models["dt"]
    f = np.asarray(freqs, float)
    out = {}
    for joint, jm in zip(cfg.gimbal.joints, models["joints"]):
        r = jm["u_r"]
        # T = C_q (zI − Φ)⁻¹ Γ_r + D_qr: linearise's L = −(C (zI − A)⁻¹ B + D), negated
        T = -loop_response(jm["Phi"], jm["Gamma"][:, r:r + 1], jm["C"][:1], jm["D"][:1, r:r + 1],
                           f, dt)
        bw = closed_loop_bandwidth(jm, dt)
        grid = bandwidth_from_response(f, T, bw["dc_gain"])
        out[joint.name] = dict(freq_hz=f.tolist(), T_re=T.real.tolist(), T_im=T.imag.tolist(),
                               gain_db=(20 * np.log10(np.abs(T))).tolist(),
                               phase_deg=_phase_deg(T).tolist(),
                               bandwidth_hz=float(bw["bandwidth_hz"]),
                               grid_bandwidth_hz=grid["bandwidth_hz"],
                               dc_gain=float(bw["dc_gain"]),
                               peak_gain_db=float(bw["peak_gain_db"]))
    out["_meta"] = dict(pose_deg=np.degrees(pose).tolist(), dt_s=dt, kind=models["kind"])
    return out


def linear_sensitivity(lin: dict) -> dict:
    """B4 from :func:`linear_tracking`: {joint: (F,) dB of |1 − T|}."""
    return {k: (20 * np.log10(np.abs(1.0 - (np.asarray(v["T_re"]) + 1j * np.asarray(v["T_im"])))
                              )).tolist()
            for k, v in lin.items() if not k.startswith("_")}


def isolation_beside_linear(iso: dict, cfg, pose=None) -> dict:
    """The linear loop's B4 at an isolation sweep's frequencies (iso: analysis/isolation.
    measure_isolation of ``cfg``): {"freq_hz", "sensitivity_db": {joint: (F,)}}."""
    lin = linear_tracking(cfg, iso["freq_hz"], pose)
    return {"freq_hz": list(iso["freq_hz"]), "sensitivity_db": linear_sensitivity(lin)}


# ------------------------------------------------------------------ reporting

def _joints(d: dict):
    return [k for k in d if not k.startswith("_")]


def _fmt(x, fmt=".3g"):
    return "—" if x is None or not math.isfinite(x) else format(x, fmt)


def bandwidth_table(results: dict) -> list[str]:
    """Markdown: per design and joint the measured −3 dB bandwidth (B1/B2), the linear
    model's on the same grid and linearise's own figure (B3), and the peaks.
    results: {design label: {"measured": measure_tracking, "linear": linear_tracking}}."""
    md = ["| design | joint | measured BW (Hz) | linear BW, same grid (Hz) | linear BW, "
          "linearise (Hz) | measured / linear | measured peak (dB) | linear peak (dB) |",
          "|---|---|---:|---:|---:|---:|---:|---:|"]
    for label, r in results.items():
        meas, lin = r["measured"], r["linear"]
        for joint in _joints(meas):
            m, li = meas[joint], lin[joint]
            ratio = m["bandwidth_hz"] / li["bandwidth_hz"]
            ci = m.get("bandwidth_ci")
            cell = _fmt(m["bandwidth_hz"], "#.3g")
            if ci and math.isfinite(ci["ci_low"]):
                cell += (f" [{_fmt(ci['ci_low'], '#.3g')}, {_fmt(ci['ci_high'], '#.3g')}] "
                         f"(n {ci['n']})")
            md.append(f"| {label} | {joint} | {cell} | "
                      f"{_fmt(li['grid_bandwidth_hz'])} | {_fmt(li['bandwidth_hz'])} | "
                      f"{_fmt(ratio, '.2f')} | {_fmt(m['peak_gain_db'], '.1f')} | "
                      f"{_fmt(li['peak_gain_db'], '.1f')} |")
    return md


def response_table(results: dict) -> list[str]:
    """Markdown: per design, |T| (dB) and ∠T (deg) measured and linear at each frequency,
    one column pair per joint."""
    md = []
    for label, r in results.items():
        meas, lin = r["measured"], r["linear"]
        joints = _joints(meas)
        md += [f"**{label}** (sine {meas['_meta']['amplitude_deg']:g}° on q_r)", "",
               "| f (Hz) | " + " | ".join(f"{j} measured |T| dB (∠°) | {j} linear |T| dB (∠°)"
                                         for j in joints) + " |",
               "|---:|" + "---:|---:|" * len(joints)]
        for i, f in enumerate(meas[joints[0]]["freq_hz"]):
            cells = []
            for j in joints:
                m, li = meas[j], lin[j]
                cells += [f"{m['gain_db'][i]:.2f} ({m['phase_deg'][i]:.0f})",
                          f"{li['gain_db'][i]:.2f} ({li['phase_deg'][i]:.0f})"]
            md.append(f"| {f:g} | " + " | ".join(cells) + " |")
        md.append("")
    return md


def isolation_linear_table(iso: dict, beside: dict) -> list[str]:
    """Markdown: the measured isolation (dB, {label: measure_isolation}) beside B4 per joint
    ({label: isolation_beside_linear})."""
    labels = list(iso)
    head, rule = "| f (Hz) |", "|---:|"
    for lab in labels:
        head += f" {lab} measured (dB) |"
        rule += "---:|"
        for j in beside[lab]["sensitivity_db"]:
            head += f" {lab} linear |1 − T| {j} (dB) |"
            rule += "---:|"
    md = [head, rule]
    for i, f in enumerate(iso[labels[0]]["freq_hz"]):
        row = f"| {f:g} |"
        for lab in labels:
            r = iso[lab]
            row += f" {'≤ ' if r['bound'][i] else ''}{r['iso_db'][i]:.1f} |"
            for v in beside[lab]["sensitivity_db"].values():
                row += f" {v[i]:.1f} |"
        md.append(row)
    return md


def bandwidth_figure(results: dict, path: str, iso: dict | None = None,
                     beside: dict | None = None) -> str:
    """PNG: per joint |T| measured (points) and linear (a fine curve of linearise's model)
    for both designs; with ``iso``/``beside`` a last panel, the isolation measured (points)
    and B4 (lines).  Returns the file's name."""
    import os

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(results)
    joints = _joints(results[labels[0]]["measured"])
    n = len(joints) + (1 if iso else 0)
    fig, axes = plt.subplots(1, n, figsize=(5.0 * n, 4.0), squeeze=False)
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    for k, joint in enumerate(joints):
        ax = axes[0, k]
        for c, lab in zip(colours, labels):
            m, fine = results[lab]["measured"][joint], results[lab].get("linear_fine", {})
            lin = fine.get(joint, results[lab]["linear"][joint])
            ax.semilogx(lin["freq_hz"], lin["gain_db"], "-", color=c, lw=1.0,
                        label=f"{lab}: linear")
            ax.semilogx(m["freq_hz"], m["gain_db"], "o", color=c, ms=4,
                        label=f"{lab}: measured")
            if math.isfinite(m["bandwidth_hz"]):
                ax.axvline(m["bandwidth_hz"], color=c, lw=0.6, ls="--")
        ax.axhline(DB3, color="0.5", lw=0.6)
        ax.set_title(f"{joint}: closed-loop q_r → q", fontsize=9)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("|T| (dB)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    if iso:
        ax = axes[0, -1]
        for c, lab in zip(colours, iso):
            r = iso[lab]
            fi, vi = np.asarray(r["freq_hz"]), np.asarray(r["iso_db"])
            b = np.asarray(r["bound"], bool)
            ax.semilogx(fi[~b], vi[~b], "o", color=c, ms=4, label=f"{lab}: measured")
            if b.any():
                ax.semilogx(fi[b], vi[b], "v", color=c, ms=5,
                            label=f"{lab}: measured, a bound (≤)")
            for ls, (j, v) in zip(("-", ":", "-."), beside[lab]["sensitivity_db"].items()):
                ax.semilogx(beside[lab]["freq_hz"], v, ls, color=c, lw=1.0,
                            label=f"{lab}: linear |1 − T| {j}")
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_title("base-motion isolation and the linear sensitivity", fontsize=9)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("dB")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return os.path.basename(path)


def bandwidth_section(results: dict, figure: str | None = None, iso: dict | None = None,
                      beside: dict | None = None, heading: str = "###") -> list[str]:
    """Markdown section for a report: what was measured (B1–B4), the bandwidth table,
    the response tables, the isolation beside B4 (when given) and the figure's link.
    results: {design label: {"measured": measure_tracking, "linear": linear_tracking}}."""
    meta = next(iter(results.values()))["measured"]["_meta"]
    md = [f"{heading} Closed-loop tracking bandwidth: measured and linear", "",
          "A sine on one joint's reference angle q_r (its rate and acceleration feed-forward "
          "untouched) through the nonlinear simulator, each design's own config, "
          f"{meta['solver']} IK at {meta['ik_rate_hz']:g} Hz, the step trajectory's fixed "
          f"target; lock-in sums over [{meta['settle_s']:g}, {meta['duration_s']:g}) s of "
          "the sine and of the true load angle, less the same seed's run without the sine: "
          "T = e^(−jωΔt)(Q_A − Q_0)/D (analysis/bandwidth.py, B1).  Bandwidth: the first "
          "−3 dB crossing below the gain at the lowest frequency, interpolated in "
          "(log f, dB) (B2).  Linear: gimbal-jax linearise's model at the pose held "
          "(C_q (zI − Φ)⁻¹ Γ_r; its bandwidth as linearise prints it, and by B2 on the "
          f"measured grid) (B3).  Measured: B2 of T averaged over {len(meta['seeds'])} "
          "seed(s) (distinct replicates: initial joint error, gear-gap position, noise "
          "draws), with the 95 % CI of the mean of the seeds' own bandwidths "
          "(experiments/stats.describe) where there are two or more.", ""]
    md += bandwidth_table(results)
    notes = []
    for label, r in results.items():
        m = r["measured"]
        sat = {j: m[j]["saturated_runs"] for j in _joints(m) if m[j]["saturated_runs"]}
        if sat:
            notes.append(f"{label}: the voltage saturated in "
                         + ", ".join(f"{n} {j} runs" for j, n in sat.items())
                         + " (the sine's amplitude "
                         f"{m['_meta']['amplitude_deg']:g}° at its highest frequencies)")
    for label, r in results.items():
        m = r["measured"]["_meta"]
        if m.get("backlash_deg", 0.0) > 0:
            notes.append(f"{label}: its gear has {m['backlash_deg']:g}° of backlash, which the "
                         "linear model leaves out (teeth in contact): the measured curve depends "
                         f"on the sine's amplitude ({m['amplitude_deg']:g}° here); a sine "
                         "inside the free play leaves the load where it is.")
    md += [""] + ([" ".join(notes), ""] if notes else [])
    md += response_table(results)
    if iso:
        md += [f"{heading} Base-motion isolation beside the linear model", "",
               "The linear model has no base-motion input (its inputs: load torque, gyro "
               "and encoder noise, the reference).  Beside the measured isolation "
               "(analysis/isolation.py, I1) stands the linear loop's sensitivity |1 − T| "
               "per joint (B4): the LOS error per unit base angle of a loop whose reference "
               "carries the exact counter-rotation at once, without rate feed-forward, the "
               "IK's sampling or the base's torque on the payload.  A reference curve, not "
               "a bound: the gyro, the inertial hold and the payload's inertia move the "
               "measured curve either way from it.", ""]
        md += isolation_linear_table(iso, beside) + [""]
    if figure:
        md += [f"![tracking response and isolation, measured and linear]({figure})", ""]
    return md
