"""Documented maxima of every size a user can ask for (flags, sweep specs, input files).

Each is checked *before* anything is allocated, compiled or written, so a typo
such as ``--seeds 1000000000`` or a file whose header claims 10¹² rows is
refused on one line (exit status 2) instead of ending in a MemoryError, an
OverflowError or a run that never finishes.  The command-line checks live in
``gimbal_jax.cli.common`` (``check_int``, ``check_float``, ``check_out_file``,
``check_out_dir``); sweep specs check the same numbers in
``gimbal_jax.experiments.spec``; target files in ``gimbal_jax.io.targets``.

================================  ==========  ==============================================
name                              value       what it bounds
================================  ==========  ==============================================
``MAX_SEEDS``                     10⁶         ``--seeds`` (simulate, reproduce), a spec's ``seeds``
``MAX_CASES``                     10⁶         cases of one command (seeds × scenarios ×
                                              trajectories × axis points), an axis's points
``MAX_DURATION_S``                3600 s      ``--duration``, a spec's ``simulation.duration_s``
``MAX_CASE_SECONDS``              10⁶ s       cases × duration of one command (the traces kept
                                              are about 1.2 kB per simulated second per case)
``MAX_CHUNK``                     65536       ``--chunk``, a spec's ``chunk_size``
``MAX_TARGET_ROWS``               10⁷         rows of a targets file (``solve --targets``)
``MAX_TRACE_ROWS``                10⁷         rows of ``simulate --trace-rate``'s traces.csv
                                              (runs × samples; about 2.3 GB of CSV, two joints)
``MAX_ARRAY_BYTES``               1 GiB       rows × columns × item size of an array read from
                                              a ``.npy``/``.npz`` (checked on its header); a .csv
``MAX_SEED``                      2³² − 1     ``solve --seed`` (0 … MAX_SEED)
``MAX_SUBSTEPS``                  10⁴         ``bench sim --convergence`` plant sub-step counts
``MAX_YAML_BYTES``                4 MiB       a config, sweep or tune spec file
``MAX_YAML_DEPTH``                64          nesting of mappings/lists in such a file
``SOLVER_STATIC_MAX``             see below   a sweep axis over a solver's static size option
                                              (``solver.pop_size`` …), as in config/solver.py;
                                              also an exported solver's sizes on load
``MAX_ARTIFACT_BYTES``            64 MiB      an exported solver artifact (.npz) file
``MAX_ARTIFACT_MEMBERS``          256         arrays in one artifact
``MAX_ARTIFACT_MEMBER_BYTES``     16 MiB      one array of an artifact (checked on its .npy
                                              header, before the data is read)
``MAX_ARTIFACT_METADATA_BYTES``   1 MiB       an artifact's JSON metadata
``MAX_ARTIFACT_JOINTS``           16          joints of an artifact's chain
``MAX_SELFTEST_VECTORS``          64          self-test vectors of an artifact (each is one
                                              solve when it is loaded; the exporter writes 14)
``MAX_RUNTIME_EVALUATIONS``       10⁶         objective evaluations of one runtime DE solve,
                                              ``de.pop_size × (de.generations + 1)``: about
                                              0.2–0.3 s of NumPy per solve on a 2-core CPU,
                                              10× what fits a 50 Hz IK period (paper: 1,300)
================================  ==========  ==============================================

An exported solver's parameters are checked on load against the same bounds as the
``solver:`` section of a parameter file (gimbal_jax/config/solver.py):
``de.pop_size`` 4 … ``SOLVER_STATIC_MAX["pop_size"]``, ``de.generations`` 0 …
``SOLVER_STATIC_MAX["generations"]``, ``fabrik.max_iterations`` 1 …
``SOLVER_STATIC_MAX["max_iterations"]``, ``hybrid.polish_steps`` 0 …
``SOLVER_STATIC_MAX["polish_steps"]``, ``hybrid.n_spread`` 0 … pop_size − 2, and
``MAX_RUNTIME_EVALUATIONS`` on their product; an artifact outside them is refused
(``ArtifactError``), and so is an export that would write one.

``--ik-rate`` must lie in (0, control rate] and divide the control rate (1 kHz
in the shipped configs).
"""
from __future__ import annotations

MAX_SEEDS = 10 ** 6
MAX_CASES = 10 ** 6
MAX_DURATION_S = 3600.0
MAX_CASE_SECONDS = 10 ** 6
MAX_CHUNK = 65536
MAX_TARGET_ROWS = 10 ** 7
MAX_TRACE_ROWS = 10 ** 7
MAX_ARRAY_BYTES = 1 << 30
MAX_SEED = 2 ** 32 - 1
MAX_SUBSTEPS = 10 ** 4
MAX_YAML_BYTES = 4 << 20
MAX_YAML_DEPTH = 64
MAX_ARTIFACT_BYTES = 64 << 20
MAX_ARTIFACT_MEMBERS = 256
MAX_ARTIFACT_MEMBER_BYTES = 16 << 20
MAX_ARTIFACT_METADATA_BYTES = 1 << 20
MAX_ARTIFACT_JOINTS = 16
MAX_SELFTEST_VECTORS = 64
MAX_RUNTIME_EVALUATIONS = 10 ** 6
#: static solver options that size the work (factory keyword → maximum)
SOLVER_STATIC_MAX = {"pop_size": 10_000, "generations": 10_000, "iterations": 10_000,
                     "max_iterations": 1000, "fabrik_iterations": 1000, "polish_steps": 100,
                     "n_spread": 10_000, "n_elite": 10_000}
