"""The names users type, listed once (no JAX; imported by the config validation, the
JAX side, the NumPy side and the command line).

Each tuple's order is the integer index the compiled code uses (a trajectory or
predictor is an int in a batch, so that one program serves every value).
"""
from __future__ import annotations

__all__ = ["BOUND_RULES", "CONTROLLER_KINDS", "DE_STRATEGIES", "PREDICTORS",
           "PREDICTOR_ALIASES", "PREDICTOR_CHOICES", "SCENARIOS", "TRAJECTORIES"]

#: target trajectories (components/trajectories.py), index = trajectory id
TRAJECTORIES = ("sinusoidal", "circular", "step", "moving20", "moving45", "near_limits")

#: disturbance scenarios (paper Table 2: S1–S3; ``base``: the base-motion sinusoid),
#: index = scenario id (components/disturbances.py)
SCENARIOS = ("none", "S1", "S2", "S3", "base")

#: DE mutation strategies (Storn & Price 1997 notation: DE/rand/1/bin, DE/best/1/bin,
#: DE/current-to-best/1/bin), for the JAX solver and the NumPy runtime alike
DE_STRATEGIES = ("rand1bin", "best1bin", "current_to_best1bin")

#: what DE does with a trial component outside the joint limits (solvers/bounds.py)
BOUND_RULES = ("reinit", "reflect", "midpoint", "clip")

#: controller kinds: the paper's cascaded PI, the stabilised design
CONTROLLER_KINDS = ("cascaded_pi", "stabilised")

#: setpoint predictors between IK updates (components/predictor.py), index = predictor id
PREDICTORS = ("hold", "constant_velocity", "constant_acceleration", "alpha_beta", "kalman")

#: other names a user may write for a predictor: ``none`` is ``hold`` (the paper's
#: setpoint, the IK result held over the IK period)
PREDICTOR_ALIASES = {"none": "hold"}

#: what a user may write for a predictor
PREDICTOR_CHOICES = tuple(PREDICTOR_ALIASES) + PREDICTORS
