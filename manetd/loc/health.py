"""Health of the line-feature EKF: is the estimate held by the map, or only by
odometry, or contradicted by the laser?

:class:`HealthMonitor` keeps figures of the last ``window_scans`` scans; the
estimate is unhealthy (first failing rule gives the reason) when

1. no scan has been processed yet;
2. no line matched the map for ``max_scans_unmatched`` scans: odometry only;
3. the position or heading standard deviation exceeds its limit;
4. the mean normalised innovation squared (NIS, 2 dof, expectation 2) of the
   matched lines over the window exceeds ``max_mean_nis``;
5. more than ``max_unmatched_frac`` of the length of the window's long lines
   (``long_line_m``) fits no wall (a kidnapped or badly initialised robot sees
   walls where the map has none). Weighted by length, so that one spurious line
   (a door recess seen from afar merges with its wall into a slanted line within
   the range noise) does not outweigh the long walls matched beside it;
6. the lines that would fix the worst-constrained direction fit no wall: with
   the position information ``I = sum n_i n_i^T / var(r_i)`` (1/m^2) over the
   window's lines of well-known direction (``weak_max_sigma_alpha_rad``; ``n_i``
   the world normal of line ``i``), ``u`` the weakest direction of ``I`` over the
   matched lines, more than ``max_weak_unmatched_frac`` of ``u^T I_all u`` is
   unmatched, once the window's lines would fix that direction to
   ``min_weak_sigma_m`` or better (``u^T I_all u >= 1 / min_weak_sigma_m^2``). In a
   corridor the side walls fix only the lateral position; a robot whose estimate
   is off along the corridor still matches them, but not the door jambs and end
   walls across it (so such an error shows only while those are in view).

Rules 4 to 6 must hold for ``confirm_scans`` scans in a row (one odd scan does
not flag the estimate). Figures are in SI units; :meth:`LocHealth.as_dict` gives
them to ``manetd status``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

from manetd.geometry import FloatArray
from manetd.loc.params import HealthLimits
from manetd.loc.smallmat import largest_eigenvalue_2x2, smallest_eigen_2x2


@dataclass(frozen=True)
class LocHealth:
    """Health of the estimate.

    ``healthy``; ``reason`` ("ok" or what is wrong); ``mode`` "map" when lines matched
    within ``max_scans_unmatched`` scans, else "odometry"; ``matched_lines`` mean
    matched lines per scan over the window; ``mean_nis`` over the window's matches
    (nan without); ``unmatched_frac`` share of the long lines' length that fits no
    wall (nan without long lines); ``weak_unmatched_frac`` rule 6's share (nan below its
    minimum); ``position_sigma_m`` largest position standard deviation
    (m); ``heading_sigma_rad`` (rad); ``scans`` processed; ``scans_since_match``;
    ``invalid_returns`` skipped since start; ``bad_inputs`` scans or odometry
    rejected as malformed.
    """

    healthy: bool
    reason: str
    mode: str
    matched_lines: float
    mean_nis: float
    unmatched_frac: float
    weak_unmatched_frac: float
    position_sigma_m: float
    heading_sigma_rad: float
    scans: int
    scans_since_match: int
    invalid_returns: int
    bad_inputs: int

    def as_dict(self) -> dict[str, object]:
        """Plain values (nan as None) for status output."""
        return {k: (None if isinstance(v, float) and math.isnan(v) else v)
                for k, v in asdict(self).items()}


@dataclass(frozen=True, slots=True)
class ScanFigures:
    """What one update saw: ``lines`` extracted, ``matched``, sum of the matched
    lines' NIS, the direction information ``(xx, xy, yy)`` (1/m^2) of all and of the
    matched lines (rule 6), and the total length (m) of the long lines
    (``long_line_m``) and of those matched (rule 5)."""

    lines: int
    matched: int
    nis_sum: float
    info_all: tuple[float, float, float] = (0.0, 0.0, 0.0)
    info_matched: tuple[float, float, float] = (0.0, 0.0, 0.0)
    long_length_m: float = 0.0
    long_matched_length_m: float = 0.0


class HealthMonitor:
    """Windowed figures of the last scans and the health rules of this module."""

    def __init__(self, limits: HealthLimits) -> None:
        self._limits = limits
        self._window: deque[ScanFigures] = deque(maxlen=limits.window_scans)
        self.scans = 0
        self.scans_since_match = 0
        self.invalid_returns = 0
        self.bad_inputs = 0
        self._soft_streak = 0
        self._soft_reason = ""
        self._matched_lines = 0.0
        self._mean_nis = self._unmatched = self._weak = math.nan

    def record(self, figures: ScanFigures, invalid_returns: int) -> None:
        """Add one processed scan and evaluate the window rules (4 to 6)."""
        self._window.append(figures)
        self.scans += 1
        self.invalid_returns += invalid_returns
        self.scans_since_match = 0 if figures.matched else self.scans_since_match + 1
        self._evaluate_window()

    def record_bad_input(self) -> None:
        """Count a malformed scan or odometry reading."""
        self.bad_inputs += 1

    def restart(self) -> None:
        """Forget the window (after a reset of the pose); counters are kept."""
        self._window.clear()
        self.scans_since_match = 0
        self._evaluate_window()

    def _evaluate_window(self) -> None:
        lim = self._limits
        win = self._window
        n = len(win)
        matched = 0
        nis = long_length = long_matched = 0.0
        ia0 = ia1 = ia2 = im0 = im1 = im2 = 0.0
        for f in win:  # one pass, plain floats (bench loc, "extraction + update")
            matched += f.matched
            nis += f.nis_sum
            long_length += f.long_length_m
            long_matched += f.long_matched_length_m
            a, m = f.info_all, f.info_matched
            ia0, ia1, ia2 = ia0 + a[0], ia1 + a[1], ia2 + a[2]
            im0, im1, im2 = im0 + m[0], im1 + m[1], im2 + m[2]
        self._matched_lines = matched / n if n else 0.0
        self._mean_nis = nis / matched if matched else math.nan
        self._unmatched = 1.0 - long_matched / long_length if long_length > 0.0 else math.nan
        self._weak = self._weak_unmatched((ia0, ia1, ia2), (im0, im1, im2)) if n else math.nan
        if matched and self._mean_nis > lim.max_mean_nis:
            soft = (f"innovations too large: mean NIS {self._mean_nis:.1f} > "
                    f"{lim.max_mean_nis:.1f}")
        elif long_length > 0.0 and self._unmatched > lim.max_unmatched_frac:
            soft = (f"{100.0 * self._unmatched:.0f} % of the long lines' length fits no wall "
                    f"(limit {100.0 * lim.max_unmatched_frac:.0f} %)")
        elif self._weak > lim.max_weak_unmatched_frac:
            soft = (f"{100.0 * self._weak:.0f} % of the lines across the weakest direction "
                    f"fit no wall (limit {100.0 * lim.max_weak_unmatched_frac:.0f} %)")
        else:
            soft = ""
        self._soft_streak = self._soft_streak + 1 if soft and n else 0
        self._soft_reason = soft

    def health(self, covariance: FloatArray) -> LocHealth:
        """Health for the filter's current ``covariance`` (3x3)."""
        lim = self._limits
        (p00, p01), (_, p11) = covariance[:2, :2].tolist()
        pos_sigma = math.sqrt(max(largest_eigenvalue_2x2(p00, p01, p11), 0.0))
        head_sigma = math.sqrt(max(float(covariance[2, 2]), 0.0))
        odometry_only = self.scans == 0 or self.scans_since_match >= lim.max_scans_unmatched
        if self.scans == 0:
            reason = "no laser scan yet: odometry only"
        elif odometry_only:
            reason = f"no map line matched for {self.scans_since_match} scans: odometry only"
        elif pos_sigma > lim.max_position_sigma_m:
            reason = (f"position uncertain: sigma {pos_sigma:.2f} m > "
                      f"{lim.max_position_sigma_m:.2f} m")
        elif head_sigma > lim.max_heading_sigma_rad:
            reason = (f"heading uncertain: sigma {math.degrees(head_sigma):.1f} deg > "
                      f"{math.degrees(lim.max_heading_sigma_rad):.1f} deg")
        elif self._soft_streak >= lim.confirm_scans:
            reason = self._soft_reason
        else:
            reason = "ok"
        return LocHealth(
            healthy=reason == "ok", reason=reason,
            mode="odometry" if odometry_only else "map",
            matched_lines=self._matched_lines, mean_nis=self._mean_nis,
            unmatched_frac=self._unmatched, weak_unmatched_frac=self._weak,
            position_sigma_m=pos_sigma, heading_sigma_rad=head_sigma, scans=self.scans,
            scans_since_match=self.scans_since_match,
            invalid_returns=self.invalid_returns, bad_inputs=self.bad_inputs)

    def _weak_unmatched(self, ia: tuple[float, float, float],
                        im: tuple[float, float, float]) -> float:
        """Rule 6's unmatched share (nan when too little line is seen across) from the
        window's information ``(xx, xy, yy)`` (1/m^2) of all and of the matched lines."""
        w, (u0, u1) = smallest_eigen_2x2(im[0], im[1], im[2])
        across_all = u0 * u0 * ia[0] + 2.0 * u0 * u1 * ia[1] + u1 * u1 * ia[2]
        if across_all * self._limits.min_weak_sigma_m ** 2 < 1.0:
            return math.nan
        return max(0.0, 1.0 - w / across_all)

