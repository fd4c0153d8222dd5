"""The device-side firmware (C++17): a portable core (frame codec, the device state machine,
both controllers in float32, setpoint extrapolation), a Teensy 4.1 board layer, and the
host build of the core the tests and a native virtual device load (no JAX here).

Layout (package data): ``core/`` the portable core; ``teensy41/`` the board layer;
``host/`` the C ABI of the core for ctypes; ``test/`` the vector-check program (host with
sanitizers, and the Cortex-M7 image run on QEMU ``mps2-an500``).
"""
from __future__ import annotations

import hashlib
import os

__all__ = ["FIRMWARE_DIR", "CORE_DIR", "BOARD_DIR", "HOST_DIR", "TEST_DIR", "PLANT_DIR",
           "sources",
           "source_hash", "HOST_FLAGS"]

FIRMWARE_DIR = os.path.dirname(os.path.abspath(__file__))
CORE_DIR = os.path.join(FIRMWARE_DIR, "core")
BOARD_DIR = os.path.join(FIRMWARE_DIR, "teensy41")
HOST_DIR = os.path.join(FIRMWARE_DIR, "host")
TEST_DIR = os.path.join(FIRMWARE_DIR, "test")
#: the plant twin's fast path in C++ (host only: the native virtual device's plant)
PLANT_DIR = os.path.join(FIRMWARE_DIR, "plant")

#: the flags every build of the core gets: C++17, warnings as errors, no exceptions / RTTI
#: (as on the board), and no floating-point contraction (so that float32 results equal
#: NumPy's operation for operation; an FMA build differs in the last bits)
COMMON_FLAGS = ("-std=c++17", "-Wall", "-Wextra", "-Werror", "-fno-exceptions", "-fno-rtti",
                "-ffp-contract=off")
HOST_FLAGS = COMMON_FLAGS + ("-O2",)


def sources(*dirs: str, ext=(".cpp",)) -> list:
    """The files of ``dirs`` (default: core, host, test) ending in ``ext``, sorted."""
    out = []
    for d in dirs or (CORE_DIR, HOST_DIR, TEST_DIR):
        out += sorted(os.path.join(d, f) for f in os.listdir(d) if f.endswith(tuple(ext)))
    return out


def source_hash(extra: bytes = b"") -> str:
    """sha256 (16 hex) of every core/host/test/plant source and header, and ``extra``
    (flags)."""
    h = hashlib.sha256(extra)
    for p in sources(CORE_DIR, HOST_DIR, TEST_DIR, PLANT_DIR, ext=(".cpp", ".hpp", ".ld", ".S")):
        h.update(os.path.basename(p).encode())
        with open(p, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:16]
