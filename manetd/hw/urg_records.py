"""What the Hokuyo URG driver (:class:`manetd.hw.urg.UrgDriver`) hands out: each
:class:`Scan` (m, rad, s), its counters (:class:`UrgStats`) and the sensor's own
description at connect (:class:`UrgInfo`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from manetd.hw.scip import FloatArray, IntArray
from manetd.hw.scip_commands import SensorParams


@dataclass(frozen=True, slots=True)
class Scan:
    """One laser scan.

    ``ranges_m`` holds the distance (m) of each value, ``nan`` where the sensor sent
    an error code; ``error_codes`` holds that code (mm value below DMIN, see
    :data:`manetd.hw.scip.RANGE_ERROR_CODES`) and -1 where the range is valid.
    ``angles_rad`` are the beam angles from PP (sensor frame, CCW from forward).
    ``timestamp_ms`` is the sensor's raw 24-bit counter, ``sensor_time_s`` the same
    unwrapped (s), ``host_time_s`` the instant on the driver's clock (s).
    """

    seq: int
    timestamp_ms: int
    sensor_time_s: float
    host_time_s: float
    ranges_m: FloatArray
    error_codes: IntArray
    angles_rad: FloatArray

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Mask of values that are distances."""
        return self.error_codes < 0


@dataclass
class UrgStats:
    """Counters of what the driver saw (each also logged)."""

    scans: int = 0
    checksum_errors: int = 0
    garbage_replies: int = 0
    status_errors: int = 0
    bad_scans: int = 0
    repeated_timestamps: int = 0
    skipped_replies: int = 0
    stalls: int = 0
    connects: int = 0
    disconnects: int = 0
    last_error: str = ""


@dataclass(frozen=True, slots=True)
class UrgInfo:
    """What the sensor said about itself at connect: VV and PP fields, parsed PP."""

    version: dict[str, str]
    params: SensorParams
    raw_params: dict[str, str]
    legacy_switched: bool
    left_time_mode: bool
