"""The short mission in the testbed (base, 2 support robots, agent; straight 60 m
corridor; real olsrd, the robots' routing daemon, from the shipped configs/olsrd.conf;
manetd, telemetry and logger), and the same with faults on a relay.

The short mission runs once, with an outsider on the mesh (no key, hears every
frame): it replays recorded beacons from their senders' addresses, forges beacons and
telemetry, and floods the daemons' UDP ports. Four tests assert on that one run
(:func:`short_mission`): the mission is what the short mission asks of itself
(reach, loss, report, the daemons' recordings), the logger's hop counts are the
agent's route's, the base's team view shows every
robot where it is, and every datagram the outsider sent was counted by reason
where it landed, none of it in the base's loss count. babeld runs the three-node test
here and the full corridor in ``make testbed``. Each run takes about three to four
minutes of real time; the fault run (:func:`fault_mission`) goes on in a thread beside
the short mission (each in its own namespaces, with its own processes), so the two
take the time of one."""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from manetd.daemon.config_sections import DEFAULT_BEACON_PORT
from manetd.recording.reader import read_recording
from manetd.telemetry.store import PacketStore
from manetd.testbed.procs import ManagedProcess
from manetd.testbed.run_start import TELEMETRY_PORT

pytestmark = pytest.mark.netns

DAEMON = "olsrd"
"""The routing daemon of these missions: the robots'."""
BAD_MAC_FAMILY = ("bad_mac", "undersized", "oversized")
"""What a datagram made without the team key is refused as."""
STALE = ("replayed", "too_old", "stale", "too_far_ahead", "unknown_session", "stale_reply", "reply_limited")
"""What a recorded datagram of the team's is refused as."""


@dataclass(frozen=True)
class ShortMission:
    """What the tests ask of the one short mission with an outsider."""

    finished: bool
    view: dict[str, Any]
    """The base's live team view 60 s into the mission, as a browser asks it."""
    truth: dict[str, tuple[float, float]]
    """Each node's true position (m) then."""
    metrics: dict[str, Any]
    report: Path
    outsider_exit: int | None
    outsider_log: str
    sent: dict[str, dict[str, int]]
    """The outsider's counts: victim address -> what it sent there."""
    rejected: dict[str, dict[str, int]]
    """Each node's ``rejected`` counts from its status at the end."""
    victims: dict[str, str]
    """Address -> node."""
    base_addr: str
    logger_rejects: dict[str, int]
    logger_runs: int
    outsider_seqs: set[int]
    """Sequence numbers the logger stored from the outsider's address."""
    own_seqs: set[int]
    own_hops: list[tuple[int, int | None]]
    """Send time (ns) and stored hop count of each row the logger stored from the agent."""


@dataclass(frozen=True)
class FaultMission:
    """What the fault test asks of its run (``testbed_short_faults``)."""

    run: Any
    """The TestbedRun, finished; closed after the module's last test."""
    finished: bool
    done: dict[str, dict[str, Any]]
    """Each fault's record by action."""
    relayed: list[str]
    """The robot each process fault hit."""
    alive_before_stop: dict[str, bool]
    relay_routes: dict[str, str]
    """The routes of the robot whose routing daemon was restarted, at the end."""
    metrics: dict[str, Any]
    report: Path


def run_fault_mission(run: Any, out: Path) -> FaultMission:
    """Start ``run``, run its mission, stop it and write its report under ``out``."""
    run.start()
    finished = run.run_mission()
    relayed = [f["node"] for f in run.acc.faults_done if f["node"] is not None]
    done = {f["action"]: f for f in run.acc.faults_done}
    alive_before_stop = {p.name: p.alive for p in run._procs()}
    relay_routes = run.mesh_routes(relayed[0]) if relayed else {}  # the restarted olsrd's, at the end
    m = run.finish()
    report = run.write_report(m, out / "report", plots=False)  # kept for a failure's post-mortem
    return FaultMission(run=run, finished=finished, done=done, relayed=relayed,
                        alive_before_stop=alive_before_stop, relay_routes=relay_routes,
                        metrics=m, report=report)


@pytest.fixture(scope="module")
def fault_mission(make_module_run: Callable[..., Any],
                  tmp_path_factory: pytest.TempPathFactory) -> Iterator[Future[FaultMission]]:
    """The fault run (:func:`run_fault_mission`) in a thread of its own: started before
    the short mission (which asks for this fixture), it runs at the same time; its
    test waits for the result. Torn down after the module: the thread has ended."""
    run = make_module_run("testbed_short_faults", daemon=DAEMON)
    with ThreadPoolExecutor(1, thread_name_prefix="fault-mission") as pool:
        yield pool.submit(run_fault_mission, run, tmp_path_factory.mktemp("faults"))


@pytest.fixture(scope="module")
def short_mission(make_module_run: Callable[..., Any], fault_mission: Future[FaultMission],
                  tmp_path_factory: pytest.TempPathFactory) -> ShortMission:
    run = make_module_run("testbed_short", daemon=DAEMON)
    tmp = tmp_path_factory.mktemp("short")
    run.start()
    assert run.mesh is not None and run.poller is not None
    ns, outsider_addr = run.mesh.add_outsider()
    victims = {run.mesh.address(n): n for n in run.ids}
    base_addr = run.mesh.address(run.base)
    counts, log = tmp / "outsider.json", tmp / "outsider.log"
    outsider = ManagedProcess(
        name="outsider", ns=ns, record=run.mesh.record, log_path=log,
        cmd=[sys.executable, "-m", "manetd.testbed.outsider", "--victims", ",".join(victims),
             "--beacon-port", str(DEFAULT_BEACON_PORT), "--telemetry", f"{base_addr}:{TELEMETRY_PORT}",
             "--rate-hz", "20", "--replay-age-s", "2", "--counts", str(counts)])
    # the live team view at the base, asked as a browser asks it (HTTP from the base's
    # namespace) on a thread while the mission runs: 60 s in, with the agent on its way
    seen: list[tuple[dict[str, Any], dict[str, tuple[float, float]]]] = []

    def ask() -> None:
        while run.mission_s < 60.0:
            time.sleep(0.2)
        view = run.team_view()
        with run.world.lock:
            truth = {n: (run.world.world.pose(n).x_m, run.world.world.pose(n).y_m) for n in run.ids}
        seen.append((view, truth))

    asker = threading.Thread(target=ask, daemon=True)
    outsider.start()
    asker.start()
    try:
        finished = run.run_mission()
        asker.join(10.0)
        ex = outsider.stop()
        run.run_until(None, 2.0)  # the daemons read the last datagrams, the status catches up
        status = {n: run.poller.latest(n) or {} for n in run.ids}
    finally:
        outsider.stop()
    assert seen, "the view was not asked"
    view, truth = seen[0]
    m = run.finish()
    report = run.write_report(m, tmp / "report", plots=False)
    with PacketStore.open_readonly(run.db) as store:
        rejects = store.reject_counts()
        infos = store.runs()
        rows = [r for info in infos for r in store.iter_packets(info.run_id)]
    return ShortMission(
        finished=finished, view=view, truth=truth, metrics=m, report=report,
        outsider_exit=None if ex is None else ex.returncode, outsider_log=log.read_text()[-2000:],
        sent=json.loads(counts.read_text())["sent"] if counts.exists() else {},
        rejected={n: dict(st.get("rejected") or {}) for n, st in status.items()},
        victims=victims, base_addr=base_addr, logger_rejects=rejects, logger_runs=len(infos),
        outsider_seqs={r[2] for r in rows if str(r[10]).startswith(f"{outsider_addr}:")},
        own_seqs={r[2] for r in rows if not str(r[10]).startswith(f"{outsider_addr}:")},
        own_hops=[(int(str(r[3])), None if r[11] is None else int(str(r[11]))) for r in rows
                  if not str(r[10]).startswith(f"{outsider_addr}:")])


def test_short_mission_reaches_55_m_with_low_loss(short_mission: ShortMission) -> None:
    m, report = short_mission.metrics, short_mission.report
    print(json.dumps({k: m[k] for k in ("max_agent_distance_m", "packets_sent", "packets_lost",
                                        "loss_ratio", "longest_outage_s", "physics_rate_hz",
                                        "link_updates", "sim_time_s", "routing_daemon")}))
    assert short_mission.finished, "the agent never reached its last waypoint"
    assert not m["crashes"], m["crashes"]
    assert m["routing_daemon"] == DAEMON
    assert m["max_agent_distance_m"] >= 55.0
    # ~110 s of mission at 10 Hz: the logger heard a real run, and lost at most 5 %
    assert m["packets_sent"] >= 800
    assert m["loss_ratio"] <= 0.05, m["logger"]
    assert m["physics_rate_hz"] >= 20.0
    # the report is the simulator's plus the logger's and the logs
    saved = json.loads((report / "metrics.json").read_text())
    assert saved["max_agent_distance_m"] == pytest.approx(m["max_agent_distance_m"])
    assert (report / "trace.npz").exists() and (report / "telemetry.npz").exists()
    assert list((report / "loss").glob("*-summary.json"))
    assert (report / "logs" / "manetd-agent.log").exists()
    assert (report / "logs" / f"{DAEMON}-agent.log").exists()
    # every daemon recorded itself, and manetd report of the recordings and the
    # logger's database gives the testbed's figures: the same database and code for
    # the telemetry; poses are the daemons' odometry (the world's truth here), the
    # route fraction counts the agent's own first hop (here the status's, polled)
    files = list((report / "recordings").rglob("*.mcap"))
    assert {f.parent.name for f in files} == set(short_mission.truth), files
    rec = saved["from_recordings"]
    assert "error" not in rec, rec
    print(json.dumps({k: (rec[k], m[k]) for k in ("max_agent_distance_m", "route_fraction",
                                                  "connected_fraction", "help_requests")}))
    for key in ("packets_sent", "packets_lost", "loss_ratio", "longest_outage_s", "help_requests",
                "outbound_end"):
        assert rec[key] == m[key], key
    # the reach: the truth at every physics step (50 Hz) against every record of the
    # agent's odometry (20 Hz, instants of the same truth): what 20 Hz misses of the turn
    assert rec["max_agent_distance_m"] == pytest.approx(m["max_agent_distance_m"], abs=0.01)
    assert rec["route_fraction"] == pytest.approx(m["route_fraction"], abs=0.02)
    assert (report / "recorded" / "metrics.json").exists()


def test_the_logger_counts_the_hops_of_the_agents_route(short_mission: ShortMission) -> None:
    # each datagram's hop count from its TTL against the route's hop count the
    # recordings give when it was sent (the kernels forward along the daemons' routes)
    from manetd.recording.reader import read_recordings
    from manetd.telemetry.mission_report import build_trace, join

    m = join(list(read_recordings([short_mission.report / "recordings"])))
    trace, t0_ns = build_trace(m)
    tr = trace.arrays()
    route = tr["hops_to_base"][:, list(tr["ids"]).index(m.agent)]
    send = np.array([t for t, _ in short_mission.own_hops], dtype=np.int64)
    stored = np.array([-1 if h is None else h for _, h in short_mission.own_hops])
    k = np.clip(np.searchsorted(tr["t_s"], (send - t0_ns) / 1e9, side="right") - 1, 0, route.size - 1)
    agree = float(np.mean(stored == route[k]))
    by_hops = {int(h): int(np.sum(stored == h)) for h in np.unique(stored)}
    print(json.dumps({"datagrams_by_hops": by_hops, "agree_with_route": agree}))
    assert stored.min() >= 1, by_hops  # every datagram's TTL gave a hop count
    assert set(by_hops) >= {1, 2}, by_hops  # the chain relayed for part of the way
    assert agree >= 0.9, (agree, by_hops)


def test_the_team_view_at_the_base_shows_every_robot_where_it_is(short_mission: ShortMission) -> None:
    # every robot and the agent where the world had it, heard within the last second
    view, truth = short_mission.view, short_mission.truth
    base = short_mission.victims[short_mission.base_addr]
    movers = [n for n in truth if n != base]
    assert sorted(view["nodes"]) == sorted(movers), view
    errors = {}
    for n in movers:
        e = view["nodes"][n]
        errors[n] = math.hypot(e["x_m"] - truth[n][0], e["y_m"] - truth[n][1])
        assert errors[n] < 0.5, (n, e, truth[n])
        assert e["age_s"] < 1.0 and e["hop_to_base"] is not None, e
    print("view at 60 s: position error (m)", errors)
    assert view["refused"] == {} and view["accepted"] > 2 * len(movers) * 50
    # the base recorded its view
    [teamview] = (short_mission.report / "recordings" / base).glob("teamview-*.mcap")
    assert len(read_recording(teamview).topic("/team")) >= view["accepted"]


def test_an_outsider_replaying_forging_and_flooding_is_counted_and_changes_nothing(
        short_mission: ShortMission) -> None:
    s = short_mission
    print(json.dumps({"outsider": s.sent}))
    assert s.outsider_exit == 0, s.outsider_log
    # every daemon refused all it got: what had no key as such, the recordings as stale
    for addr, node in s.victims.items():
        got, rejected = s.sent[addr], s.rejected[node]
        why = json.dumps({"node": node, "rejected": rejected, "sent": got})
        assert got.get("replay", 0) > 100 and got["forged"] > 100 and got["flood"] > 100, why
        assert sum(rejected.get(r, 0) for r in BAD_MAC_FAMILY) == got["forged"] + got["flood"], why
        assert sum(rejected.get(r, 0) for r in STALE) >= got["replay"], why
        assert not any(k.endswith("send_error") for k in got), got
    # the logger stored nothing of the outsider's but copies of what it had anyway
    tele = s.sent[s.base_addr]
    assert s.logger_runs == 1  # no run of the outsider's making
    assert tele["telemetry_replay"] > 100 and tele["telemetry_forged"] > 200, tele
    assert s.logger_rejects.get("bad_mac", 0) == tele["telemetry_forged"], s.logger_rejects
    filled = sorted(s.outsider_seqs - s.own_seqs)
    assert not filled, f"the outsider filled losses: {filled[:10]}"


def test_faults_on_a_relay_no_crash_mission_finishes(fault_mission: Future[FaultMission]) -> None:
    # testbed_short_faults.yaml: the same mission with the faults the simulator runs
    # too (tests/sim/test_faults.py). From ~87 s a support robot relays the agent's
    # traffic (the direct link is gone): each process fault waits for, and hits, the
    # robot on the path at that moment. Its olsrd restarted, the relay's routes come
    # back and the mission goes on through it.
    fm = fault_mission.result()
    run, finished, relayed, done = fm.run, fm.finished, fm.relayed, fm.done
    assert set(done) == {"restart_routing", "kill_manetd", "mesh_loss", "mesh_loss_clear"}, done
    # every link in range really dropped >= 20 % of frames while the fault lasted
    assert done["mesh_loss"]["min_loss_percent_in_range"] >= 20
    alive_before_stop, relay_routes, m = fm.alive_before_stop, fm.relay_routes, fm.metrics
    print(fm.report, json.dumps({k: m[k] for k in ("max_agent_distance_m", "mission_finished",
                                                   "loss_ratio", "faults", "crashes", "sim_time_s")}))
    assert finished, "the agent never reached its last waypoint"
    assert all(alive_before_stop.values()), alive_before_stop
    assert not m["crashes"], m["crashes"]
    assert m["routing_daemon"] == DAEMON
    relay_b, relay_m = relayed
    # both faults hit a robot its daemon said was on the agent's path right then
    assert done["restart_routing"]["node_on_path"] and done["kill_manetd"]["node_on_path"], done
    assert run.routing[relay_b].starts == 2
    assert run.mesh.address(run.base) in relay_routes, relay_routes  # it routes again
    mexits = m["process_exits"][f"manetd-{relay_m}"]
    assert [e["signal"] for e in mexits] == [signal.SIGKILL, signal.SIGTERM]
    assert mexits[1]["returncode"] == 0  # the restarted daemon ran to the end and stopped cleanly
    # the killed daemon's wheels were stopped (as the unit's ExecStopPost= does), and
    # the one started again with the same configuration took up its pose from its
    # state file and the encoders: within a few cm and degrees of the truth
    assert run.manetd[relay_m].posts[0] == 0
    kill = done["kill_manetd"]
    assert kill.get("resumed") is True, kill  # missing: the new daemon never answered
    assert kill["restart_pose_error_m"] < 0.1 and kill["restart_heading_error_deg"] < 3.0, kill
    assert m["max_agent_distance_m"] >= 55.0
