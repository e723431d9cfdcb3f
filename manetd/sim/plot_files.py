"""The plot files of a report directory (:data:`PLOT_FILES`, :data:`LOCALIZATION_PLOT`):
the figures of :mod:`manetd.sim.plots` laid out and written as PNG.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.plots import (
    DPI,
    LinkRanges,
    _figure,
    distance_hops_figure,
    lay_out,
    loss_figure,
    roles_figure,
    trajectories_figure,
)

PLOT_FILES = ("trajectories.png", "packet_loss.png", "distance_hops.png", "roles.png")
LOCALIZATION_PLOT = "localization.png"


def write_plots(out_dir: Path, tr: Mapping[str, npt.NDArray[Any]], walls: FloatArray,
                lost_per_s: npt.NDArray[np.int64], title: str, snapshots: int = 5,
                ranges: LinkRanges | None = None) -> list[Path]:
    """Write the four plots into ``out_dir``; returns their paths. ``ranges``: the
    lengths drawn as ``r_max`` and the hold distance (none drawn without)."""
    figs = (trajectories_figure(tr, walls, title, ranges, snapshots), loss_figure(lost_per_s, title),
            distance_hops_figure(tr, title, ranges), roles_figure(tr, title))
    return [_save(f, out_dir / name) for f, name in zip(figs, PLOT_FILES, strict=True)]


def write_localization_plot(out_dir: Path, tracks: Mapping[str, FloatArray], walls: FloatArray,
                            title: str) -> Path:
    """Write ``localization.png`` into ``out_dir``: top, the walls with every node's
    true path (solid), EKF estimate (dashed) and dead reckoning (dotted); bottom, the
    EKF's and dead reckoning's position error (m) against time (s). ``tracks`` maps
    node ids to arrays with columns
    :data:`manetd.sim.localization.TRACK_COLUMNS`."""
    from matplotlib import colormaps

    colours = colormaps["tab10"]
    fig = _figure(12.0, 8.5)
    ax, ae = fig.subplots(2, 1, gridspec_kw={"height_ratios": [3, 2]})
    for w in walls:
        ax.plot([w[0], w[2]], [w[1], w[3]], color="black", lw=1.2)
    top = 1e-3
    for k, (nid, tr) in enumerate(tracks.items()):
        c = colours(k % 10)
        if tr.shape[0] == 0:
            continue
        ax.plot(tr[:, 1], tr[:, 2], color=c, lw=1.2, label=f"{nid} true")
        ax.plot(tr[:, 3], tr[:, 4], color=c, lw=0.9, ls="--", label=f"{nid} EKF")
        ax.plot(tr[:, 5], tr[:, 6], color=c, lw=0.6, ls=":", alpha=0.8,
                label=f"{nid} dead reckoning")
        ae.plot(tr[:, 0], tr[:, 7], color=c, lw=0.9, label=f"{nid} EKF")
        ae.plot(tr[:, 0], tr[:, 8], color=c, lw=0.6, ls=":", alpha=0.8)
        top = max(top, float(np.max(tr[:, 7:9])))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}: true (solid), EKF (dashed) and dead-reckoning (dotted) paths")
    ax.legend(fontsize=6, loc="upper left", ncol=3)
    ae.set_xlabel("time (s)")
    ae.set_ylabel("position error (m, log)")
    # log scale: the EKF's centimetres and dead reckoning's metres on one axis
    ae.set_yscale("log")
    ae.set_ylim(1e-3, 1.5 * top)
    ae.set_title("EKF position error (solid) and dead reckoning's (dotted) against time")
    ae.legend(fontsize=7, loc="upper left", ncol=5)
    return _save(fig, out_dir / LOCALIZATION_PLOT)


def _save(fig: Any, path: Path) -> Path:
    lay_out(fig)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")  # legends beside an axes stay whole
    return path
