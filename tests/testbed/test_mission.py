"""The short mission in the testbed (base, 2 support robots, agent; straight 60 m
corridor; real babeld, the scenarios' routing daemon, manetd, telemetry and logger),
without and with faults on a relay. Each test takes about three to four minutes of
real time."""

from __future__ import annotations

import json
import math
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from manetd.recording.reader import read_recording

pytestmark = pytest.mark.netns


def test_short_mission_reaches_55_m_with_low_loss(make_run: Callable[..., Any],
                                                   tmp_path: Path) -> None:
    run = make_run("testbed_short")
    run.start()
    # the live team view at the base, asked as a browser asks it (HTTP from the base's
    # namespace) on a thread while the mission runs: 60 s in, with the agent on its way
    seen: list[tuple[dict[str, Any], dict[str, Any]]] = []

    def ask() -> None:
        while run.mission_s < 60.0:
            time.sleep(0.2)
        view = run.team_view()
        with run.world.lock:
            truth = {n: run.world.world.pose(n) for n in run.ids}
        seen.append((view, truth))

    asker = threading.Thread(target=ask, daemon=True)
    asker.start()
    assert run.run_mission(), "the agent never reached its last waypoint"
    asker.join(10.0)
    assert seen, "the view was not asked"
    view, truth = seen[0]
    # every robot and the agent where the world has it, heard within the last second
    movers = [n for n in run.ids if n != run.base]
    assert sorted(view["nodes"]) == sorted(movers), view
    errors = {}
    for n in movers:
        e = view["nodes"][n]
        errors[n] = math.hypot(e["x_m"] - truth[n].x_m, e["y_m"] - truth[n].y_m)
        assert errors[n] < 0.5, (n, e, truth[n])
        assert e["age_s"] < 1.0 and e["hop_to_base"] is not None, e
    print("view at 60 s: position error (m)", errors)
    assert view["refused"] == {} and view["accepted"] > 2 * len(movers) * 50
    m = run.finish()
    report = run.write_report(m, tmp_path / "report", plots=False)
    print(json.dumps({k: m[k] for k in ("max_agent_distance_m", "packets_sent", "packets_lost",
                                        "loss_ratio", "longest_outage_s", "physics_rate_hz",
                                        "link_updates", "sim_time_s")}))
    assert not m["crashes"], m["crashes"]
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
    # every daemon recorded itself, and manetd report of the recordings and the
    # logger's database gives the testbed's figures: the same database and code for
    # the telemetry; poses are the daemons' odometry (the world's truth here), the
    # route fraction counts the agent's own first hop (here the status's, polled)
    files = list((report / "recordings").rglob("*.mcap"))
    assert {f.parent.name for f in files} == set(run.ids), files
    rec = saved["from_recordings"]
    assert "error" not in rec, rec
    print(json.dumps({k: (rec[k], m[k]) for k in ("max_agent_distance_m", "route_fraction",
                                                  "connected_fraction", "help_requests")}))
    for key in ("packets_sent", "packets_lost", "loss_ratio", "longest_outage_s", "help_requests",
                "outbound_end"):
        assert rec[key] == m[key], key
    assert rec["max_agent_distance_m"] == pytest.approx(m["max_agent_distance_m"], abs=0.2)
    assert rec["route_fraction"] == pytest.approx(m["route_fraction"], abs=0.02)
    assert (report / "recorded" / "metrics.json").exists()
    # the base recorded its view
    [teamview] = (report / "recordings" / run.base).glob("teamview-*.mcap")
    assert len(read_recording(teamview).topic("/team")) >= view["accepted"]


def test_faults_on_a_relay_no_crash_mission_finishes(make_run: Callable[..., Any],
                                                    tmp_path: Path) -> None:
    # testbed_short_faults.yaml: the same mission with the faults the simulator runs
    # too (tests/sim/test_faults.py). From ~87 s a support robot relays the agent's
    # traffic (the direct link is gone): each process fault waits for, and hits, the
    # robot on the path at that moment.
    run = make_run("testbed_short_faults")
    run.start()
    finished = run.run_mission()
    relayed = [f["node"] for f in run.acc.faults_done if f["node"] is not None]
    done = {f["action"]: f for f in run.acc.faults_done}
    assert set(done) == {"restart_routing", "kill_manetd", "mesh_loss", "mesh_loss_clear"}, done
    # every link in range really dropped >= 20 % of frames while the fault lasted
    assert done["mesh_loss"]["min_loss_percent_in_range"] >= 20
    alive_before_stop = {p.name: p.alive for p in run._procs()}
    m = run.finish()
    report = run.write_report(m, tmp_path / "report", plots=False)  # kept for a failure's post-mortem
    print(report, json.dumps({k: m[k] for k in ("max_agent_distance_m", "mission_finished",
                                                "loss_ratio", "faults", "crashes", "sim_time_s")}))
    assert finished, "the agent never reached its last waypoint"
    assert all(alive_before_stop.values()), alive_before_stop
    assert not m["crashes"], m["crashes"]
    relay_b, relay_m = relayed
    # both faults hit a robot its daemon said was on the agent's path right then
    assert done["restart_routing"]["node_on_path"] and done["kill_manetd"]["node_on_path"], done
    assert run.routing[relay_b].starts == 2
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
