"""The NumPy plant twin (no JAX): what tests and benchmarks compare the JAX plant and
closed loop against.

``plant``: the drive train and rigid bodies stepped in NumPy (RNEA, an independent
oracle of ``model.dynamics``); ``gimbal``: the twin as a stepped object with encoder
outputs, as a virtual device drives it; ``closed_loop``: the closed loop with the
analytic IK in a Python loop, the sim benchmark's baseline.
"""
