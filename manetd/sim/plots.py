"""PNG plots of a mission from its trace and telemetry (matplotlib, Agg).

- ``trajectories.png``: walls, every node's path, snapshots of positions and radio
  links at a few instants, a circle of radius ``r_max`` round the base (the legend
  says when it lies beyond the view) and a scale bar ``r_max`` long where that fits,
  else a round length labelled with its own; zoomed to where the nodes went;
- ``packet_loss.png``: telemetry packets lost per second against time;
- ``distance_hops.png``: top, the agent's Euclidean distance from the base (with
  ``r_max``) and its route's hop count; bottom, the length of every link of the
  agent's route (link 1 = the agent's own, counted towards the base along each
  node's first hop) against ``r_max`` and the hold distance, which the controller
  regulates; both shaded where the agent waits for its chain and where it is cut
  off;
- ``roles.png``: each node's role against time, one axis per node listing only
  the roles its kind can take (:data:`manetd.mission.role.ROLES_BY_KIND`);
- ``localization.png`` (:func:`~manetd.sim.plot_files.write_localization_plot`, runs with the EKF only):
  estimated against true path of every localized node (and dead reckoning), and
  the EKF's position error against time.

The ``*_figure`` functions build one :class:`matplotlib.figure.Figure` each (no
pyplot state, so a test can inspect its artists); :mod:`manetd.sim.plot_files` saves them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.mission.role import ROLES_BY_KIND, Role
from manetd.sim.trace import unpack_links

AGENT_COLOUR = "tab:red"
BASE_COLOUR = "black"
LINK_COLOUR = "tab:gray"
ROBOT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink",
                 "tab:olive", "tab:cyan")
"""Robots' colours: tab10 without the agent's red and the links' gray."""
WAIT_SHADE = ("gold", 0.3)
CUT_SHADE = ("tab:red", 0.12)
"""Colour and alpha of the spans where the agent waits / is cut off."""
DPI = 110


@dataclass(frozen=True, slots=True)
class LinkRanges:
    """The link lengths (m) the plots draw as lines: ``r_max_m``, the radio range the
    Brain plans with, and ``hold_m`` (``hold_fraction * r_max_m``), the length the
    controller holds a relay's and the agent's link below."""

    r_max_m: float
    hold_m: float | None = None

    @classmethod
    def of(cls, params: Any) -> LinkRanges:
        """From :class:`manetd.mission.params.BrainParams`."""
        return cls(float(params.r_max_m), float(params.hold_fraction * params.r_max_m))


def node_colours(kinds: Sequence[str]) -> list[Any]:
    """One colour per node: black for the base, red for the agent, the robots from
    :data:`ROBOT_COLOURS` (viridis beyond eight robots)."""
    robots = [i for i, k in enumerate(kinds) if k not in ("base", "agent")]
    out: list[Any] = [BASE_COLOUR if k == "base" else AGENT_COLOUR for k in kinds]
    if len(robots) <= len(ROBOT_COLOURS):
        for j, i in enumerate(robots):
            out[i] = ROBOT_COLOURS[j]
    else:
        from matplotlib import colormaps

        cmap = colormaps["viridis"]
        for j, i in enumerate(robots):
            out[i] = cmap(0.9 * j / (len(robots) - 1))
    return out


def spans(mask: npt.NDArray[np.bool_], t_s: FloatArray) -> list[tuple[float, float]]:
    """The time intervals ``(start_s, end_s)`` over which ``mask`` holds; a run ends
    at the time of the first sample after it (the last sample's time at the end)."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    edges = np.flatnonzero(np.diff(np.concatenate(([False], m, [False])).astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2]
    return [(float(t_s[a]), float(t_s[min(b, t_s.size - 1)])) for a, b in zip(starts, ends, strict=True)]


def route_link_lengths(tr: Mapping[str, npt.NDArray[Any]]) -> FloatArray:
    """Length (m) of every link of the agent's route towards the base, (T, N - 1):
    column ``k`` is link ``k + 1`` counted from the agent (the agent to its first hop,
    that hop to its own first hop, ...), NaN where the route ends before it (no
    route, or the base reached). Each node's own first hop is followed, as its
    kernel forwards; a loop ends after N - 1 links."""
    kinds = [str(k) for k in tr["kinds"]]
    pose = np.asarray(tr["pose"], dtype=np.float64)
    hb = np.asarray(tr["hop_to_base"], dtype=np.int64)
    t, n = hb.shape
    ai, bi = kinds.index("agent"), kinds.index("base")
    out = np.full((t, max(0, n - 1)), np.nan)
    rows = np.arange(t)
    cur = np.full(t, ai, dtype=np.int64)
    alive = np.ones(t, dtype=bool)
    for k in range(n - 1):
        nxt = hb[rows, cur]
        alive &= (cur != bi) & (nxt >= 0)
        if not alive.any():
            break
        safe = np.where(alive, nxt, cur)
        d = np.hypot(pose[rows, safe, 0] - pose[rows, cur, 0], pose[rows, safe, 1] - pose[rows, cur, 1])
        out[alive, k] = d[alive]
        cur = safe
    return out


def scale_bar_m(r_max_m: float, view_m: float) -> float:
    """Length (m) of the trajectories' scale bar: ``r_max_m`` when it takes at most 60 %
    of the view's width ``view_m``, else the longest 1, 2 or 5 times a power of ten
    that takes at most a quarter of it."""
    if r_max_m <= 0.6 * view_m:
        return r_max_m
    limit = 0.25 * view_m
    p = 10.0 ** math.floor(math.log10(limit))
    return max(m * p for m in (1.0, 2.0, 5.0) if m * p <= limit)


def _figure(width_in: float, height_in: float,
            layout: Literal["constrained"] | None = None) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=DPI, layout=layout)


def trajectories_figure(tr: Mapping[str, npt.NDArray[Any]], walls: FloatArray, title: str,
                        ranges: LinkRanges | None = None, snapshots: int = 5) -> Any:
    """Paths on the map with positions and radio links at ``snapshots`` instants."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar  # type: ignore[import-untyped]

    ids = [str(x) for x in tr["ids"]]
    kinds = [str(x) for x in tr["kinds"]]
    t = tr["t_s"]
    pose = tr["pose"]
    n = len(ids)
    col = node_colours(kinds)
    bi = kinds.index("base")
    ai = kinds.index("agent")
    lo, hi, plot_w_in, plot_h_in = _view(pose, t)
    fig = _figure(plot_w_in + 3.0, plot_h_in + 1.3, layout="constrained")
    ax = fig.subplots()
    for w in walls:
        ax.plot([w[0], w[2]], [w[1], w[3]], color="black", lw=1.5)
    for i in range(n):
        if i == bi:
            continue
        ax.plot(pose[:, i, 0], pose[:, i, 1], color=col[i], lw=1.8 if i == ai else 0.9,
                label=ids[i] if n <= 12 else None, zorder=2)
    if t.size:
        _draw_snapshots(ax, tr, col, bi, ai, snapshots)
        # the base stands still: drawn once, on top, hollow so nothing hides under it
        ax.plot(pose[0, bi, 0], pose[0, bi, 1], "s", mfc="white", mec=BASE_COLOUR, mew=2.0,
                ms=10, label=ids[bi], zorder=5)
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], color=LINK_COLOUR, lw=0.8, label="radio link (at the instants)"))
    if ranges is not None and t.size:
        base_xy = pose[0, bi, :2].astype(np.float64)
        corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]])
        seen = float(np.hypot(*(corners - base_xy).T).max()) > ranges.r_max_m  # the view holds the base
        ax.add_patch(Circle((float(base_xy[0]), float(base_xy[1])), ranges.r_max_m,
                            fill=False, ls="--", lw=0.8, color=BASE_COLOUR, alpha=0.6,
                            label=f"r_max = {ranges.r_max_m:g} m round the base"
                                  + ("" if seen else " (beyond this view)")))
        handles.append(ax.patches[-1])
        bar_m = scale_bar_m(ranges.r_max_m, float(hi[0] - lo[0]))
        text = f"r_max {bar_m:g} m" if bar_m == ranges.r_max_m else f"{bar_m:g} m"
        ax.add_artist(AnchoredSizeBar(ax.transData, bar_m, text, "lower right", frameon=False,
                                      size_vertical=0.0, pad=0.6, borderpad=0.8,
                                      fontproperties={"size": 8}))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}: trajectories, with positions and radio links at {snapshots} instants")
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0)
    return fig


def _view(pose: npt.NDArray[Any], t: npt.NDArray[Any]) -> tuple[FloatArray, FloatArray, float, float]:
    """The trajectories' view: lower and upper corner (m), axes' width and height (in),
    zoomed to what the nodes travelled (the base included), not the whole map."""
    xy = pose[:, :, :2].reshape(-1, 2) if t.size else pose[:0, 0, :2]
    lo = xy.min(axis=0) if xy.size else np.zeros(2)
    hi = xy.max(axis=0) if xy.size else np.ones(2)
    margin = max(1.5, 0.04 * float(np.max(hi - lo)))
    lo, hi = lo - margin, hi + margin
    span = hi - lo
    plot_w_in = 10.0  # the axes' width; the legend stands to its right
    plot_h_in = float(np.clip(plot_w_in * span[1] / span[0], 3.0, 8.0))
    grow = span[0] * plot_h_in / plot_w_in - span[1]  # > 0: widen y to the axes' shape
    if grow > 0:
        lo[1], hi[1] = lo[1] - grow / 2, hi[1] + grow / 2
    else:
        lo[0], hi[0] = lo[0] + grow * plot_w_in / plot_h_in / 2, hi[0] - grow * plot_w_in / plot_h_in / 2
    return lo, hi, plot_w_in, plot_h_in


def _draw_snapshots(ax: Any, tr: Mapping[str, npt.NDArray[Any]], col: Sequence[Any], bi: int, ai: int,
                    snapshots: int) -> None:
    """Positions and radio links at ``snapshots`` instants, later ones darker; the agent's
    instants annotated (``bi``, ``ai``: the base's and the agent's index)."""
    t = tr["t_s"]
    pose = tr["pose"]
    n = len(tr["ids"])
    ks = np.linspace(0, t.size - 1, snapshots).round().astype(int)
    movers = [i for i in range(n) if i != bi]
    for s, k in enumerate(ks):
        shade = 0.25 + 0.75 * s / max(1, snapshots - 1)
        m = unpack_links(tr["links"][k], n)
        ii, jj = np.nonzero(np.triu(m, 1))
        for a, b in zip(ii.tolist(), jj.tolist(), strict=True):
            ax.plot([pose[k, a, 0], pose[k, b, 0]], [pose[k, a, 1], pose[k, b, 1]],
                    color=LINK_COLOUR, lw=0.6, alpha=0.6 * shade, zorder=1)
        ax.scatter(pose[k, movers, 0], pose[k, movers, 1], c=[col[i] for i in movers], s=16,
                   edgecolors="black", linewidths=0.3, alpha=shade, zorder=3)
        ax.annotate(f"t={t[k]:.0f} s", (pose[k, ai, 0], pose[k, ai, 1]),
                    textcoords="offset points", xytext=(4, 6 + 9 * s), fontsize=7,
                    arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "gray"})


def loss_figure(lost_per_s: npt.NDArray[np.int64], title: str) -> Any:
    """Telemetry packets lost per second."""
    fig = _figure(10.0, 3.2)
    ax = fig.subplots()
    secs = np.arange(lost_per_s.size)
    ax.bar(secs, lost_per_s, width=1.0, color="tab:red")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("packets lost / s")
    ax.set_title(f"{title}: agent telemetry packets lost per second")
    ax.set_xlim(0, max(1, lost_per_s.size))
    return fig


def _shade_agent(axes: Sequence[Any], t: FloatArray, agent_role: npt.NDArray[Any]) -> list[Any]:
    """Shade on every axis where the agent waits and where it is cut off; the legend
    handles of what was shaded."""
    from matplotlib.patches import Patch

    handles = []
    cut = np.isin(agent_role, (int(Role.AGENT_HALTED), int(Role.AGENT_RETURNING)))
    for mask, (colour, alpha), label in (
            (agent_role == int(Role.AGENT_WAITING), WAIT_SHADE, "agent waits"),
            (cut, CUT_SHADE, "agent cut off (halted, returning)")):
        sp = spans(mask, t)
        for a in axes:
            for s0, s1 in sp:
                a.axvspan(s0, s1, color=colour, alpha=alpha, lw=0, zorder=0)
        if sp:
            handles.append(Patch(color=colour, alpha=alpha, lw=0, label=label))
    return handles


def distance_hops_figure(tr: Mapping[str, npt.NDArray[Any]], title: str,
                         ranges: LinkRanges | None = None) -> Any:
    """Agent's distance from the base and hop count; the length of each link of its
    route against ``r_max`` and the hold distance."""
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    kinds = [str(k) for k in tr["kinds"]]
    t = tr["t_s"]
    pose = tr["pose"]
    ai, bi = kinds.index("agent"), kinds.index("base")
    dist = np.hypot(pose[:, ai, 0] - pose[:, bi, 0], pose[:, ai, 1] - pose[:, bi, 1])
    hops = tr["hops_to_base"][:, ai].astype(float)
    hops[hops < 0] = np.nan
    links = route_link_lengths(tr)
    fig = _figure(11.0, 6.4)
    ax, al = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [1, 1]})
    shaded = _shade_agent((ax, al), t, tr["role"][:, ai])
    ax.plot(t, dist, color="tab:blue", label="agent-base distance")
    ax.set_ylabel("agent-base distance (m)", color="tab:blue")
    handles = [*ax.get_lines()]
    ax2 = ax.twinx()
    handles += ax2.step(t, hops, where="post", color="tab:orange", label="hops agent -> base")
    ax2.set_ylabel("hops agent -> base\n(own table)", color="tab:orange")
    ax2.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax2.set_ylim(0, max(2.0, float(np.nanmax(hops)) + 1.0) if np.isfinite(hops).any() else 2.0)
    ax.set_title(f"{title}: agent distance from the base and route hop count (gap = no route)")

    used = [k for k in range(links.shape[1]) if np.isfinite(links[:, k]).any()]
    for k in used:
        al.plot(t, links[:, k], lw=1.0, color=ROBOT_COLOURS[k % len(ROBOT_COLOURS)],
                label="link 1 (the agent's)" if k == 0 else f"link {k + 1}")
    al.set_xlabel("time (s)")
    al.set_ylabel("link length (m)")
    al.set_title("length of each link of the agent's route, counted from the agent")
    if ranges is not None:
        for a in (ax, al):
            a.axhline(ranges.r_max_m, color="tab:red", ls="--", lw=1.0,
                      label=f"r_max {ranges.r_max_m:g} m")
            if ranges.hold_m is not None and a is al:
                a.axhline(ranges.hold_m, color="tab:red", ls=":", lw=1.0,
                          label=f"hold {ranges.hold_m:g} m")
        handles.append(Line2D([], [], color="tab:red", ls="--", lw=1.0,
                              label=f"r_max {ranges.r_max_m:g} m"))
        top = max(ranges.r_max_m, float(np.nanmax(links)) if used else 0.0)
        al.set_ylim(0.0, 1.3 * top)  # room above r_max for the legend
    ax.legend(handles=handles + shaded, fontsize=8, loc="upper left")
    al.legend(fontsize=8, loc="upper left", ncol=max(1, min(6, len(used) + 2)))
    return fig


def roles_figure(tr: Mapping[str, npt.NDArray[Any]], title: str, max_nodes: int = 24) -> Any:
    """One axis per node (the base left out): its role against time, the y axis
    listing the roles its kind can take (and any other it took, never hidden; -1, a
    testbed node with no fresh status, is ``unknown``)."""
    ids = [str(x) for x in tr["ids"]]
    kinds = [str(x) for x in tr["kinds"]]
    t = tr["t_s"]
    col = node_colours(kinds)
    show = [i for i in range(len(ids)) if kinds[i] != "base"][:max_nodes]
    levels = []
    for i in show:
        taken = {int(v) for v in np.unique(tr["role"][:, i])}
        allowed = [int(r) for r in ROLES_BY_KIND.get(kinds[i], tuple(Role))]
        levels.append(allowed + sorted(taken - set(allowed)))
    row_in = [0.18 * len(lv) + 0.3 for lv in levels]
    fig = _figure(11.0, sum(row_in) + 1.0)
    axes = fig.subplots(len(show), 1, sharex=True, squeeze=False,
                        gridspec_kw={"height_ratios": row_in})[:, 0]
    for a, i, lv in zip(axes, show, levels, strict=True):
        index = {v: k for k, v in enumerate(lv)}
        y = np.array([index[int(v)] for v in tr["role"][:, i]], dtype=float)
        a.step(t, y, where="post", color=col[i], lw=1.5)
        a.set_yticks(range(len(lv)))
        a.set_yticklabels([Role(v).name if v >= 0 else "unknown" for v in lv], fontsize=7)
        a.set_ylim(-0.6, len(lv) - 0.4)
        a.grid(True, axis="y", alpha=0.3)
        a.set_ylabel(ids[i], rotation=0, ha="right", va="center", fontsize=9, labelpad=12)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{title}: role of each node against time")
    return fig


def lay_out(fig: Any) -> None:
    """Place the axes of a figure the ``*_figure`` functions built (as saved)."""
    if fig.get_layout_engine() is None:
        fig.tight_layout()
