"""PNG plots of a simulated mission from its trace and telemetry (matplotlib, Agg).

- ``trajectories.png``: walls, every node's path, snapshots of positions and links
  at a few instants;
- ``packet_loss.png``: telemetry packets lost per second against time;
- ``distance_hops.png``: the agent's Euclidean distance from the base and its
  route's hop count against time;
- ``roles.png``: each node's role against time;
- ``localization.png`` (:func:`write_localization_plot`, runs with the EKF only):
  estimated against true path of every localized node (and dead reckoning), and
  the EKF's position error against time.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.mission.role import Role
from manetd.sim.trace import unpack_links

PLOT_FILES = ("trajectories.png", "packet_loss.png", "distance_hops.png", "roles.png")
LOCALIZATION_PLOT = "localization.png"


def write_plots(out_dir: Path, tr: Mapping[str, npt.NDArray[Any]], walls: FloatArray,
                lost_per_s: npt.NDArray[np.int64], title: str, snapshots: int = 5) -> list[Path]:
    """Write the four plots into ``out_dir``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = [str(x) for x in tr["ids"]]
    kinds = [str(x) for x in tr["kinds"]]
    t = tr["t_s"]
    pose = tr["pose"]
    n = len(ids)
    colours = plt.get_cmap("tab10" if n <= 10 else "viridis")
    col = [colours(i % 10) if n <= 10 else colours(i / max(1, n - 1)) for i in range(n)]
    paths = []

    # --- trajectories with snapshots --------------------------------------------
    fig, ax = plt.subplots(figsize=(12, 5.5))
    for w in walls:
        ax.plot([w[0], w[2]], [w[1], w[3]], color="black", lw=1.5)
    for i in range(n):
        if kinds[i] == "base":
            ax.plot(pose[0, i, 0], pose[0, i, 1], "s", color="black", ms=9, label=ids[i])
            continue
        lw = 1.4 if kinds[i] == "agent" else 0.8
        ax.plot(pose[:, i, 0], pose[:, i, 1], color=col[i], lw=lw,
                label=ids[i] if n <= 12 else None)
    if t.size:
        ks = np.linspace(0, t.size - 1, snapshots).round().astype(int)
        for s, k in enumerate(ks):
            shade = 0.25 + 0.75 * s / max(1, snapshots - 1)
            m = unpack_links(tr["links"][k], n)
            ii, jj = np.nonzero(np.triu(m, 1))
            for a, b in zip(ii.tolist(), jj.tolist(), strict=True):
                ax.plot([pose[k, a, 0], pose[k, b, 0]], [pose[k, a, 1], pose[k, b, 1]],
                        color="tab:gray", lw=0.5, alpha=0.5 * shade)
            ax.scatter(pose[k, :, 0], pose[k, :, 1], c=[col[i] for i in range(n)], s=14,
                       edgecolors="black", linewidths=0.3, alpha=shade, zorder=3)
            ai = kinds.index("agent")
            ax.annotate(f"t={t[k]:.0f} s", (pose[k, ai, 0], pose[k, ai, 1]),
                        textcoords="offset points", xytext=(4, 6 + 9 * s), fontsize=7,
                        arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "gray"})
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}: trajectories, with positions and radio links at {snapshots} instants")
    ax.legend(fontsize=7, loc="upper left", ncol=2)
    paths.append(_save(fig, out_dir / PLOT_FILES[0]))

    # --- packets lost per second --------------------------------------------------
    fig, ax = plt.subplots(figsize=(10, 3.2))
    secs = np.arange(lost_per_s.size)
    ax.bar(secs, lost_per_s, width=1.0, color="tab:red")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("packets lost / s")
    ax.set_title(f"{title}: agent telemetry lost per second (of 10/s sent)")
    ax.set_xlim(0, max(1, lost_per_s.size))
    paths.append(_save(fig, out_dir / PLOT_FILES[1]))

    # --- agent distance and hop count ----------------------------------------------
    ai = kinds.index("agent")
    bi = kinds.index("base")
    dist = np.hypot(pose[:, ai, 0] - pose[:, bi, 0], pose[:, ai, 1] - pose[:, bi, 1])
    hops = tr["hops_to_base"][:, ai].astype(float)
    hops[hops < 0] = np.nan
    fig, ax = plt.subplots(figsize=(10, 3.6))
    ax.plot(t, dist, color="tab:blue")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("agent-base distance (m)", color="tab:blue")
    ax2 = ax.twinx()
    ax2.step(t, hops, where="post", color="tab:orange")
    ax2.set_ylabel("hops agent -> base (own table)", color="tab:orange")
    from matplotlib.ticker import MaxNLocator

    ax2.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax2.set_ylim(0, max(2.0, float(np.nanmax(hops)) + 1.0) if np.isfinite(hops).any() else 2.0)
    ax.set_title(f"{title}: agent distance from the base and route hop count (gap = no route)")
    paths.append(_save(fig, out_dir / PLOT_FILES[2]))

    # --- roles ----------------------------------------------------------------------
    show = [i for i in range(n) if kinds[i] != "base"][:24]
    fig, axes = plt.subplots(len(show), 1, figsize=(10, 0.55 * len(show) + 1.0), sharex=True,
                             squeeze=False)
    names = [r.name for r in Role]
    for row, i in enumerate(show):
        a = axes[row, 0]
        a.step(t, tr["role"][:, i], where="post", color=col[i])
        a.set_yticks([int(r) for r in Role])
        a.set_yticklabels(names, fontsize=5)
        a.set_ylim(-0.5, len(names) - 0.5)
        a.set_ylabel(ids[i], rotation=0, ha="right", fontsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title(f"{title}: role of each node against time")
    paths.append(_save(fig, out_dir / PLOT_FILES[3]))
    return paths


def write_localization_plot(out_dir: Path, tracks: Mapping[str, FloatArray], walls: FloatArray,
                            title: str) -> Path:
    """Write ``localization.png`` into ``out_dir``: top, the walls with every node's
    true path (solid), EKF estimate (dashed) and dead reckoning (dotted); bottom, the
    EKF's and dead reckoning's position error (m) against time (s). ``tracks`` maps
    node ids to arrays with columns
    :data:`manetd.sim.localization.TRACK_COLUMNS`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = plt.get_cmap("tab10")
    fig, (ax, ae) = plt.subplots(2, 1, figsize=(12, 8.5),
                                 gridspec_kw={"height_ratios": [3, 2]})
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
