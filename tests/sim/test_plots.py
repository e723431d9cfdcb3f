"""The report's plots say what a reader needs: checked on the matplotlib objects of a
short real run (testbed_short, 100 s: the agent waits once at its hold distance and
its route grows to two hops), not on pixels."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from matplotlib.colors import to_rgb

from manetd.mission.role import ROLES_BY_KIND, Role
from manetd.sim.plots import (
    AGENT_COLOUR,
    LinkRanges,
    distance_hops_figure,
    lay_out,
    roles_figure,
    route_link_lengths,
    scale_bar_m,
    spans,
    trajectories_figure,
)
from manetd.sim.runner import Simulation
from manetd.sim.scenario import load_scenario, with_overrides

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
Arrays = dict[str, npt.NDArray[Any]]


@pytest.fixture(scope="module")
def run() -> tuple[Arrays, Any]:
    loaded = with_overrides(load_scenario(SCENARIOS / "testbed_short.yaml"), duration_s=100.0)
    sim = Simulation(loaded)
    sim.run()
    return sim.trace.arrays(), loaded


def _agent(tr: Arrays) -> int:
    return [str(k) for k in tr["kinds"]].index("agent")


def _draw(fig: Any) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    lay_out(fig)
    canvas.draw()
    return canvas.get_renderer()


def test_roles_axes_list_only_what_the_node_can_be_and_labels_do_not_overprint(
        run: tuple[Arrays, Any]) -> None:
    tr, _ = run
    fig = roles_figure(tr, "t")
    renderer = _draw(fig)
    kinds = dict(zip([str(i) for i in tr["ids"]], [str(k) for k in tr["kinds"]], strict=True))
    axes = fig.axes
    assert [a.get_ylabel() for a in axes] == ["r1", "r2", "agent"]  # the base has no axis
    for a in axes:
        names = [t.get_text() for t in a.get_yticklabels()]
        assert names == [r.name for r in ROLES_BY_KIND[kinds[a.get_ylabel()]]]
        boxes = [t.get_window_extent(renderer) for t in a.get_yticklabels()]
        assert min(b.height for b in boxes) >= 8.0  # px at the saved dpi
        for lower, upper in itertools.pairwise(boxes):
            assert upper.y0 >= lower.y1  # stacked, none on top of another
    # the line sits at the row of the role the node had
    agent_line = axes[2].get_lines()[0]
    rows = {r: k for k, r in enumerate(ROLES_BY_KIND["agent"])}
    ai = _agent(tr)
    expect = [rows[Role(v)] for v in tr["role"][:, ai]]
    assert list(agent_line.get_ydata()) == expect
    assert Role.AGENT_WAITING in set(tr["role"][:, ai].tolist())


def test_roles_of_a_testbed_node_with_no_status_show_as_unknown(run: tuple[Arrays, Any]) -> None:
    # the testbed's trace has -1 where a node had no fresh status (tracemetrics.status_row)
    tr, _ = run
    tr = dict(tr)
    role = tr["role"].copy()
    ai = _agent(tr)
    role[:10, ai] = -1
    tr["role"] = role
    fig = roles_figure(tr, "t")
    a = fig.axes[2]
    names = [t.get_text() for t in a.get_yticklabels()]
    assert names == [r.name for r in ROLES_BY_KIND["agent"]] + ["unknown"]
    assert list(a.get_lines()[0].get_ydata())[:10] == [len(names) - 1] * 10


def test_trajectories_show_links_base_r_max_and_the_travelled_area(run: tuple[Arrays, Any]) -> None:
    from matplotlib.patches import Circle
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    tr, loaded = run
    ranges = LinkRanges.of(loaded.brain_params)
    fig = trajectories_figure(tr, loaded.world_map.walls, "t", ranges)
    _draw(fig)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "radio link (at the instants)" in labels and "base" in labels
    assert "r_max = 28 m round the base" in labels
    base = tr["pose"][0, 0, :2]
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(circles) == 1 and circles[0].get_radius() == 28.0
    assert np.allclose(circles[0].center, base)
    bars = [a for a in ax.artists if isinstance(a, AnchoredSizeBar)]
    assert len(bars) == 1
    # the base marker is drawn above every snapshot dot, and no dot lies on it
    base_line = next(ln for ln in ax.get_lines() if ln.get_label() == "base")
    dots = ax.collections
    assert dots and all(base_line.get_zorder() > c.get_zorder() for c in dots)
    assert all(np.min(np.hypot(*(c.get_offsets() - base).T)) > 0.5 for c in dots)
    # the agent's colour is far from every robot's
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    agent = np.array(to_rgb(lines["agent"].get_color()))
    assert np.allclose(agent, to_rgb(AGENT_COLOUR))
    for r in ("r1", "r2"):
        assert np.linalg.norm(agent - np.array(to_rgb(lines[r].get_color()))) > 0.3
    # zoomed to where the nodes went (the agent reached ~30 m of the 60 m corridor)
    x_end = float(tr["pose"][:, :, 0].max())
    assert x_end < 35.0
    assert ax.get_xlim()[1] < x_end + 5.0
    walls = loaded.world_map.walls
    assert float(np.max(walls[:, [0, 2]])) > ax.get_xlim()[1] + 20.0


def test_distance_hops_show_r_max_the_agent_waiting_and_each_link(run: tuple[Arrays, Any]) -> None:
    from matplotlib.patches import Rectangle

    tr, loaded = run
    ranges = LinkRanges.of(loaded.brain_params)
    fig = distance_hops_figure(tr, "t", ranges)
    _draw(fig)
    top, links_ax = fig.axes[0], fig.axes[1]

    def hlines(a: Any) -> set[float]:
        return {float(ln.get_ydata()[0]) for ln in a.get_lines()
                if len(set(np.asarray(ln.get_ydata(), dtype=float))) == 1 and
                ln.get_xdata()[0] == 0 and ln.get_xdata()[-1] == 1}

    assert 28.0 in hlines(top) and 28.0 in hlines(links_ax)
    assert ranges.hold_m is not None and ranges.hold_m in hlines(links_ax)
    # shading exactly where the agent waits
    t = tr["t_s"]
    ai = _agent(tr)
    waiting = spans(tr["role"][:, ai] == int(Role.AGENT_WAITING), t)
    assert waiting
    gold = [p for p in links_ax.patches if isinstance(p, Rectangle) and
            np.allclose(p.get_facecolor()[:3], to_rgb("gold"))]
    drawn = sorted((p.get_x(), p.get_x() + p.get_width()) for p in gold)
    assert np.allclose(drawn, waiting)
    assert "agent waits" in [x.get_text() for x in top.get_legend().get_texts()]
    # per-link lengths: one hop is the agent-base distance; two hops add up to at least it
    lines = {ln.get_label(): np.asarray(ln.get_ydata(), dtype=float) for ln in links_ax.get_lines()}
    l1, l2 = lines["link 1 (the agent's)"], lines["link 2"]
    pose = tr["pose"].astype(float)
    dist = np.hypot(*(pose[:, ai, :2] - pose[:, 0, :2]).T)
    hops = tr["hops_to_base"][:, ai]
    one, two = hops == 1, hops == 2
    assert one.any() and two.any()
    assert np.allclose(l1[one], dist[one]) and np.isnan(l2[one]).all()
    assert np.all(l1[two] + l2[two] >= dist[two] - 1e-6)
    assert float(np.nanmax(l1)) <= 28.0 + 0.5  # the controller kept it within r_max


def test_route_link_lengths_follow_each_nodes_first_hop() -> None:
    # base (0, 0), r1 (3, 4), r2 (6, 8), agent (6, 0); 3 ticks
    pose = np.array([[[0, 0, 0], [3, 4, 0], [6, 8, 0], [6, 0, 0]]] * 3, dtype=np.float32)
    hb = np.array([[-1, 0, 1, 2],     # agent -> r2 -> r1 -> base
                   [-1, 0, 1, -1],    # agent without a route
                   [-1, 2, 1, 1]],    # agent -> r1 <-> r2: a loop, never at the base
                  dtype=np.int16)
    tr = {"kinds": np.array(["base", "robot", "robot", "agent"]), "pose": pose, "hop_to_base": hb}
    out = route_link_lengths(tr)
    assert out.shape == (3, 3)
    assert np.allclose(out[0], [8.0, 5.0, 5.0])
    assert np.isnan(out[1]).all()
    assert np.allclose(out[2], [5.0, 5.0, 5.0])  # cut after N - 1 links


def test_spans_end_at_the_next_sample() -> None:
    t = np.arange(6, dtype=float)
    assert spans(np.array([0, 1, 1, 0, 0, 1], dtype=bool), t) == [(1.0, 3.0), (5.0, 5.0)]
    assert spans(np.zeros(0, dtype=bool), t[:0]) == []


def test_a_short_run_labels_its_scale_bar_with_its_own_length(run: tuple[Arrays, Any]) -> None:
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    tr, loaded = run
    ranges = LinkRanges.of(loaded.brain_params)
    for ticks, bar, circle in ((20, "1 m", "r_max = 28 m round the base (beyond this view)"),
                               (tr["t_s"].size, "5 m", "r_max = 28 m round the base")):
        fig = trajectories_figure({k: v[:ticks] if v.ndim and k not in ("ids", "kinds") else v
                                   for k, v in tr.items()}, loaded.world_map.walls, "t", ranges)
        _draw(fig)
        ax = fig.axes[0]
        (sb,) = [a for a in ax.artists if isinstance(a, AnchoredSizeBar)]
        # the bar's label is its length: not r_max's beside it, as if the bar were r_max
        assert sb.txt_label.get_text() == bar
        assert circle in [t.get_text() for t in ax.get_legend().get_texts()]


def test_the_scale_bar_is_r_max_when_it_fits_else_a_round_length_that_does() -> None:
    assert scale_bar_m(25.0, 85.0) == 25.0
    assert scale_bar_m(25.0, 8.0) == 2.0  # an 8 s run: 25 m would leave the view
    assert scale_bar_m(28.0, 30.0) == 5.0
