"""The ``controller:`` section: which controller structure, its setpoint predictor,
its computation delay and its gains.

``kind``       ``cascaded_pi`` (the paper's controller on the motor encoder,
               components/controller.py) or ``stabilised`` (payload-gyro rate loop
               inside a load-angle track loop, components/stabilised.py);
``predictor``  the setpoint between 50 Hz IK updates (components/predictor.py):
               hold (``none`` is accepted), constant_velocity,
               constant_acceleration, alpha_beta, kalman;
``gains``      per gain a number (every joint) or a list with one value per joint;
               a gain left out takes its default (``gimbal_jax.sim.controller``:
               the grid-chosen cascaded defaults, or the stabilised design rule).

Imports only the standard library (the NumPy-only runtime reads these objects).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .schema import ConfigError, spec

from ..names import CONTROLLER_KINDS as KINDS, PREDICTOR_CHOICES  # noqa: E402
PREDICTORS = PREDICTOR_CHOICES
#: gain names per kind (components/controller.Gains, components/stabilised.StabGains)
GAIN_NAMES = {
    "cascaded_pi": ("kp_pos", "ki_pos", "kp_vel", "ki_vel", "k_ff", "k_emf", "vel_filter_hz",
                    "omega_max", "v_max"),
    "stabilised": ("kp_pos", "ki_pos", "k_ff", "kp_rate", "ki_rate", "k_acc", "dob_hz",
                   "k_grav", "k_fric", "inertia_n", "coulomb_n", "viscous_n", "fric_width",
                   "ref_hz", "accel_max", "omega_max", "v_max"),
}
_MAX_DELAY_S = 0.05


@dataclass(frozen=True)
class PredictorParams:
    alpha: float = spec(0.5, gt=0, le=1, doc="alpha-beta position gain")
    beta: float = spec(0.2, gt=0, lt=4, doc="alpha-beta rate gain (< 4 - 2 alpha)")
    tracking_index: float = spec(1.0, gt=0, le=1e6, doc="kalman: lambda = s_a T^2 / s_z")

    def __validate__(self, path: str) -> None:
        if not self.beta < 4.0 - 2.0 * self.alpha:
            raise ConfigError(f"{path}.beta" if path else "beta",
                              f"expected beta < 4 - 2 alpha = {4 - 2 * self.alpha:g} (a "
                              f"stable alpha-beta filter), found {self.beta:g}")


_ALL_GAINS = tuple(dict.fromkeys(GAIN_NAMES["cascaded_pi"] + GAIN_NAMES["stabilised"]))


def _gains_class():
    """A frozen dataclass with one optional field per gain name of any kind (a number,
    or one per joint); unknown names are refused by the schema."""
    import dataclasses
    return dataclasses.make_dataclass(
        "ControllerGains", [(k, Any, spec(None)) for k in _ALL_GAINS], frozen=True)


ControllerGains = _gains_class()


@dataclass(frozen=True)
class Controller:
    kind: str = spec("cascaded_pi", choices=KINDS)
    predictor: str = spec("none", choices=PREDICTORS)
    predictor_params: PredictorParams = spec(PredictorParams())
    computation_delay_s: float = spec(0.0, ge=0, le=_MAX_DELAY_S,
                                      doc="voltage applied this long after the sensors "
                                          "are read (whole control periods)")
    gains: ControllerGains = spec(ControllerGains(), doc="gain -> number or per-joint list")
    source: str = spec("", doc="where the gains come from (free text: hand-set, tuned …)")

    def given(self) -> dict:
        """{name: value} of the gains the file sets."""
        return {k: getattr(self.gains, k) for k in _ALL_GAINS
                if getattr(self.gains, k) is not None}

    def __validate__(self, path: str) -> None:
        where = f"{path}.gains" if path else "gains"
        allowed = GAIN_NAMES[self.kind]
        for k, v in self.given().items():
            if k not in allowed:
                raise ConfigError(f"{where}.{k}", f"not a gain of the {self.kind} controller; "
                                                  f"expected one of {', '.join(allowed)}")
            vals = v if isinstance(v, (list, tuple)) else [v]
            if not vals:
                raise ConfigError(f"{where}.{k}", "expected a number or a non-empty list")
            for i, x in enumerate(vals):
                at = f"{where}.{k}" + (f"[{i}]" if isinstance(v, (list, tuple)) else "")
                if isinstance(x, bool) or not isinstance(x, (int, float)):
                    raise ConfigError(at, f"expected a number, found {x!r}")
                if x < 0:
                    raise ConfigError(at, f"expected a gain >= 0, found {x!r}")

    def gain_values(self, n_joints: int, path: str = "controller") -> dict:
        """{name: [n floats]} for the gains given (the rest are defaults)."""
        out = {}
        for k, v in self.given().items():
            vals = list(v) if isinstance(v, (list, tuple)) else [v] * n_joints
            if len(vals) != n_joints:
                raise ConfigError(f"{path}.gains.{k}", f"expected one value or {n_joints} "
                                                       f"(one per joint), found {len(vals)}")
            out[k] = [float(x) for x in vals]
        return out
