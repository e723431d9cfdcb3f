"""The PNGs of ``manet-loss report`` (:mod:`manetd.telemetry.report`): packets lost
per second against time, and the loss ratio against the agent's distance from the
base and against the hop count of its route, each with the packets sent (needs the
``plot`` extra, matplotlib).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from manetd.geometry import FloatArray
from manetd.telemetry.analysis import DistanceBins, HopBins, LossSeries, RunSummary
from manetd.telemetry.wire import run_id_hex

MAX_PLOT_BARS = 2000
"""Bars of the loss PNG at most: a longer run is drawn in bins of several seconds
(matplotlib takes minutes for millions of bars; the CSV keeps every second)."""



def plot_loss(series: LossSeries, summary: RunSummary, path: Path) -> None:
    """PNG of packets lost per second against time (s) since the run's start."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    n = len(series.t_s)
    width = max(1, -(-n // MAX_PLOT_BARS))  # seconds per bar
    bars = -(-n // width)
    lost = np.zeros(bars * width, dtype=np.float64)
    lost[:n] = series.lost
    per_s = lost.reshape(bars, width).mean(axis=1)
    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=100)
    try:
        ax.stairs(per_s, np.arange(bars + 1) * width, fill=True, color="tab:red", label="lost")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("packets lost per second" + (f"\n(mean over {width} s)" if width > 1 else ""))
        ax.set_xlim(0, max(1, n))
        ax.set_ylim(0, max(1, int(series.sent.max()) if n else 1))
        ax.set_title(f"run {run_id_hex(summary.run_id)}: {summary.lost} of {summary.sent} lost "
                     f"({summary.loss_ratio:.2%})")
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(path)
    finally:
        plt.close(fig)


def plot_loss_by_distance(bins: DistanceBins, summary: RunSummary, base_xy_m: tuple[float, float],
                          path: Path) -> None:
    """PNG of the loss ratio (%) in each distance bin, with the packets sent in it."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 3.6), dpi=100)
    ax = fig.subplots()
    ratio = bins.loss_ratio * 100.0
    width = float(bins.edges_m[1] - bins.edges_m[0])
    ax.bar(bins.edges_m[:-1], np.nan_to_num(ratio), width=width, align="edge", color="tab:red",
           edgecolor="white", lw=0.5, label="lost (%)")
    ax.set_xlabel(f"agent's distance from the base at ({base_xy_m[0]:g}, {base_xy_m[1]:g}) (m)")
    ax.set_ylabel("packets lost (%)", color="tab:red")
    ax.set_xlim(0.0, float(bins.edges_m[-1]))
    ax.set_ylim(0.0, _top(ratio))
    ax.grid(True, alpha=0.3)
    ax2 = ax.twinx()
    ax2.step(bins.edges_m, np.append(bins.sent, bins.sent[-1]), where="post", color="tab:gray",
             lw=1.0, label="sent")
    _sent_axis(ax2, bins.sent, "packets sent in the bin")
    ax.set_title(f"run {run_id_hex(summary.run_id)}: loss against distance from the base "
                 f"({width:g} m bins; {bins.with_pose} of {summary.received} received with a pose)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path)


def plot_loss_by_hops(bins: HopBins, summary: RunSummary, path: Path) -> None:
    """PNG of the loss ratio (%) at each hop count, with the packets sent at it."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.6), dpi=100)
    ax = fig.subplots()
    ratio = bins.loss_ratio * 100.0
    ax.bar(bins.hops, np.nan_to_num(ratio), width=0.6, color="tab:red", label="lost (%)")
    ax.set_xlabel("hops of the agent's route to the base (from the IP TTL)")
    ax.set_ylabel("packets lost (%)", color="tab:red")
    ax.set_xticks(bins.hops)
    ax.set_xlim(0.4, float(bins.hops[-1]) + 0.6)
    ax.set_ylim(0.0, _top(ratio))
    ax.grid(True, axis="y", alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(bins.hops, bins.sent, "o", color="tab:gray", label="sent")
    _sent_axis(ax2, bins.sent, "packets sent at that hop count")
    ax.set_title(f"run {run_id_hex(summary.run_id)}: loss against hop count "
                 f"({bins.with_hops} of {summary.received} received with a hop count)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)


def _top(ratio: FloatArray) -> float:
    """The top of a loss-ratio axis (%): 15 % above the highest bar, at least 1."""
    return max(1.0, float(np.nanmax(ratio)) * 1.15) if np.isfinite(ratio).any() else 1.0


def _sent_axis(ax2: Any, sent: Any, label: str) -> None:
    """Label and scale the right-hand axis of the packets sent (grey) beside a loss axis."""
    ax2.set_ylabel(label, color="tab:gray")
    ax2.set_ylim(0.0, max(1.0, float(sent.max()) * 1.15))
