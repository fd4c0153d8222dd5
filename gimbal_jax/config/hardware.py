"""The ``hardware:`` section: drive-train and electronics constants.

Defaults are the paper's hardware (Table 1): Faulhaber 2232U012S DC motors with
14:1 gearheads, US Digital E8P encoders (4096 CPR), Pololu G2 18v17 drivers at
12 V, a Teensy 4.1 at 1 kHz over USB serial at 1 Mbps.  The paper quotes no
motor constants; the motor defaults below are the Faulhaber 2232 U 012 SR data
sheet values (source comment above :class:`Motor`), the rated current is derived
from its thermal data, and the optional sensors (load encoder, payload rate gyro)
name the part class their defaults come from and which values are estimates.
``configs/gimbal/two_axis.yaml`` records the source of each value it sets.
"""
from __future__ import annotations

from dataclasses import dataclass

from .schema import ConfigError, spec


# --- Faulhaber 2232 U 012 SR (12 V winding of the 2232 ... SR series) -------------------
# Source: FAULHABER DC-Micromotors data sheet "Series 2232 ... SR", variant 012 SR; values
# as recalled from the published sheet (not re-read against the current edition in this
# offline build): R = 4.09 Ohm, k_M = 16.0 mNm/A, L = 178 uH, J = 3.8 g cm^2, I_0 = 18 mA,
# R_th1 / R_th2 = 5 / 20 K/W, tau_w1 / tau_w2 = 9 / 500 s, winding max. +125 C.
# Order-of-magnitude check: the 13 mm 1331 ... SR sheet (a public copy found while
# checking) lists 0.7 g cm^2, R_th1/R_th2 = 6/25 K/W
# and 5/190 s, so a 22 mm rotor of 3.8 g cm^2 and a 500 s housing are plausible.
_ALPHA_CU = 0.0039          # 1/K, copper
_R_REF_C = 22.0             # C, reference temperature of the data sheet's resistance
_DS_R = 4.09
_DS_RTH1, _DS_RTH2 = 5.0, 20.0
_DS_TMAX, _AMBIENT = 125.0, 25.0


def _derived_rated_current() -> float:
    """Continuous current that brings the winding to 125 C at 25 C ambient with the
    resistance hot-corrected (22 C -> 125 C, alpha_Cu = 0.0039/K):
    I = sqrt(dT / ((R_th1 + R_th2) R_hot)) ~ 0.835 A.  DERIVED from the data-sheet
    thermal resistances (eq. T6 of gimbal_jax.components.thermal), not a listed value."""
    from ..components.thermal import rated_current
    return round(float(rated_current(_DS_RTH1, _DS_RTH2, _DS_R, _DS_TMAX, _AMBIENT,
                                     alpha=_ALPHA_CU, ref_C=_R_REF_C)), 4)


@dataclass(frozen=True)
class Motor:
    """Brushed DC motor; defaults: Faulhaber 2232 U 012 SR data sheet (see the comment
    above), except ``rated_current_A``, which is derived (:func:`_derived_rated_current`)."""

    model: str = spec("Faulhaber 2232U012S")
    nominal_voltage_V: float = spec(12.0, gt=0)
    resistance_ohm: float = spec(_DS_R, gt=0, doc="terminal resistance at 22 C")
    inductance_H: float = spec(178e-6, gt=0)
    torque_constant_Nm_per_A: float = spec(16.0e-3, gt=0)
    back_emf_V_s_per_rad: float = spec(16.0e-3, gt=0)
    rotor_inertia_kg_m2: float = spec(3.8e-7, gt=0, doc="3.8 g cm^2")
    no_load_current_A: float = spec(0.018, ge=0)
    rated_current_A: float = spec(_derived_rated_current(), gt=0,
                                  doc="max continuous (thermal) current, A; default derived")
    thermal_resistance_winding_housing_K_per_W: float = spec(_DS_RTH1, gt=0, doc="R_th1")
    thermal_resistance_housing_ambient_K_per_W: float = spec(_DS_RTH2, gt=0, doc="R_th2")
    thermal_time_constant_winding_s: float = spec(9.0, gt=0, doc="tau_w1")
    thermal_time_constant_housing_s: float = spec(500.0, gt=0, doc="tau_w2")
    max_winding_temperature_C: float = spec(_DS_TMAX, gt=-273.15, le=1000.0)
    cogging_Nm: float = spec(0.0, ge=0, le=10.0,
                             doc="cogging torque amplitude at the motor shaft, N m (0: none)")
    cogging_periods_per_rev: int = spec(1, ge=1, le=10000,
                                        doc="cogging cycles per motor revolution")
    mechanical_time_constant_s: float | None = spec(
        None, gt=0, doc="the data sheet's tau_m, s (optional): checked against "
                        "R J / (k_t k_e) (config/plausibility.py), not used by the model")


@dataclass(frozen=True)
class Gearhead:
    ratio: float = spec(14.0, gt=0, doc="motor turns per load turn")
    efficiency: float = spec(0.8, gt=0, le=1.0)
    backlash_deg: float = spec(1.0, ge=0, doc="total free play at the load, deg")


_MAX_DELAY_S = 1.0  # a sensor delay is a (d, n) buffer: keep d = delay * rate bounded


@dataclass(frozen=True)
class Encoder:
    model: str = spec("US Digital E8P")
    cpr: int = spec(4096, gt=0, doc="cycles per revolution")
    quadrature: int = spec(4, doc="edges counted per cycle")
    side: str = spec("motor", choices=("motor", "load"))
    noise_counts: float = spec(0.0, ge=0, doc="SD of additive count noise")
    delay_s: float = spec(0.0, ge=0, le=_MAX_DELAY_S,
                          doc="measurement delay, s (rounded to whole control samples)")
    eccentricity_arcsec: float = spec(0.0, ge=0, le=3600.0,
                                      doc="once-per-revolution error of the reading "
                                          "(integral nonlinearity), arcsec of its shaft")

    def __validate__(self, path: str) -> None:
        if self.quadrature not in (1, 2, 4):
            raise ConfigError(f"{path}.quadrature", f"expected 1, 2 or 4, found {self.quadrature}")


@dataclass(frozen=True)
class Driver:
    model: str = spec("Pololu G2 High-Power Motor Driver 18v17")
    supply_V: float = spec(12.0, gt=0)
    current_limit_A: float = spec(17.0, gt=0)


@dataclass(frozen=True)
class LoadEncoder:
    """Single-turn absolute encoder on the load side of the gearhead (after the
    backlash).  Defaults are ESTIMATES for an 18-bit absolute ring/shaft encoder of the
    RLS AksIM-2 / Orbis class (17-20 bit parts are common); absent from the paper's
    hardware, so ``present`` defaults to false."""

    present: bool = spec(False)
    model: str = spec("generic 18-bit absolute encoder (RLS AksIM-2 class, estimate)")
    bits: int = spec(18, ge=10, le=32, doc="resolution, bits per turn: CPR = 2**bits")
    noise_counts: float = spec(0.0, ge=0, doc="SD of additive count noise")
    delay_s: float = spec(0.0, ge=0, le=_MAX_DELAY_S, doc="measurement delay, s")


def _check_rate_range(sensor, path: str) -> None:
    """A rate sensor's LSB cannot exceed its full scale (the gyro and the base IMU)."""
    if sensor.resolution_deg_s > sensor.full_scale_deg_s:
        raise ConfigError(f"{path}.resolution_deg_s",
                          f"expected at most full_scale_deg_s ({sensor.full_scale_deg_s!r}), "
                          f"found {sensor.resolution_deg_s!r}")


@dataclass(frozen=True)
class Gyro:
    """Payload-mounted MEMS rate gyro, one sensitive axis per joint, measuring the
    payload's inertial rate (base motion included).  Defaults: Bosch BMI088 gyroscope
    class.  Data-sheet values (BST-BMI088-DS001, as recalled): noise density
    0.014 deg/s/rtHz, zero-rate offset +-1 deg/s (uncalibrated; used here as the SD of the
    per-seed constant bias — a power-on calibration would leave far less), filter bandwidth
    116 Hz at ODR 1 kHz, range +-500 deg/s at 16 bit (65.536 LSB per deg/s).  ESTIMATES:
    bias random walk 1e-4 deg/s/rts (the sheet gives no rate random walk; order of an
    in-run bias instability of a few deg/h), delay 0 (data age within the 1 kHz ODR not
    modelled; the filter's own group delay ~1/(2 pi 116 Hz) = 1.4 ms is in the model).
    Absent from the paper's hardware, so ``present`` defaults to false."""

    present: bool = spec(False)
    model: str = spec("Bosch BMI088 (gyroscope) class")
    noise_density_deg_s_rthz: float = spec(0.014, ge=0, doc="one-sided, deg/s/sqrt(Hz)")
    bias_deg_s: float = spec(1.0, ge=0, doc="SD of the per-seed constant bias, deg/s")
    bias_random_walk_deg_s_rts: float = spec(1.0e-4, ge=0, doc="deg/s/sqrt(s)")
    bandwidth_hz: float = spec(116.0, gt=0, doc="first-order -3 dB bandwidth")
    full_scale_deg_s: float = spec(500.0, gt=0, doc="output clipped to +-full scale")
    resolution_deg_s: float = spec(500.0 / 32768.0, gt=0, doc="one LSB, deg/s")
    delay_s: float = spec(0.0, ge=0, le=_MAX_DELAY_S, doc="measurement delay, s")
    misalignment_deg: float = spec(0.0, ge=0, le=10.0,
                                   doc="SD per axis of the per-seed sensitive-axis tilt, deg")
    scale_factor_error: float = spec(0.0, ge=0, le=0.5,
                                     doc="SD of the per-seed scale-factor error, fraction")
    g_sensitivity_deg_s_per_g: float = spec(0.0, ge=0, le=10.0,
                                            doc="rate error per g of specific force along "
                                                "the sensitive axis, deg/s/g")

    def __validate__(self, path: str) -> None:
        _check_rate_range(self, path)


@dataclass(frozen=True)
class BaseImu:
    """The platform's own IMU/INS (on the base, not the payload): the base angular rate
    and attitude the controller reads wherever it needs the base's motion (the inertial
    hold of the reference between IK updates, the gravity feed-forward).  Defaults:
    a tactical-grade MEMS IMU of the Analog Devices ADIS16470 class.  Data-sheet values
    (as recalled, the sheet could not be opened offline): angular random walk
    0.34 deg/sqrt(h) = 0.0057 deg/s/rtHz, in-run bias stability 8 deg/h, range
    +-2000 deg/s at 16 bit (0.1 deg/s LSB; 32-bit output 1.5e-6 deg/s, used here), 3 dB
    bandwidth 550 Hz.  ESTIMATES [E]: residual bias after alignment 0.01 deg/s; bias
    random walk 1e-4 deg/s/rts; delay 1 ms (data-ready to the gimbal controller over
    SPI or a vehicle bus); attitude error 0.1 deg per axis (an aided AHRS).  Absent
    from the paper's hardware, so ``present`` defaults to false: the controller then
    assumes a fixed base (base rate 0, attitude the identity)."""

    present: bool = spec(False)
    model: str = spec("Analog Devices ADIS16470 class (tactical MEMS IMU)")
    noise_density_deg_s_rthz: float = spec(0.0057, ge=0, doc="one-sided, deg/s/sqrt(Hz)")
    bias_deg_s: float = spec(0.01, ge=0, doc="SD of the per-seed constant bias, deg/s")
    bias_random_walk_deg_s_rts: float = spec(1.0e-4, ge=0, doc="deg/s/sqrt(s)")
    bandwidth_hz: float = spec(550.0, gt=0, doc="first-order -3 dB bandwidth")
    full_scale_deg_s: float = spec(2000.0, gt=0, doc="output clipped to +-full scale")
    resolution_deg_s: float = spec(1.5e-6, gt=0, doc="one LSB, deg/s")
    delay_s: float = spec(1.0e-3, ge=0, le=_MAX_DELAY_S, doc="measurement delay, s")
    attitude_error_deg: float = spec(0.1, ge=0, le=10.0,
                                     doc="SD per axis of the per-seed attitude error, deg")

    def __validate__(self, path: str) -> None:
        _check_rate_range(self, path)


@dataclass(frozen=True)
class Tracker:
    """Where the IK's target comes from.  ``ideal``: the true target position, no
    latency (the paper's setting and protocol).  ``camera``: a video tracker on the
    payload camera: a frame every 1/frame_rate_hz, its centroid delivered
    ``latency_frames`` frames after capture with a centroid noise (pixels, SD per image
    axis) seen through the optics (angle = noise · pitch / focal length), extrapolated
    to the IK time from the last two frames, compensated for the base's rotation over
    the latency by the base IMU (modelled as exact); outside the field of view the
    target is lost and the IK coasts on its predictor (``track_lost_fraction``).
    Defaults [E]: a machine-vision camera (3.45 um pixels, 50 mm lens: 69 urad per
    pixel, 0.1 px centroid noise on a good target = 6.9 urad), 60 frames/s, one frame
    of latency, a 5 deg field."""

    kind: str = spec("ideal", choices=("ideal", "camera"))
    frame_rate_hz: float = spec(60.0, gt=0, le=2000.0, doc="frames per second")
    latency_frames: int = spec(1, ge=0, le=10, doc="frames between capture and delivery")
    centroid_noise_px: float = spec(0.1, ge=0, le=100.0, doc="SD per image axis, px")
    focal_length_mm: float = spec(50.0, gt=0, le=5000.0)
    pixel_pitch_um: float = spec(3.45, gt=0, le=100.0)
    field_of_view_deg: float = spec(5.0, gt=0, le=180.0, doc="full field of view")


@dataclass(frozen=True)
class Hardware:
    motor: Motor = spec(Motor())
    gearhead: Gearhead = spec(Gearhead())
    encoder: Encoder = spec(Encoder())
    load_encoder: LoadEncoder = spec(LoadEncoder())
    gyro: Gyro = spec(Gyro())
    base_imu: BaseImu = spec(BaseImu())
    tracker: Tracker = spec(Tracker())
    driver: Driver = spec(Driver())
    microcontroller: str = spec("Teensy 4.1 (ARM Cortex-M7 @ 600 MHz)")
    control_rate_hz: float = spec(1000.0, gt=0)
    serial_baud: int = spec(1_000_000, gt=0)
    ambient_temperature_C: float = spec(_AMBIENT, gt=-273.15, le=200.0,
                                        doc="ambient air around the motors, C")

    def __validate__(self, path: str) -> None:
        if not self.ambient_temperature_C < self.motor.max_winding_temperature_C:
            where = f"{path}.ambient_temperature_C" if path else "ambient_temperature_C"
            raise ConfigError(where, f"expected below motor.max_winding_temperature_C "
                                     f"({self.motor.max_winding_temperature_C!r}), "
                                     f"found {self.ambient_temperature_C!r}")
