"""The conformance suite (no JAX): drives any device that speaks the protocol of
docs/protocol.md — the virtual device, the native firmware build, a real board —
through the cases of the link-safety rules and reports pass/fail with evidence.

It is a host-side program of its own: it imports the hardware loop's host side
(``hil.protocol``, ``hil.link``, ``hil.supervisor``, ``hil.timing``), never the
device side (``hil.device``, ``hil.server``, ``hil.transport``) or the twin.
"""
