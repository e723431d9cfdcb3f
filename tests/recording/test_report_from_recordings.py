"""``manetd report`` from recordings reproduces the metrics of the same run: a
simulated mission whose every node is recorded by the daemon's own recorder
(``manetd.daemon.recorder.Recorder``, fed what each Brain was given and said),
then reported from the files."""

from __future__ import annotations

import asyncio
import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from manetd.daemon.config import DaemonConfig
from manetd.daemon.config_sections import NodeSection, TeamSection
from manetd.daemon.recorder import Recorder
from manetd.mission.role import Role
from manetd.recording.reader import read_recording
from manetd.recording.section import RecordingSection
from manetd.sim.plot_files import PLOT_FILES
from manetd.sim.runner import Simulation
from manetd.sim.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
T0_NS = 1_800_000_000 * 10**9  # the recordings' wall clock at mission time 0


@dataclasses.dataclass
class _Out:
    role: Role
    on_path: bool
    predecessor: str | None = None
    successor: str | None = None
    vx_mps: float = 0.0
    vy_mps: float = 0.0


@dataclasses.dataclass
class _Parts:
    decider: Any
    laser: Any = None
    localizer: Any = None


class SimNode:
    """One simulated node as the recorder sees a daemon after its tick."""

    def __init__(self, sim: Simulation, i: int) -> None:
        self.sim, self.i = sim, i
        self.node = sim.ids[i]
        self.parts = _Parts(sim.controllers[i])
        self.wheel_cmd_mps = (0.0, 0.0)
        self.laser_state = "none"
        self.healthy = True
        self.errors: dict[str, int] = {}
        self.task_failures: dict[str, str] = {}
        self.pose = sim.world.pose(self.node)
        """The pose the Brain was given this tick (taken before the world moves)."""

    @property
    def last(self) -> _Out:
        return _Out(Role(self.sim.roles[self.i]), self.sim.on_path[self.i])

    @property
    def route_view(self) -> Any:
        return self.sim.routing.route_view(self.node)

    @property
    def ticks_done(self) -> int:
        return self.sim.tick


def _record_mission(tmp: Path, duration_s: float) -> tuple[Simulation, dict[str, Any], list[Path]]:
    loaded = load_scenario(SCENARIOS / "testbed_short.yaml")
    loaded = dataclasses.replace(loaded, scenario=dataclasses.replace(loaded.scenario, duration_s=duration_s))
    sim = Simulation(loaded, seed=1)
    roster = {n: f"10.42.0.{k + 1}" for k, n in enumerate(sim.ids)}
    recorders, nodes = [], []
    for i, node in enumerate(sim.ids):
        cfg = DaemonConfig(node=NodeSection(node, sim.kinds[i]),  # type: ignore[arg-type]
                           team=TeamSection(sim.ids[0], sim.ids[-1], roster),
                           recording=RecordingSection(dir=str(tmp / node), queue_max=1 << 20))
        rec = Recorder(cfg, wall_ns=lambda: T0_NS + round(sim.now_s * 1e9))
        asyncio.run(rec.open())
        recorders.append(rec)
        nodes.append(SimNode(sim, i))
    sim.warm_up()
    n = round(loaded.scenario.duration_s / loaded.scenario.tick_s)
    while sim.tick < n:
        for view in nodes:
            view.pose = sim.world.pose(view.node)
        sim.step()
        for rec, view in zip(recorders, nodes, strict=True):
            rec.sample(view, sim.now_s)
    for rec in recorders:
        asyncio.run(rec.close())
        assert rec.dropped == 0 and rec.sample_errors == 0
    sim.wall_time_s = 1.0
    files = sorted(tmp.glob("*/*.mcap"))
    return sim, sim.metrics(), files


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Simulation, dict[str, Any], list[Path], Path]:
    tmp = tmp_path_factory.mktemp("rec")
    sim, metrics, files = _record_mission(tmp, 200.0)
    return sim, metrics, files, tmp


def test_report_rebuilds_the_runs_trace_and_metrics(
        recorded: tuple[Simulation, dict[str, Any], list[Path], Path], tmp_path: Path) -> None:
    sim, metrics, files, _ = recorded
    assert len(files) == len(sim.ids)
    assert all(read_recording(f).complete for f in files)
    out = tmp_path / "report"
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "report", *map(str, files), "--out", str(out),
                        "--map", str(SCENARIOS.parent / "maps" / "testbed_straight60.yaml"),
                        "--name", "testbed_short"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    got = json.loads((out / "metrics.json").read_text())
    for name in PLOT_FILES:
        assert (out / name).stat().st_size > 10_000, name
    # the trace, tick by tick: roles, path flags, first hops, hop counts and poses
    want = sim.trace.arrays()
    with np.load(out / "trace.npz") as z:
        tr = {k: z[k] for k in z.files}
    assert list(tr["ids"]) == list(want["ids"]) and list(tr["kinds"]) == list(want["kinds"])
    assert tr["t_s"].shape == want["t_s"].shape
    np.testing.assert_allclose(tr["t_s"], want["t_s"], atol=1e-9)
    for key in ("role", "on_path", "hop_to_base", "hop_to_agent", "hops_to_base"):
        np.testing.assert_array_equal(tr[key], want[key], err_msg=key)
    np.testing.assert_allclose(tr["pose"], want["pose"], atol=1e-5)
    # the metrics a trace determines, as the simulator computed them
    assert got["max_agent_distance_m"] == pytest.approx(metrics["max_agent_distance_m"], abs=1e-4)
    assert metrics["max_agent_distance_m"] > 30.0  # the agent went out
    assert got["route_fraction"] == pytest.approx(metrics["route_fraction"], abs=1e-12)
    assert got["heading_reversals_max_per_min"] == pytest.approx(metrics["heading_reversals_max_per_min"])
    assert got["help_requests"] == metrics["help_requests"] > 0
    assert got["outbound_end"] == metrics["outbound_end"]
    assert got["agent_back_at_start"] == metrics["agent_back_at_start"]
    # the simulator's final pose is after the last tick's move, a recording's the
    # last one the Brain was given: one tick of travel at most apart
    step_m = sim.scenario.speed_mps * sim.scenario.tick_s
    assert got["agent_final_distance_to_start_m"] == pytest.approx(
        metrics["agent_final_distance_to_start_m"], abs=step_m + 1e-4)
    assert got["sim_time_s"] == pytest.approx(metrics["sim_time_s"] - sim.scenario.tick_s, abs=1e-9)
    # what no recording holds is null, not made up
    assert got["collisions"] is None and got["min_clearance_m"] is None
    assert got["packets_sent"] is None


@pytest.mark.parametrize("period_s", [0.3, 0.7])
def test_the_reach_is_the_farthest_record_whatever_the_grid(
        recorded: tuple[Simulation, dict[str, Any], list[Path], Path], tmp_path: Path,
        period_s: float) -> None:
    # the agent turns at its far end between two samples of a coarse grid (as the
    # testbed's 0.2 s trace did, 2-6 cm short): the reach is taken from every record
    _, metrics, files, _ = recorded
    out = tmp_path / "report"
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "report", *map(str, files), "--out", str(out),
                        "--no-plots", "--period", str(period_s)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    got = json.loads((out / "metrics.json").read_text())
    with np.load(out / "trace.npz") as z:
        gridded = float(np.max(np.hypot(*(z["pose"][:, -1, :2] - z["pose"][:, 0, :2]).T)))
    assert gridded < metrics["max_agent_distance_m"] - 0.005  # the grid missed the far end
    assert got["max_agent_distance_m"] == pytest.approx(metrics["max_agent_distance_m"], abs=1e-4)


def test_a_damaged_recording_is_named_and_reported_up_to_the_damage(
        recorded: tuple[Simulation, dict[str, Any], list[Path], Path], tmp_path: Path) -> None:
    sim, _, files, _ = recorded
    agent_file = next(f for f in files if f.parent.name == sim.ids[-1])
    cut = tmp_path / agent_file.name
    data = agent_file.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    others = [f for f in files if f != agent_file]
    out = tmp_path / "report"
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "report", *map(str, others), str(cut),
                        "--out", str(out), "--no-plots", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert f"manetd report: {cut}: cut short after byte" in p.stderr
    got = json.loads((out / "metrics.json").read_text())
    entry = next(r for r in got["recordings"] if r["file"] == str(cut))
    assert entry["damage"] is not None and not entry["complete"]
    # the agent's states before the cut are all there: the trace still spans the run
    kept = read_recording(cut).topic("/state")
    assert kept and kept == read_recording(agent_file).topic("/state")[: len(kept)]


def test_recordings_of_another_team_or_no_recording_are_refused(
        recorded: tuple[Simulation, dict[str, Any], list[Path], Path], tmp_path: Path) -> None:
    _, _, files, _ = recorded
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a recording at all")
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "report", str(files[0]), str(junk),
                        "--out", str(tmp_path / "r")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and str(junk) in p.stderr and "not an MCAP recording" in p.stderr
    assert not (tmp_path / "r").exists()
    base_only = [f for f in files if f.parent.name == "base"]
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "report", *map(str, base_only),
                        "--out", str(tmp_path / "r")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and "no recording of agent" in p.stderr


def test_the_loss_database_gives_the_telemetry_figures(
        recorded: tuple[Simulation, dict[str, Any], list[Path], Path], tmp_path: Path) -> None:
    # the base's logger, had it heard what the simulated radio delivered
    from manetd.telemetry.store import PacketStore
    from manetd.telemetry.wire import TelemetryPacket

    sim, metrics, files, _ = recorded
    tel = sim.telemetry
    db = tmp_path / "telemetry.db"
    with PacketStore.open(db) as st:
        st.begin_session(0, "x", False)
        for seq, (t, why) in enumerate(zip(tel.send_s, tel.reason, strict=True)):
            if why < 0:
                ns = T0_NS + round(t * 1e9)
                st.add(TelemetryPacket(run_id=0x5EED, seq=seq, send_time_ns=ns), ns + 2_000_000, "agent")
        st.commit()
    out = tmp_path / "report"
    p = subprocess.run([sys.executable, "-m", "manetd.cli", "report", *map(str, files), "--loss-db", str(db),
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    got = json.loads((out / "metrics.json").read_text())
    # a logger cannot know of packets lost after the last one it received
    delivered = [k for k, why in enumerate(tel.reason) if why < 0]
    tail = len(tel.reason) - 1 - delivered[-1]
    assert metrics["packets_lost"] > 0
    assert got["packets_sent"] == metrics["packets_sent"] - tail
    assert got["packets_lost"] == metrics["packets_lost"] - tail
    assert got["loss_ratio"] == pytest.approx(got["packets_lost"] / got["packets_sent"])
    assert got["longest_outage_s"] == pytest.approx(metrics["longest_outage_s"], abs=0.11)
    assert (out / "loss").is_dir() and (out / "packet_loss.png").stat().st_size > 10_000
    # the logger's loss by distance is measured from where the base's recording puts it
    summary = json.loads((out / "loss" / "0000000000005eed-summary.json").read_text())
    assert summary["base_xy_m"] == pytest.approx(list(sim.scenario.base.position), abs=1e-6)
    with np.load(out / "telemetry.npz") as z:
        assert int(z["delivered"].sum()) == len(delivered)
