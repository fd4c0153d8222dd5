"""Plant components written once for NumPy and ``jax.numpy``.

Every function here is elementwise over per-joint ``(n,)`` arrays and takes its
array namespace either from an explicit ``xp`` argument or from its inputs
(:func:`~gimbal_jax.components.xp.namespace`).  The modules import neither
``jax`` nor anything that imports it, so the NumPy runtime and the hardware loop
can use them on a machine without JAX, and the JAX simulator traces the very
same code under ``jit``/``vmap``/``lax.scan``
(docs/architecture.md#shared-numpy-and-jax-code).  No function branches in Python on
array values.

Submodules are imported on demand (``from gimbal_jax.components import sensors``);
this package imports only :mod:`.xp`.  Among them:

``xp``       :func:`namespace` / ``resolve`` — numpy or jax.numpy from the inputs.
``sensors``  encoders (mid-count reconstruction), payload rate gyro, delay line.
``thermal``  two-node motor thermal model, winding-temperature flag, I²t / RMS helpers.
``polytrig`` sin and cos as vectorisable polynomials (the DE population objective).
"""
from .xp import namespace, resolve

__all__ = ["namespace", "resolve"]
