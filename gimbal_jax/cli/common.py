"""Shared CLI plumbing: user errors, JAX set-up, output helpers.

Every error a user can act on derives from :class:`~gimbal_jax.GimbalJaxError`, which
``cli/main.py`` catches once (one line on stderr, exit status 2); nothing here imports
JAX or the solvers, so the NumPy-only commands (``hil``, ``hil-report``,
``virtual-device``, ``report`` of a log) stay JAX-free."""
from __future__ import annotations

import json
import math
import os
import secrets
import sys

from .. import limits
# re-exported for the commands: checkout_root, default_config_path, example_targets_path,
# shipped_path
from ..base import (UserError, checkout_root, default_config_path,  # noqa: F401
                    example_targets_path, json_safe, shipped_path)


# --- sizes and output paths: checked before any work (bounds in gimbal_jax/limits.py) ---

def _num(x) -> str:
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e15:
        x = int(x)
    return f"{x}"


def check_int(flag: str, value, lo: int, hi: int, what: str = "an integer"):
    """``lo ≤ value ≤ hi`` or a one-line :class:`UserError` naming the flag and the range."""
    if value is None:
        return value
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise UserError(f"{flag} {value}: expected {what} from {_num(lo)} to {_num(hi)}")
    return value


def check_float(flag: str, value, lo: float, hi: float, *, lo_open: bool = True,
                unit: str = ""):
    """A finite ``value`` in ``(lo, hi]`` (``[lo, hi]`` with ``lo_open=False``)."""
    if value is None:
        return value
    u = f" {unit}" if unit else ""
    rng = f"{'(' if lo_open else '['}{_num(lo)}, {_num(hi)}]"
    ok = (isinstance(value, (int, float)) and math.isfinite(value)
          and (value > lo if lo_open else value >= lo) and value <= hi)
    if not ok:
        raise UserError(f"{flag} {value}: expected a finite number{u} in {rng}")
    return value


def check_seeds(flag: str, seeds: int, lo: int = 1) -> int:
    return check_int(flag, seeds, lo, limits.MAX_SEEDS, "a seed count")


def check_duration(flag: str, seconds: float) -> float:
    return check_float(flag, seconds, 0.0, limits.MAX_DURATION_S, unit="of seconds")


def check_chunk(flag: str, chunk) -> int:
    return check_int(flag, chunk, 1, limits.MAX_CHUNK, "a number of cases")


def check_ik_rate(flag: str, rate_hz: float, control_hz: float) -> int:
    """IK rate → control steps per IK refresh; the rate must divide the control rate."""
    check_float(flag, rate_hz, 0.0, control_hz, unit="of Hz")
    every = control_hz / rate_hz
    if abs(every - round(every)) > 1e-9 * max(1.0, every):
        raise UserError(f"{flag} {rate_hz}: expected a rate in Hz that divides the control "
                        f"rate {control_hz:g} Hz (e.g. {control_hz / 20:g} or {control_hz:g})")
    return int(round(every))


def check_steps(duration_s: float, control_hz: float, ik_every: int) -> int:
    """``--duration`` must be a whole number of IK periods, at least one; returns steps."""
    steps = round(duration_s * control_hz)
    period = ik_every / control_hz
    if steps < ik_every or steps % ik_every or abs(steps - duration_s * control_hz) > 1e-6:
        raise UserError(f"--duration {duration_s:g}: expected a whole number of IK periods "
                        f"({period:g} s at --ik-rate {control_hz / ik_every:g}), at least one, "
                        f"up to {limits.MAX_DURATION_S:g} s")
    return steps


def check_workload(n_cases: int, duration_s: float, what: str) -> None:
    """Cases and cases × duration of one command against MAX_CASES / MAX_CASE_SECONDS."""
    if n_cases > limits.MAX_CASES:
        raise UserError(f"{what}: {_num(n_cases)} cases, more than the maximum "
                        f"{_num(limits.MAX_CASES)} of one command; ask for fewer")
    if n_cases * duration_s > limits.MAX_CASE_SECONDS:
        raise UserError(f"{what}: {_num(n_cases)} cases × {duration_s:g} s = "
                        f"{_num(n_cases * duration_s)} simulated seconds, more than the "
                        f"maximum {_num(limits.MAX_CASE_SECONDS)} of one command; ask for "
                        f"fewer seeds or a shorter --duration")


def _existing_ancestor(path: str) -> str:
    """The nearest existing ancestor of ``path`` (``path`` itself if it exists)."""
    p = os.path.abspath(path)
    while not os.path.lexists(p):
        parent = os.path.dirname(p)
        if parent == p:
            break
        p = parent
    return p


def check_out_dir(flag: str, path, *, must_exist: bool = False) -> str:
    """A folder to write into: an existing folder, or a path ``os.makedirs`` can create.

    An existing regular file, a path below one, or an unwritable parent is a
    one-line :class:`UserError` (before any work starts)."""
    if path is None:
        return path
    path = os.fspath(path)
    if not path:
        raise UserError(f"{flag}: expected a folder, found an empty path")
    if os.path.lexists(path) and not os.path.isdir(path):
        raise UserError(f"{flag} {path}: is an existing file, not a folder; expected a folder")
    if os.path.isdir(path):
        if not os.access(path, os.W_OK | os.X_OK):
            raise UserError(f"{flag} {path}: folder is not writable")
        return path
    if must_exist:
        raise UserError(f"{flag} {path}: folder does not exist")
    anc = _existing_ancestor(path)
    if not os.path.isdir(anc):
        raise UserError(f"{flag} {path}: {anc} is a file, not a folder; expected a folder path")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot create it, folder {anc} is not writable")
    return path


def check_out_file(flag: str, path, ext: str | None = None) -> str:
    """A file to (over)write: not a folder, in an existing writable folder, ending in ``ext``."""
    if path is None:
        return path
    path = os.fspath(path)
    want = f"a file path ending in {ext}" if ext else "a file path"
    if not path:
        raise UserError(f"{flag}: expected {want}, found an empty path")
    if os.path.isdir(path):
        raise UserError(f"{flag} {path}: is an existing folder; expected {want}")
    if path.endswith(os.sep) or (os.altsep and path.endswith(os.altsep)):
        raise UserError(f"{flag} {path}: names a folder; expected {want}")
    if ext and not path.endswith(ext):
        raise UserError(f"{flag} {path}: expected {want}")
    if os.path.lexists(path) and not os.path.isfile(path):
        raise UserError(f"{flag} {path}: exists and is not a regular file")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        anc = _existing_ancestor(folder)
        if os.path.lexists(anc) and not os.path.isdir(anc):
            raise UserError(f"{flag} {path}: {anc} is a file, not a folder")
        raise UserError(f"{flag} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: folder {folder} is not writable")
    return path


def check_out_tree(flag: str, folder, files=(), dirs=()) -> str:
    """``check_out_dir(folder)``, and where it exists already, every file and sub-folder
    the command will write there (a folder where a file goes is refused up front)."""
    check_out_dir(flag, folder)
    if folder is not None and os.path.isdir(folder):
        for name in files:
            check_out_file(flag, os.path.join(folder, name))
        for name in dirs:
            check_out_dir(flag, os.path.join(folder, name))
    return folder


def atomic_write(path: str, write, *, text: bool = False) -> None:
    """Write ``path`` through ``write(fh)`` into a temporary file of the same folder, then
    ``os.replace``; on any failure the temporary file is removed and ``path`` is left as
    it was.  An OSError becomes a one-line :class:`UserError`."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(folder, f".{os.path.basename(path)}.{os.getpid()}."
                               f"{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "w" if text else "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(e, OSError):
            raise UserError(f"{path}: cannot write ({e.strerror or e})") from None
        raise


def host_device_count() -> int:
    """CPU devices to expose: ``GIMBAL_JAX_HOST_DEVICES``, else one per usable core (≤ 8).

    XLA's CPU backend runs one program on about one core; separate host devices
    run the shards of a batch (``sim.batch.run_batch``) on separate threads —
    measured 1.6× the closed-loop throughput on the 2-core machine.
    """
    env = os.environ.get("GIMBAL_JAX_HOST_DEVICES")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise UserError(f"GIMBAL_JAX_HOST_DEVICES={env!r}: expected a positive integer") \
                from None
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return max(1, min(cores, 8))


def setup_jax(args) -> None:
    """Host devices, float precision and the persistent compilation cache
    (docs/conventions.md#compilation).  The device count only takes effect before JAX's
    first computation and only where XLA_FLAGS does not set it already.  It is CPU-only
    tuning: the flag
    shapes XLA's host platform alone, so on a GPU ``jax.devices()`` lists the GPUs
    whatever it says (and the batch runner's chunk rule switches to device memory,
    ``sim/chunking.py``)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " --xla_force_host_platform_device_count="
                                   f"{host_device_count()}").strip()
    import jax

    if getattr(args, "x64", False):
        jax.config.update("jax_enable_x64", True)
    if not getattr(args, "no_cache", False) and not os.environ.get("GIMBAL_JAX_NO_CACHE"):
        cache = os.environ.get("GIMBAL_JAX_CACHE_DIR") or os.path.join(
            os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"),
            "gimbal_jax", "jax")
        try:
            os.makedirs(cache, exist_ok=True)
            persistent_cache(cache)
        except OSError:
            pass  # an unwritable cache only costs compile time


def check_scipy(where: str, instead: str) -> None:
    """A MATLAB .mat output needs scipy (the [test] extra; gimbal_jax does not depend on
    it): one line naming ``where`` (the flag, and the file) and ``instead`` (the way out
    without scipy), before any work."""
    try:
        import scipy.io  # noqa: F401
    except ImportError:
        raise UserError(f"{where}: writing a MATLAB .mat needs scipy, which is not "
                        f"installed (pip install scipy, or {instead})") from None


#: programs that compile faster than this (s) are not written to the persistent cache
CACHE_MIN_COMPILE_S = 0.5


def persistent_cache(path) -> None:
    """JAX's persistent compilation cache in folder ``path`` (None: off), for programs
    that take CACHE_MIN_COMPILE_S or more to compile (JAX checks it at the process's
    first compile)."""
    import jax

    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)


def add_jax_flags(p) -> None:
    p.add_argument("--x64", action="store_true", help="compute in float64 (default float32)")
    p.add_argument("--no-cache", action="store_true",
                   help="do not use the persistent JAX compilation cache")


def print_json(obj) -> None:
    json.dump(json_safe(obj), sys.stdout, indent=2, sort_keys=False, allow_nan=False)
    sys.stdout.write("\n")


# --- names, notes and the run-health line -------------------------------------------------

#: the registered IK solvers (gimbal_jax.solvers.REGISTRY, listed here so that ``--help``
#: names them without importing JAX; tests/test_cli.py keeps the two equal)
SOLVER_NAMES = ("analytic", "fabrik", "de", "hybrid", "pso", "ga", "dls", "ccd")


def solver_help(what: str = "IK solver") -> str:
    return f"{what}: {', '.join(SOLVER_NAMES)}"


def canonical_names(text: str, allowed, flag: str) -> list[str]:
    """A comma list of names, each matched to ``allowed`` ignoring case (``s1`` is
    ``S1``); an unknown one is a one-line :class:`UserError` with a did-you-mean."""
    import difflib

    by_lower = {a.lower(): a for a in allowed}
    items = [s.strip() for s in str(text).split(",") if s.strip()]
    out = []
    for s in items:
        name = by_lower.get(s.lower())
        if name is None:
            hint = difflib.get_close_matches(s.lower(), list(by_lower), n=1)
            extra = f" (did you mean {by_lower[hint[0]]!r}?)" if hint else ""
            raise UserError(f"{flag} {s!r}: unknown{extra}; expected one of "
                            f"{', '.join(allowed)}")
        out.append(name)
    if not items:
        raise UserError(f"{flag}: expected at least one name")
    return out


def print_note(line) -> None:
    """An informational line on stderr (``gimbal-jax: note: …``); None prints nothing."""
    if line:
        print(f"gimbal-jax: note: {' '.join(str(line).split())}", file=sys.stderr, flush=True)


def config_note(cfg, file, uses=("gimbal", "hardware", "plant", "controller")) -> None:
    """Say which sections ``file`` left out and took from the defaults (those of ``uses``)."""
    from ..config.sections import defaults_note
    print_note(defaults_note(cfg, file, uses))


#: the scenarios whose disturbance acts in components.disturbances.WINDOW_S
WINDOW_SCENARIOS = ("S1", "S2", "S3")


def run_health(metrics, *, steps_per_run: int, duration_s, scenarios, rated_current_A
               ) -> str:
    """One line on what the runs did to the hardware and whether they reached the
    disturbance: saturated control steps, runs whose peak current (largest 1 ms RMS) or RMS
    current passed the rated current, runs whose winding passed its temperature limit,
    and the disturbance window [1, 5] s against the run duration.

    ``metrics``: a mapping (or RunMetrics) of per-run arrays; ``duration_s``,
    ``scenarios`` and ``rated_current_A``: a value or one per run.  A metric the
    simulator does not return is shown as n/a."""
    import numpy as np

    from ..components.disturbances import WINDOW_S

    get = metrics.get if hasattr(metrics, "get") else (lambda k: getattr(metrics, k, None))

    def arr(name):
        v = get(name)
        return None if v is None else np.asarray(v, np.float64).reshape(-1)

    sat, peak, rms = arr("saturated_steps"), arr("current_peak_A"), arr("current_rms_over_rated")
    over, rise = arr("winding_over_limit"), arr("winding_rise_max_K")
    n = next((len(a) for a in (sat, peak, rms, over) if a is not None), 0)
    dur = np.broadcast_to(np.asarray(duration_s, np.float64), (n,))
    rated = np.broadcast_to(np.asarray(rated_current_A, np.float64), (n,))
    steps = np.broadcast_to(np.asarray(steps_per_run, np.float64), (n,))
    sc = np.broadcast_to(np.asarray(scenarios, dtype=object), (n,))
    parts, flags = [], []

    def count(mask):
        return int(np.count_nonzero(mask))

    if sat is not None:
        k = count(sat > 0)
        parts.append(f"saturated {int(np.nansum(sat))} of {int(steps.sum())} control steps "
                     f"(in {k} run{'s' * (k != 1)})")
        if k:
            flags.append("voltage saturation")
    else:
        parts.append("saturated steps n/a")
    rated_txt = f"{rated[0]:g} A" if n and np.all(rated == rated[0]) else "rated"
    if peak is not None:
        k = count(peak > rated)
        # information, not a flag: a motor may carry peaks above its continuous rating
        parts.append(f"peak current over the rated {rated_txt} in {k} run{'s' * (k != 1)} "
                     f"(max {np.nanmax(peak):.3g} A)" if n else "peak current n/a")
    if rms is not None and n:
        k = count(rms > 1.0)   # the continuous (thermal) rating: a flag
        parts.append(f"RMS current over rated in {k} run{'s' * (k != 1)} "
                     f"(max {np.nanmax(rms):.2g}× rated)")
        if k:
            flags.append("RMS current over rated")
    if over is not None and n:
        k = count(over > 0)
        mx = f", max rise {np.nanmax(rise):.3g} K" if rise is not None else ""
        parts.append(f"winding over its temperature limit in {k} run{'s' * (k != 1)}{mx}")
        if k:
            flags.append("winding over its limit")
    else:
        parts.append("thermal limit n/a")
    lo, hi = WINDOW_S
    disturbed = np.array([s in WINDOW_SCENARIOS for s in sc], bool)
    if disturbed.any():
        d = float(np.min(dur[disturbed]))
        if d <= lo:
            parts.append(f"disturbance window [{lo:g}, {hi:g}] s NOT reached: runs end at "
                         f"{d:g} s, so no figure includes the disturbance")
            flags.append("disturbance window not reached")
        elif d < hi:
            parts.append(f"disturbance window [{lo:g}, {hi:g}] s reached only to {d:g} s")
            flags.append("disturbance window cut short")
        else:
            parts.append(f"disturbance window [{lo:g}, {hi:g}] s covered")
    verdict = ("CHECK: " + ", ".join(flags)) if flags else "ok"
    return f"run health ({n} run{'s' * (n != 1)}): {verdict} | " + "; ".join(parts)
