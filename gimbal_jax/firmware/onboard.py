"""On-board IK for the virtual devices (no JAX): the solver a device solves SET_TARGET with
(docs/protocol.md "On-board IK"), loaded from an exported artifact — the NumPy runtime for
the Python device (hil/device.py ``Firmware(solver=)``), the C++ hybrid of the same artifact
in the host build of the core for the native one (firmware/virtual.py
``NativeFirmware(solver=)``).  A file that is not an artifact of the config's chain, or a
solver the C++ side does not run, is one :class:`~gimbal_jax.GimbalJaxError` line."""
from __future__ import annotations

import os

from .. import GimbalJaxError

__all__ = ["device_solver", "native_solver"]


def device_solver(path: str, chain: dict | None = None):
    """The NumPy runtime solver of the artifact at ``path`` (its self-test run; ``chain``:
    the config's chain arrays it must match)."""
    from ..runtime import load_solver
    if not os.path.isfile(path):
        raise GimbalJaxError(f"--solver {path}: file not found (make one with gimbal-jax "
                             f"export)")
    return load_solver(path, chain)


def native_solver(path: str, core, chain: dict | None = None):
    """A :class:`~gimbal_jax.firmware.native_solver.NativeSolver` of the artifact at
    ``path`` in ``core`` (a loaded :class:`~gimbal_jax.firmware.native.NativeCore`): the
    hybrid with the artifact's chain and parameters, as ``export --target c`` bakes them."""
    from ..runtime.artifact import read_artifact
    from . import native_solver as ns
    from .solver_config import hybrid_config, solver_values
    device_solver(path, chain)                     # the same checks and self-test
    art = read_artifact(path, chain)
    return ns.NativeSolver(ns.load(core.path),
                           hybrid_config(solver_values(art.chain, art.metadata["solver"])))
