"""The hardware loop, NumPy only (no JAX): serial protocol, link and log, host loop,
setpoint planner, device logic, the pty device server, the log report.

Room rules (tests/test_layout.py): the host side (``host``, ``link``, ``planner``,
``log``) never imports the device side (``device``, ``server``); nothing here
imports the closed-loop benchmark baseline (``twin.closed_loop``) or JAX.
"""
