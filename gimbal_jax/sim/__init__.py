"""Closed-loop simulation: controller at 1 kHz, IK refresh, disturbances, batch runner."""
from .batch import make_cases, run_batch, stack_cases
from .controller import Gains, default_gains
from .disturbances import SCENARIOS
from .loop import Case, RunMetrics, SimSpec, simulate
from .trajectories import TRAJECTORIES

__all__ = ["Case", "Gains", "RunMetrics", "SCENARIOS", "SimSpec", "TRAJECTORIES",
           "default_gains", "make_cases", "run_batch", "simulate", "stack_cases"]
