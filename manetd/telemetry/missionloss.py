"""A mission's telemetry loss from the base logger's database, in the shape of the
simulator's report: the run's summary, packets lost per second and per-packet
arrays (``telemetry.npz``). One computation for the testbed and ``manetd report``.

The mission's run is the one with the most packets (a sender restarted during a
mission makes several; the longest is the mission's).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt


def _no_packets() -> dict[str, npt.NDArray[Any]]:
    return {"send_s": np.zeros(0), "delivered": np.zeros(0, dtype=bool)}


@dataclass
class MissionLoss:
    """``summary``: :class:`manetd.telemetry.analysis.RunSummary` as a dict (None: no
    packet logged); ``lost_per_s``: packets lost in each second of send time;
    ``telemetry``: ``send_s`` (s from the first packet) and ``delivered`` per
    sequence number; ``send_start_ns``: the first packet's send time (ns since the
    epoch; None without packets)."""

    summary: dict[str, Any] | None
    lost_per_s: npt.NDArray[np.int64]
    telemetry: dict[str, npt.NDArray[Any]] = field(default_factory=_no_packets)
    send_start_ns: int | None = None

    def metrics(self) -> dict[str, Any]:
        """The ``metrics.json`` keys of the telemetry (as the testbed gives them)."""
        s = self.summary or {}
        return {"packets_sent": int(s.get("sent", 0)), "packets_lost": int(s.get("lost", 0)),
                "loss_ratio": float(s.get("loss_ratio", 0.0)) if s else 1.0,
                "longest_outage_s": float(s.get("longest_outage_s", 0.0))}


def mission_loss(db: Path, loss_dir: Path | None, duration_s: float,
                 base_xy_m: tuple[float, float] = (0.0, 0.0)) -> MissionLoss:
    """The loss of the mission logged in ``db``; ``loss_dir``: also write the
    logger's own report there (``manet-loss report``, its loss by distance from the
    base at ``base_xy_m``, m); ``duration_s``: the mission's length (s), the length
    of an all-zero series when nothing was logged."""
    from manetd.telemetry.analysis import loss_series
    from manetd.telemetry.report import report
    from manetd.telemetry.store import PacketStore

    empty = MissionLoss(None, np.zeros(max(1, math.ceil(duration_s)), dtype=np.int64))
    if not db.exists():
        return empty
    summary = None
    if loss_dir is not None:
        sums = report(str(db), loss_dir, plot=True, base_xy_m=base_xy_m)
        if sums:
            summary = dataclasses.asdict(max(sums, key=lambda x: x.sent))
    with PacketStore.open_readonly(str(db)) as store:
        runs = [r.run_id for r in store.runs()]
        if not runs:
            return empty
        rows = max((store.run_rows(r) for r in runs), key=lambda r: len(r.seq))
        if summary is None:
            from manetd.telemetry.report import summarise_run

            summary = dataclasses.asdict(summarise_run(store, rows, None))
    series = loss_series(rows.seq, rows.send_ns)
    seqs, first = np.unique(rows.seq, return_index=True)
    all_seq = np.arange(int(seqs[-1]) + 1)
    send_ns = np.interp(all_seq, seqs, rows.send_ns[first].astype(np.float64))
    t0_ns = float(send_ns[0])
    delivered = np.zeros(all_seq.size, dtype=bool)
    delivered[seqs] = True
    return MissionLoss(summary, np.asarray(series.lost, dtype=np.int64),
                       {"send_s": (send_ns - t0_ns) / 1e9, "delivered": delivered}, int(t0_ns))
