"""An outsider on the mesh (no key, hears every frame) during the short mission: it
replays recorded beacons from their senders' addresses, forges beacons and telemetry,
and floods the daemons' UDP ports. The mission is what it is without it, the base's
loss count is its own, and every datagram it sent is counted by reason where it
landed. About four minutes of real time."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from manetd.config import DEFAULT_BEACON_PORT
from manetd.telemetry.store import PacketStore
from manetd.testbed.procs import ManagedProcess
from manetd.testbed.run import TELEMETRY_PORT

pytestmark = pytest.mark.netns

BAD_MAC_FAMILY = ("bad_mac", "undersized", "oversized")
"""What a datagram made without the team key is refused as."""
STALE = ("replayed", "too_old", "stale", "too_far_ahead", "unknown_session", "stale_reply", "reply_limited")
"""What a recorded datagram of the team's is refused as."""


def test_an_outsider_replaying_forging_and_flooding_changes_nothing(make_run: Callable[..., Any],
                                                                    tmp_path: Path) -> None:
    run = make_run("testbed_short")
    run.start()
    assert run.mesh is not None and run.poller is not None
    ns, outsider_addr = run.mesh.add_outsider()
    victims = {run.mesh.address(n): n for n in run.ids}
    base_addr = run.mesh.address(run.base)
    counts = tmp_path / "outsider.json"
    outsider = ManagedProcess(
        name="outsider", ns=ns, record=run.mesh.record, log_path=tmp_path / "outsider.log",
        cmd=[sys.executable, "-m", "manetd.testbed.outsider", "--victims", ",".join(victims),
             "--beacon-port", str(DEFAULT_BEACON_PORT), "--telemetry", f"{base_addr}:{TELEMETRY_PORT}",
             "--rate-hz", "20", "--replay-age-s", "2", "--counts", str(counts)])
    outsider.start()
    try:
        finished = run.run_mission()
        ex = outsider.stop()
        assert ex is not None and ex.returncode == 0, (tmp_path / "outsider.log").read_text()[-2000:]
        run.run_until(None, 2.0)  # the daemons read the last datagrams, the status catches up
        status = {n: run.poller.latest(n) for n in run.ids}
    finally:
        outsider.stop()
    m = run.finish()
    sent = json.loads(counts.read_text())["sent"]
    print(json.dumps({"outsider": sent, **{k: m[k] for k in (
        "max_agent_distance_m", "packets_sent", "packets_lost", "loss_ratio", "longest_outage_s")}}))
    # the mission: as the short mission test asks of it without an outsider
    assert finished and not m["crashes"], m["crashes"]
    assert m["max_agent_distance_m"] >= 55.0
    assert m["loss_ratio"] <= 0.05, m["logger"]
    # every daemon refused all it got: what had no key as such, the recordings as stale
    for addr, node in victims.items():
        got, rejected = sent[addr], status[node]["rejected"]
        why = json.dumps({"node": node, "rejected": rejected, "sent": got})
        assert got.get("replay", 0) > 100 and got["forged"] > 100 and got["flood"] > 100, why
        assert sum(rejected.get(r, 0) for r in BAD_MAC_FAMILY) == got["forged"] + got["flood"], why
        assert sum(rejected.get(r, 0) for r in STALE) >= got["replay"], why
        assert not any(k.endswith("send_error") for k in got), got
    # the logger stored nothing of the outsider's but copies of what it had anyway
    tele = sent[base_addr]
    with PacketStore.open_readonly(run.db) as store:
        rejects = store.reject_counts()
        (info,) = store.runs()  # no run of the outsider's making
        rows = list(store.iter_packets(info.run_id))
    assert tele["telemetry_replay"] > 100 and tele["telemetry_forged"] > 200, tele
    assert rejects.get("bad_mac", 0) == tele["telemetry_forged"], rejects
    theirs = {r[2] for r in rows if str(r[10]).startswith(f"{outsider_addr}:")}
    ours = {r[2] for r in rows if not str(r[10]).startswith(f"{outsider_addr}:")}
    assert theirs <= ours, f"the outsider filled losses: {sorted(theirs - ours)[:10]}"
