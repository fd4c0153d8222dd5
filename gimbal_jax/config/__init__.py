"""Configuration: YAML files → typed, frozen, validated config objects."""
from .gimbal import Camera, Gimbal, Joint
from .hardware import Driver, Encoder, Gearhead, Gyro, Hardware, LoadEncoder, Motor
from .loader import load_config, read_yaml
from .plant import BaseMotion, Backlash, Body, Friction, Plant
from .root import Config
from .schema import ConfigError, parse, spec, to_dict
from .solver import SolverParams, load_solver_params

__all__ = ["Camera", "Config", "ConfigError", "Driver", "Encoder", "Gearhead", "Gimbal",
           "Gyro", "Hardware", "Joint", "LoadEncoder", "Motor", "Plant", "Body", "Friction",
           "Backlash", "BaseMotion", "SolverParams", "load_config", "load_solver_params", "parse",
           "read_yaml", "spec", "to_dict"]
