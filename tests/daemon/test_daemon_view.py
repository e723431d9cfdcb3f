"""The live team view: ``manetd run`` on a robot sends its state to the base, and
``manetd view`` there serves it to a real HTTP client and records it (processes on
fake devices and loopback)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import urllib.request
from typing import Any

import yaml

from manetd.recording.reader import expand, read_recording
from manetd.recording.schemas import TEAM
from manetd.testing.daemon_harness import DaemonRehearsal, free_udp_port


def _free_tcp_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _get(url: str) -> tuple[int, str, bytes]:
    with urllib.request.urlopen(url, timeout=5) as r:
        return r.status, r.headers["Content-Type"], r.read()


def test_the_base_view_serves_the_robots_state_and_records_it() -> None:
    view_port = free_udp_port("127.0.0.10")
    http_port = _free_tcp_port()
    with DaemonRehearsal(watchdog_usec=None, overrides={"view": {"port": view_port}}) as r:
        base_cfg: dict[str, Any] = {
            "node": {"id": "base", "kind": "base"},
            "team": r.config["team"],
            "beacons": {"port": r.port + 1, "key_file": str(r.key_path)},
            "hardware": {"laser": {"backend": "none"}, "base": {"backend": "none"}},
            "status": {"socket": str(r.dir / "base.sock")},
            "recording": {"dir": str(r.dir / "base-rec")},
            "view": {"port": view_port, "http": f"127.0.0.1:{http_port}"},
        }
        path = r.dir / "base.yaml"
        path.write_text(yaml.safe_dump(base_cfg))
        log = (r.dir / "view.log").open("wb")
        view = subprocess.Popen([sys.executable, "-m", "manetd.cli", "view", "--config", str(path)],
                                stdout=log, stderr=subprocess.STDOUT)
        try:
            r.start()
            with r.peers(["base", "agent"]):
                deadline = time.monotonic() + 20.0
                team: dict[str, Any] = {}
                while time.monotonic() < deadline:
                    try:
                        code, ctype, body = _get(f"http://127.0.0.1:{http_port}/team.json")
                        team = json.loads(body)
                        if "r1" in team["nodes"] and team["nodes"]["r1"]["role"] == "off_path":
                            break
                    except OSError:
                        pass
                    time.sleep(0.2)
                assert "r1" in team.get("nodes", {}), (team, (r.dir / "view.log").read_text(), r.log())
                st = r.status()
                time.sleep(1.5)
                code, ctype, body = _get(f"http://127.0.0.1:{http_port}/team.json")
                later = json.loads(body)
            page = _get(f"http://127.0.0.1:{http_port}/")
        finally:
            view.send_signal(signal.SIGTERM)
            assert view.wait(10) == 0
            log.close()
        r1 = team["nodes"]["r1"]
        assert code == 200 and ctype == "application/json"
        assert r1["kind"] == "robot" and r1["hop_to_base"] == "base"
        # its neighbours as its beacons hear them (1.5 s on: both have beaconed by then)
        assert {link["id"] for link in later["nodes"]["r1"]["links"]} == {"agent", "base"}
        # where the daemon says it is (it moves at most 0.2 m/s for the poll's age)
        assert abs(r1["x_m"] - st["pose"]["x_m"]) < 0.5 and abs(r1["y_m"] - st["pose"]["y_m"]) < 0.5
        # about twice a second, and fresh
        gained = later["nodes"]["r1"]["seq"] - r1["seq"]
        assert 1 <= gained <= 6, gained
        assert later["nodes"]["r1"]["age_s"] < 1.5 and later["refused"] == {}
        assert page[0] == 200 and page[1].startswith("text/html") and b"<canvas" in page[2]
        # the base recorded every state it accepted
        recs = [read_recording(p) for p in expand([r.dir / "base-rec"])]
        assert len(recs) == 1 and recs[0].complete and recs[0].meta["node"] == "teamview"
        seqs = [m["seq"] for _, m in recs[0].topic(TEAM) if m["node"] == "r1"]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # none lost on loopback
        assert len(seqs) >= later["accepted"]
