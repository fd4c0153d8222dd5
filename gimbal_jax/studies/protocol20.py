"""The study's experimental protocol, in the simulator and over the hardware loop
(issue 29, claim 8).

The paper (§2, "experimental protocol"): targets "moving up to 20 deg/s" and "small,
calibrated impulses applied to the gimbal structure", joint angles measured by the
encoders at 1 kHz; on its rig the hybrid tracked with a "mean error of 0.10 degrees,
SD=0.04 degrees", "slightly higher than in the simulations" (§3; 0.05° in simulation,
§4).  Here the protocol is the ``moving20`` triangle (±60° at 20 °/s) with the S3
impulse (0.10 N·m on every joint in [2, 2.1) s, paper Table 2), 8 s runs, IK at 50 Hz:

* in the simulator: ``sweeps/protocol_20dps.yaml`` (``gimbal-jax sweep``), hybrid, S3 and
  none for reference;
* over the hardware loop: :func:`run_hil_protocol` — the exported hybrid (``gimbal-jax
  export``) in the host loop (hil/host.py) over the in-process loopback link (deterministic,
  on a simulated clock) to the virtual device, whose plant twin plays the same S3 law
  (twin/gimbal.py, components/disturbances.py).  The virtual device is our own NumPy
  twin of the gimbal, not the paper's rig: what it measures is the hardware *path*
  (protocol, planner, setpoint extrapolation, the device's controller and encoders),
  not unmodelled hardware.

Each seed is one replicate as in a sweep (components/replicates.py): the trajectory's
phase and the gearhead's backlash gap at power-up come from the seed, so the hardware
loop's run i pairs with the simulator's run i.

:func:`claim_rows` sets the paper's figures beside ours by the report's one verdict rule
(experiments/verdicts.py); :func:`section` writes the markdown.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from typing import Iterable, Sequence

import numpy as np

from ..experiments import stats, verdicts
from ..experiments.spread import sd_interval as _spread_sd

__all__ = ["PAPER_MEAN_DEG", "PAPER_SD_DEG", "PAPER_SIM_DEG", "SPEC",
           "claim_rows", "run_hil_protocol", "sd_interval", "section"]

#: the paper's hardware figures (§3): mean tracking error and its SD (deg), and the
#: hybrid's simulation figure it is compared with (§4)
PAPER_MEAN_DEG, PAPER_SD_DEG, PAPER_SIM_DEG = 0.10, 0.04, 0.05
#: the sweep of the protocol in the simulator (repository-relative)
SPEC = "sweeps/protocol_20dps.yaml"
SCENARIO, TRAJECTORY, SOLVER = "S3", "moving20", "hybrid"
#: the metric the paper's figure is read against: its rig measured "the actual joint
#: angles using the encoders" (§2), so the encoder-seen LOS error; the payload's true
#: LOS error (``los_error_deg``) is shown beside it
METRIC = "encoder_los_error_deg"
RESULTS = "results.json"

QUOTE = ("targets moving up to 20 deg/s and small, calibrated impulses applied to the gimbal "
         "structure; the hybrid's tracking error \"slightly higher than in the simulations "
         "(mean error of 0.10 degrees, SD=0.04 degrees)\"")


# --------------------------------------------------------------------------- hardware loop

def _seed_list(seeds) -> list[int]:
    if isinstance(seeds, (int, np.integer)):
        if seeds < 1:
            raise ValueError(f"seeds {seeds}: expected at least 1")
        return list(range(int(seeds)))
    out = [int(s) for s in seeds]
    if not out or len(set(out)) != len(out) or min(out) < 0:
        raise ValueError(f"seeds {seeds!r}: expected distinct seeds >= 0")
    return out


def _export(config: str, out: str) -> None:
    """The hybrid with its default parameters through ``gimbal-jax export`` (its own
    process: the export runs float64, the caller's JAX keeps its settings)."""
    cmd = [sys.executable, "-m", "gimbal_jax.cli.main", "export", "--config", config,
           "--out", out, "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or not os.path.isfile(out):
        tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["no output"]
        raise RuntimeError(f"gimbal-jax export failed (exit {r.returncode}): {tail[0]}")


def _tracking_start(log_path: str) -> float | None:
    from ..hil.log import read_log

    for r in read_log(log_path):
        if isinstance(r, dict) and r.get("type") == "event" and r.get("kind") == "tracking_start":
            return float(r["t_dev"])
    return None


def run_hil_protocol(out_dir: str, *, seeds, duration_s: float = 8.0, config: str | None = None,
                     scenario: str = SCENARIO, trajectory: str = TRAJECTORY,
                     solver_path: str | None = None, ik_rate_hz: float = 50.0,
                     progress=None) -> list[dict]:
    """The protocol over the hardware loop on the virtual device, one run per seed.

    Args:
      out_dir: folder for the exported solver (``solver.npz``, unless ``solver_path``),
        one JSON-lines log per run (``hil_<scenario>_seed<k>.log``, readable by
        ``gimbal-jax hil-report``) and ``results.json`` (written atomically).
      seeds: a count N (seeds 0 … N−1, as a sweep's) or the seeds themselves.
      duration_s: s of tracking (device time) per run.
      config: gimbal config YAML (default configs/gimbal/two_axis.yaml).
      scenario: the disturbance the device's plant twin plays (none, S1, S2, S3).
      trajectory: a trajectory name (components/trajectories.py).
      solver_path: an exported artifact to use instead of exporting one.
      progress: optional ``callable(str)`` for one line per run.

    Returns one row per seed, with the simulator's metric names where they mean the
    same: ``los_error_deg`` (mean over the tracking of the payload's true LOS error,
    deg, from the twin's load angles), ``encoder_los_error_deg`` (the host's, from the
    device-reported encoder angles), ``los_error_sd_deg``, ``los_error_p95_deg``,
    ``los_error_max_deg`` (payload), ``encoder_los_error_sd_deg``; and the run's
    ``phase_s``, ``t0_dev_s`` (device time tracking started), ``wall_s``, ``stopped``.
    A run that fails keeps its row with NaN metrics and ``stopped`` saying why.
    """
    from ..cli.common import default_config_path
    from ..components import trajectories as _traj
    from ..components.plant_arrays import encoder_decoding
    from ..components.replicates import initial_conditions
    from ..config import load_config
    from ..hil.device import Firmware
    from ..hil.host import HilOptions, run_hil
    from ..hil.loopback import LoopbackLink
    from ..hil.planner import Planner
    from ..runtime import load_solver
    from ..runtime.kinematics import pointing_error
    from ..twin.gimbal import PlantTwin, controller_gains
    from ..experiments.store import atomic_write_json

    seed_list = _seed_list(seeds)
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
            and duration_s > 0):
        raise ValueError(f"duration_s {duration_s!r}: expected a positive number")
    traj = _traj.trajectory_index(trajectory)
    config = os.path.abspath(config or default_config_path())
    cfg = load_config(config)
    PlantTwin(cfg, scenario=scenario)         # refuses an unknown scenario before any work
    os.makedirs(out_dir, exist_ok=True)
    t_start = time.perf_counter()
    if solver_path is None:
        solver_path = os.path.join(out_dir, "solver.npz")
        _export(config, solver_path)
    export_s = time.perf_counter() - t_start
    solver = load_solver(solver_path)
    kind, gains = controller_gains(cfg)
    gains_sent = {k: [float(x) for x in v] for k, v in gains.items()}
    dt = 1.0 / float(cfg.hardware.control_rate_hz)
    decoding = encoder_decoding(cfg)
    rows = []

    class _Recorded(PlantTwin):
        """The plant twin, its load angle (payload) kept after every step."""

        def step(self, voltage, dt_):
            super().step(voltage, dt_)
            self.trace.append((self.steps, self.state.q.copy()))

    for seed in seed_list:
        c0 = time.perf_counter()
        plant = _Recorded(cfg, seed=seed, scenario=scenario, scenario_seed=seed)
        plant.trace = []
        p = plant.params
        # the replicate's draws (as a sweep's run of this seed): phase and backlash gap
        ic = initial_conditions(np.uint32(seed), plant.n, _traj.PERIODS_S[traj],
                                p["backlash_width"], dtype=np.float32, xp=np)
        phase = float(ic.phase_s)
        planner = Planner(solver, traj, ik_rate_hz, 3.0, 1e-4, phase_s=phase)
        q0 = np.clip(planner.ik(0.0, np.zeros(plant.n)), planner.lo, planner.hi)
        # powered up at the start pose (homing is then short), the gearhead at the gap
        plant.state = plant.state._replace(
            q=q0.copy(), theta=p["gear_ratio"] * (q0 + np.asarray(ic.gap_rad, float)))
        fw = Firmware(plant, dt=dt, gains=gains, controller=kind, boot_seed=seed)
        log = os.path.join(out_dir, f"hil_{scenario}_seed{seed}.log")
        if os.path.exists(log):
            os.remove(log)                   # the log is append-only: one run per file
        opts = HilOptions(port="loopback", trajectory=trajectory, duration_s=float(duration_s),
                          ik_rate_hz=ik_rate_hz, log_path=log, controller=kind,
                          gains=gains_sent, phase_s=phase, scenario=scenario,
                          scenario_seed=seed)
        header = {"config": config, "solver": os.path.abspath(solver_path),
                  "solver_name": solver.name,
                  "controller": {"kind": kind, "gains": gains_sent, "sent": True},
                  "protocol_seed": seed,
                  "initial_backlash_gap_rad": [float(g) for g in ic.gap_rad]}
        summary, error = run_hil(opts, solver, decoding, header, link=LoopbackLink(opts, fw))
        t0 = _tracking_start(log)
        row = {"solver": SOLVER, "scenario": scenario, "trajectory": trajectory, "seed": seed,
               "path": "hardware loop (virtual device, loopback)", "phase_s": phase,
               "t0_dev_s": t0, "stopped": summary["stopped"],
               "log": os.path.basename(log)}
        true_err = []
        if t0 is not None:
            for k, q in plant.trace:
                t = round(k * dt - t0, 9)
                if 0.0 <= t <= duration_s:
                    true_err.append(math.degrees(pointing_error(solver.chain, q,
                                                                planner.target(t))))
        enc = np.asarray(_host_errors(log), float)
        ok = error is None and len(true_err) > 0 and enc.size > 0
        e = np.asarray(true_err, float) if ok else np.full(1, np.nan)
        enc = enc if ok else np.full(1, np.nan)
        row.update(los_error_deg=float(e.mean()), los_error_sd_deg=float(e.std()),
                   los_error_p95_deg=float(np.percentile(e, 95)),
                   los_error_max_deg=float(e.max()), encoder_los_error_deg=float(enc.mean()),
                   encoder_los_error_sd_deg=float(enc.std()),
                   tracking_samples=int(summary["tracking_samples"]),
                   wall_s=time.perf_counter() - c0)
        if scenario == "S3" and t0 is not None:
            from ..components.disturbances import S3_START_S
            row["impulse_t_traj_s"] = round(S3_START_S - t0, 6)
        rows.append(row)
        if progress:
            progress(f"hil {scenario} seed {seed}: {row['encoder_los_error_deg']:.4f} deg "
                     f"(encoder), {row['los_error_deg']:.4f} deg (payload), "
                     f"{row['wall_s']:.1f} s")
    atomic_write_json(os.path.join(out_dir, RESULTS),
                      {"rows": rows, "config": config, "solver": os.path.abspath(solver_path),
                       "scenario": scenario, "trajectory": trajectory,
                       "duration_s": float(duration_s), "seeds": seed_list,
                       "export_s": export_s, "wall_s": time.perf_counter() - t_start})
    return rows


def _host_errors(log_path: str) -> list[float]:
    """The host's scored LOS errors (deg, encoder angles) of the run in ``log_path``."""
    from ..hil.report import build_report

    rep, _ = build_report(log_path, simulate=False)
    return rep["trace"]["err_deg"]


def load_hil_results(out_dir: str) -> dict:
    """``results.json`` of :func:`run_hil_protocol` (rows, cost)."""
    with open(os.path.join(out_dir, RESULTS)) as fh:
        return json.load(fh)


# --------------------------------------------------------------------------- SD interval

def sd_interval(x, ci: float = 0.95) -> dict:
    """The run-to-run SD with its interval: experiments/spread.sd_interval (Bonett 2006,
    the claims table's one SD method), its ``sd`` also under ``mean`` for _fmt_ci."""
    d = dict(_spread_sd(x, ci))
    d["mean"] = d["sd"]
    return d


def _select(rows: Iterable[dict], scenario: str) -> dict[int, dict]:
    """{seed: row} of the hybrid on moving20 under ``scenario``."""
    out = {}
    for r in rows:
        if (r.get("solver") == SOLVER and r.get("trajectory") == TRAJECTORY
                and r.get("scenario") == scenario):
            out[int(r["seed"])] = r
    return out


def _values(sel: dict[int, dict], metric: str) -> np.ndarray:
    return np.asarray([float(sel[k].get(metric, math.nan)) for k in sorted(sel)], float)


def _fmt_ci(d: dict, unit: str = "°", f: str = ".3f") -> str:
    if d.get("n", 0) == 0:
        return "no runs"
    m = d.get("mean", math.nan)
    lo, hi = d.get("ci_low", math.nan), d.get("ci_high", math.nan)
    ci = (f" [{lo:{f}}, {hi:{f}}]" if all(map(math.isfinite, (lo, hi)))
          else " (no interval)")
    return f"{m:{f}}{unit}{ci} (n = {d['n']})"


def _fmt_rc(rc: dict) -> str:
    est, lo, hi = (100 * rc.get(k, math.nan) for k in ("estimate", "ci_low", "ci_high"))
    if not math.isfinite(est):
        return "no pairs"
    ci = f" [{lo:+.1f}, {hi:+.1f}] %" if math.isfinite(lo) and math.isfinite(hi) else \
        " (no interval)"
    return f"{est:+.1f} %{ci} (n = {rc.get('n_pairs', 0)} pairs)"


def _paired(sim: dict[int, dict], hil: dict[int, dict], metric: str):
    keys = sorted(set(sim) & set(hil))
    return (np.asarray([float(sim[k].get(metric, math.nan)) for k in keys], float),
            np.asarray([float(hil[k].get(metric, math.nan)) for k in keys], float))


def figures(sim_rows: Sequence[dict], hil_rows: Sequence[dict]) -> dict:
    """The protocol's figures: ``describe`` of each path's S3 (and none) runs on the
    encoder and payload metrics, the SD intervals, and the paired relative change of
    the hardware loop against the simulator (by seed)."""
    sim, hil = _select(sim_rows, SCENARIO), _select(hil_rows, SCENARIO)
    sim0, hil0 = _select(sim_rows, "none"), _select(hil_rows, "none")
    out = {"n_sim": len(sim), "n_hil": len(hil)}
    for name, sel in (("sim", sim), ("hil", hil), ("sim_none", sim0), ("hil_none", hil0)):
        for metric in (METRIC, "los_error_deg"):
            out[f"{name}:{metric}"] = stats.describe(_values(sel, metric))
    out["sd_sim"] = sd_interval(_values(sim, METRIC))
    out["sd_hil"] = sd_interval(_values(hil, METRIC))
    out["sd_within_hil"] = stats.describe(_values(hil, "encoder_los_error_sd_deg"))
    x, y = _paired(sim, hil, METRIC)
    out["hil_vs_sim"] = stats.relative_change_resolved(x, y)
    x, y = _paired(sim, hil, "los_error_deg")
    out["hil_vs_sim_payload"] = stats.relative_change_resolved(x, y)
    return out


def claim_rows(sim_rows: Sequence[dict], hil_rows: Sequence[dict]) -> list[dict]:
    """Claims-registry rows (verdicts.claim) of the protocol: ``hardware_protocol_sim``
    (the paper's 0.10° against the simulator's runs of the protocol),
    ``hardware_protocol_hil`` (against the hardware loop's), ``hardware_protocol_sd`` (the
    SD 0.04° against the Bonett interval of the SD over the hardware loop's runs),
    ``hardware_protocol_sd_within`` (the same 0.04° read as the spread of the error
    samples within a run: the mean within-run SD over runs) and
    ``hardware_protocol_hil_vs_sim`` (hardware loop against simulator, paired by seed:
    the paper's "slightly higher than in the simulations").  All on the encoder-seen
    LOS error (the paper's rig measured the encoders)."""
    f = figures(sim_rows, hil_rows)
    setting = ("hybrid, S3 impulse (0.10 N·m, [2, 2.1) s), moving20 (20 °/s triangle), "
               "paper design (two_axis.yaml), 8 s, IK 50 Hz, encoder LOS error")
    d_sim, d_hil = f[f"sim:{METRIC}"], f[f"hil:{METRIC}"]
    sd, sdw, rc = f["sd_hil"], f["sd_within_hil"], f["hil_vs_sim"]
    mean_txt = f"{PAPER_MEAN_DEG:.2f}° mean (hardware)"
    rows = [
        verdicts.claim("hardware_protocol_sim", QUOTE, f"{setting}; simulator "
                       f"({SPEC})", mean_txt, _fmt_ci(d_sim),
                       verdicts.absolute(PAPER_MEAN_DEG, d_sim)),
        verdicts.claim("hardware_protocol_hil", QUOTE, f"{setting}; hardware loop "
                       "(gimbal-jax hil over the loopback link to the virtual device: our "
                       "plant twin, not the paper's rig)", mean_txt, _fmt_ci(d_hil),
                       verdicts.absolute(PAPER_MEAN_DEG, d_hil)),
        verdicts.claim("hardware_protocol_sd", QUOTE, f"{setting}; hardware loop; SD of the "
                       "per-run mean over runs, Bonett interval", f"SD {PAPER_SD_DEG:.2f}°",
                       _fmt_ci(sd) + " (run-to-run SD)" if sd["n"] else "no runs",
                       verdicts.absolute(PAPER_SD_DEG, sd) if sd["n"] >= 2
                       else verdicts.not_testable("runs") if sd["n"] else
                       verdicts.not_tested("no runs")),
        verdicts.claim("hardware_protocol_sd_within", QUOTE, f"{setting}; hardware loop; SD "
                       "of the error samples within a run, mean over runs",
                       f"SD {PAPER_SD_DEG:.2f}°", _fmt_ci(sdw) + " (within-run SD)",
                       verdicts.absolute(PAPER_SD_DEG, sdw)),
        verdicts.claim("hardware_protocol_hil_vs_sim", QUOTE, f"{setting}; hardware loop "
                       "against the simulator, paired by seed (relative change)",
                       f"{100 * (PAPER_MEAN_DEG / PAPER_SIM_DEG - 1):+.0f} % (higher on "
                       f"hardware: {PAPER_MEAN_DEG:.2f}° vs {PAPER_SIM_DEG:.2f}° in "
                       "simulation)", _fmt_rc(rc),
                       verdicts.relative(100 * (PAPER_MEAN_DEG / PAPER_SIM_DEG - 1), rc)),
    ]
    return rows


def section(sim_rows: Sequence[dict], hil_rows: Sequence[dict], *, sim_wall_s=None,
            hil_wall_s=None) -> list[str]:
    """Markdown lines: the protocol, a table of both paths (S3 and none), the claims
    rows' verdicts in words, and the cost (runs, wall time s when given)."""
    f = figures(sim_rows, hil_rows)
    rows = claim_rows(sim_rows, hil_rows)
    hil = _select(hil_rows, SCENARIO)
    L = ["## The experimental protocol: 20 °/s targets and calibrated impulses\n",
         "The paper's rig tracked targets moving at up to 20 °/s while small calibrated "
         "impulses were applied to its structure, measuring the joint angles with the "
         "encoders at 1 kHz.  Here: the hybrid on the `moving20` triangle (±60° at 20 °/s) "
         "with the S3 impulse (0.10 N·m on each joint for 0.1 s), 8 s runs, in the "
         f"simulator (`{SPEC}`) and over the hardware loop (`gimbal-jax hil`'s host loop, "
         "the exported hybrid, over an in-process link to the virtual device).  **The "
         "virtual device is our own NumPy twin of the gimbal, not the paper's rig**: the "
         "hardware-loop figures measure the hardware *path* (protocol, setpoints with rate "
         "feed-forward extrapolated by the device, its controller and encoders) on the "
         "twin's friction and backlash, not what a real rig adds beyond the twin (the "
         "paper's \"unmodeled dynamics\", sensor noise).  Each seed is one replicate: the "
         "trajectory's phase and the backlash gap come from it, so run i of each path "
         "pairs by seed.  The two paths also differ by design between IK updates: the "
         "sweep holds each 50 Hz IK result (`simulation.prediction: none`, the paper's "
         "protocol), the hardware loop sends each setpoint with its rate, which the device "
         "extrapolates (docs/protocol.md); `gimbal-jax hil-report` lists every difference.\n"]
    if hil:
        t_imp = [r.get("impulse_t_traj_s") for r in hil.values()
                 if r.get("impulse_t_traj_s") is not None]
        if t_imp:
            when = (f"{min(t_imp):.3f} s" if max(t_imp) - min(t_imp) < 5e-4 else
                    f"{min(t_imp):.3f}–{max(t_imp):.3f} s")
            L.append(f"The device plays the impulse on its own clock from power-up, so it "
                     f"falls at trajectory time {when} on the "
                     f"hardware loop (tracking starts after the handshake, homing and "
                     f"settling), at run time 2.0 s in the simulator.\n")
    L.append("| path | scenario | runs | encoder LOS error (°), 95 % CI | payload LOS error "
             "(°), 95 % CI |")
    L.append("|---|---|---:|---|---|")
    for name, label in (("sim", "simulator"), ("hil", "hardware loop")):
        for sc, key in ((SCENARIO, name), ("none", f"{name}_none")):
            d, dp = f[f"{key}:{METRIC}"], f[f"{key}:los_error_deg"]
            if d["n"] == 0:
                continue
            L.append(f"| {label} | {sc} | {d['n']} | {_fmt_ci(d, '', '.4f')} | "
                     f"{_fmt_ci(dp, '', '.4f')} |")
    L.append("")
    L.append("| claim | paper | ours | verdict |\n|---|---|---|---|")
    for r in rows:
        L.append(f"| {r['id']} | {r['paper']} | {r['ours']} | {r['verdict']} |")
    L.append("")
    d_sim, d_hil, rc = f[f"sim:{METRIC}"], f[f"hil:{METRIC}"], f["hil_vs_sim"]
    words = []
    for label, d, r in (("the simulator", d_sim, rows[0]), ("the hardware loop", d_hil,
                                                            rows[1])):
        if d["n"]:
            words.append(f"on {label} the hybrid's mean encoder LOS error is "
                         f"{_fmt_ci(d)}: the paper's {PAPER_MEAN_DEG:.2f}° {r['verdict']}")
    if words:
        L.append("In words: " + "; ".join(words) + ".  " + (
            f"Hardware loop against simulator, paired by seed: {_fmt_rc(rc)} "
            f"({rows[4]['verdict']}; the paper: higher on hardware).  " if rc.get("n_pairs")
            else "") + f"The run-to-run SD on the hardware loop is {_fmt_ci(f['sd_hil'])} "
            f"(Bonett interval, experiments/spread.py): the paper's SD "
            f"{PAPER_SD_DEG:.2f}° {rows[2]['verdict']}; read as the spread within a run "
            f"({_fmt_ci(f['sd_within_hil'])}) it {rows[3]['verdict']}.\n")
    n_sim = len(list(r for r in sim_rows if r.get("trajectory") == TRAJECTORY))
    cost = [f"{n_sim} simulator runs" + (f" ({sim_wall_s:.0f} s wall)" if sim_wall_s else ""),
            f"{len(hil_rows)} hardware-loop runs" + (f" ({hil_wall_s:.0f} s wall, the "
                                                     f"solver's export included)"
                                                     if hil_wall_s else "")]
    L.append("Cost on this machine: " + ", ".join(cost) + ".\n")
    return L
