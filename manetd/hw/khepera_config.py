"""Khepera III geometry, unit factors and timings (:class:`KheperaConfig`, SI) and the
ranges each is checked against (:data:`KHEPERA_RANGES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from manetd.hw.khepera_codec import (
    M_PER_COUNT_NEW,
    M_PER_COUNT_OLD,
    M_PER_COUNT_RANGE,
    MOTOR_MAX_SPEED_MPS,
    MOTOR_MIN_SPEED_MPS,
    SPEED_UNITS_PER_MPS_NEW,
    SPEED_UNITS_PER_MPS_OLD,
    SPEED_UNITS_PER_MPS_RANGE,
)
from manetd.hw.wheelstop import DEFAULT_BAUDRATE
from manetd.yamlconf import ConfigError

# -- configuration ------------------------------------------------------------------


_FACTOR_WHY = "the Khepera III's known factors, halved and doubled"
#: (least, largest, unit, why) of every factor and limit of :class:`KheperaConfig`.
KHEPERA_RANGES: dict[str, tuple[float, float, str, str]] = {
    "speed_units_per_mps": (*SPEED_UNITS_PER_MPS_RANGE, "units per m/s",
                            f"{_FACTOR_WHY} (144010 firmware < 3, 218720 firmware >= 3)"),
    "speed_units_per_mps_old": (*SPEED_UNITS_PER_MPS_RANGE, "units per m/s",
                                f"{_FACTOR_WHY} (144010 firmware < 3)"),
    "speed_units_per_mps_new": (*SPEED_UNITS_PER_MPS_RANGE, "units per m/s",
                                f"{_FACTOR_WHY} (218720 firmware >= 3)"),
    "m_per_count": (*M_PER_COUNT_RANGE, "m",
                    f"{_FACTOR_WHY} (4.629e-05 firmware < 3, 3.068e-05 firmware >= 3)"),
    "m_per_count_old": (*M_PER_COUNT_RANGE, "m", f"{_FACTOR_WHY} (4.629e-05 firmware < 3)"),
    "m_per_count_new": (*M_PER_COUNT_RANGE, "m", f"{_FACTOR_WHY} (3.068e-05 firmware >= 3)"),
    "max_wheel_speed_mps": (MOTOR_MIN_SPEED_MPS, MOTOR_MAX_SPEED_MPS, "m/s",
                            "the motors' regulated minimum to their open-loop top speed"),
    "wheel_diameter_m": (0.0205, 0.082, "m", "the 41 mm wheel, halved and doubled"),
    "axle_m": (0.04425, 0.177, "m", "the 88.5 mm axle, halved and doubled"),
    "watchdog_timeout_s": (0.05, 5.0, "s",
                           "shorter stops the wheels between 20 Hz commands; longer lets a "
                           "robot without a controller drive on for metres"),
    "command_timeout_s": (0.01, 2.0, "s",
                          "a reply takes ~2 ms at 115200 baud; longer blocks the wheel worker"),
    "max_skipped_lines": (0, 64, "lines", "noise lines skipped before a reply"),
    "battery_scale": (1e-6, 1e3, "SI per raw unit", "a scale <= 0 would flip or hide the value"),
}


@dataclass(frozen=True)
class KheperaConfig:
    """Geometry, unit factors and timings (SI). Sources disagree on the geometry and
    the factors depend on the firmware: calibrate, and override here.

    Ranges (:data:`KHEPERA_RANGES`, checked by :meth:`validate`, which the YAML
    loader and :class:`KheperaDriver` call): a wrong factor must not reverse or
    over-drive the wheels.

    - speed factors (``speed_units_per_mps*``): 72005 .. 437440 units per m/s, half
      the old firmware's 144010 to twice the new one's 218720;
    - encoder factors (``m_per_count*``): 1.534e-05 .. 9.258e-05 m, half the new
      firmware's 3.068e-05 to twice the old one's 4.629e-05;
    - ``max_wheel_speed_mps``: 0.0139 .. 0.333 m/s, the motors' regulated minimum
      (2000 units) to their open-loop top speed (48000 units, firmware < 3 units);
    - ``wheel_diameter_m`` 0.0205 .. 0.082 m and ``axle_m`` 0.04425 .. 0.177 m: the
      41 mm wheel and 88.5 mm axle, halved and doubled;
    - ``watchdog_timeout_s`` 0.05 .. 5 s, ``command_timeout_s`` 0.01 .. 2 s,
      ``max_skipped_lines`` 0 .. 64, each ``battery_scale`` 1e-6 .. 1e3.
    """

    baudrate: int = field(default=DEFAULT_BAUDRATE, metadata={"gt": 0})
    wheel_diameter_m: float = field(default=0.041, metadata={"unit": "m"})
    axle_m: float = field(default=0.0885, metadata={"unit": "m"})
    new_units_from_firmware: int = field(default=3, metadata={"ge": 0,
                                                               "doc": "first version of new units"})
    speed_units_per_mps_old: float = SPEED_UNITS_PER_MPS_OLD
    speed_units_per_mps_new: float = SPEED_UNITS_PER_MPS_NEW
    m_per_count_old: float = field(default=M_PER_COUNT_OLD, metadata={"unit": "m"})
    m_per_count_new: float = field(default=M_PER_COUNT_NEW, metadata={"unit": "m"})
    speed_units_per_mps: float | None = None
    m_per_count: float | None = None
    max_wheel_speed_mps: float = field(default=0.298, metadata={"unit": "m/s"})
    encoder_bits: int = field(default=32, metadata={"ge": 8, "le": 64})
    watchdog_timeout_s: float = field(default=0.5, metadata={"unit": "s"})
    command_timeout_s: float = field(default=0.3, metadata={"unit": "s"})
    max_skipped_lines: int = 8
    enable_all_ultrasound: bool = True
    #: Scale of each ``V,k`` raw value to SI (V, A, A, mAh, degC, %): assumed, calibrate.
    battery_scale: tuple[float, float, float, float, float, float] = (
        0.001, 0.001, 0.001, 1.0, 0.1, 1.0)

    def validate(self) -> None:
        """Every factor and limit within :data:`KHEPERA_RANGES`; a
        :class:`~manetd.yamlconf.ConfigError` names the key, the range and why."""
        for key, (lo, hi, unit, why) in KHEPERA_RANGES.items():
            value = getattr(self, key)
            items = value if isinstance(value, tuple) else (value,)
            for i, v in enumerate(items):
                if v is None or ((isinstance(v, int) or math.isfinite(v)) and lo <= v <= hi):
                    continue
                name = f"{key}[{i}]" if isinstance(value, tuple) else key
                raise ConfigError("", name, f"must be in [{lo:.6g}, {hi:.6g}] {unit}, got {v!r}",
                                  f"{why}; calibrate, or leave it out for the default")

    def factors(self, firmware: int) -> tuple[float, float]:
        """(speed units per m/s, m per count) for firmware ``firmware``."""
        new = firmware >= self.new_units_from_firmware
        su = self.speed_units_per_mps
        if su is None:
            su = self.speed_units_per_mps_new if new else self.speed_units_per_mps_old
        mpc = self.m_per_count
        if mpc is None:
            mpc = self.m_per_count_new if new else self.m_per_count_old
        return su, mpc
