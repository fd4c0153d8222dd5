"""The ``hardware:`` section: drive-train and electronics constants.

Defaults are the paper's hardware (Table 1): Faulhaber 2232U012S DC motors with
14:1 gearheads, US Digital E8P encoders (4096 CPR), Pololu G2 18v17 drivers at
12 V, a Teensy 4.1 at 1 kHz over USB serial at 1 Mbps.  The paper quotes no
motor constants; the values below come from the manufacturer's data sheet
class for the 2232 SR series (see ``configs/gimbal/two_axis.yaml`` for the
source of each number and which ones are estimates).
"""
from __future__ import annotations

from dataclasses import dataclass

from .schema import ConfigError, spec


@dataclass(frozen=True)
class Motor:
    model: str = spec("Faulhaber 2232U012S")
    nominal_voltage_V: float = spec(12.0, gt=0)
    resistance_ohm: float = spec(4.09, gt=0)
    inductance_H: float = spec(130e-6, gt=0)
    torque_constant_Nm_per_A: float = spec(13.6e-3, gt=0)
    back_emf_V_s_per_rad: float = spec(13.6e-3, gt=0)
    rotor_inertia_kg_m2: float = spec(3.8e-8, gt=0)
    no_load_current_A: float = spec(0.006, ge=0)


@dataclass(frozen=True)
class Gearhead:
    ratio: float = spec(14.0, gt=0, doc="motor turns per load turn")
    efficiency: float = spec(0.8, gt=0, le=1.0)
    backlash_deg: float = spec(1.0, ge=0, doc="total free play at the load, deg")


@dataclass(frozen=True)
class Encoder:
    model: str = spec("US Digital E8P")
    cpr: int = spec(4096, gt=0, doc="cycles per revolution")
    quadrature: int = spec(4, doc="edges counted per cycle")
    side: str = spec("motor", choices=("motor", "load"))
    noise_counts: float = spec(0.0, ge=0, doc="SD of additive count noise")

    def __validate__(self, path: str) -> None:
        if self.quadrature not in (1, 2, 4):
            raise ConfigError(f"{path}.quadrature", f"expected 1, 2 or 4, found {self.quadrature}")


@dataclass(frozen=True)
class Driver:
    model: str = spec("Pololu G2 High-Power Motor Driver 18v17")
    supply_V: float = spec(12.0, gt=0)
    current_limit_A: float = spec(17.0, gt=0)


@dataclass(frozen=True)
class Hardware:
    motor: Motor = spec(Motor())
    gearhead: Gearhead = spec(Gearhead())
    encoder: Encoder = spec(Encoder())
    driver: Driver = spec(Driver())
    microcontroller: str = spec("Teensy 4.1 (ARM Cortex-M7 @ 600 MHz)")
    control_rate_hz: float = spec(1000.0, gt=0)
    serial_baud: int = spec(1_000_000, gt=0)
