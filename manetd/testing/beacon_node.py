"""One node's message link, as ``manetd run`` builds it, beaconing and counting what it
hears: for tests on namespaces (who hears whom, at what delivery ratio).

    ip netns exec NS python -m manetd.testing.beacon_node --config node.yaml \\
        --neighbours r1 --beacons 500 --period-s 0.01 --path-to r1

The link is :func:`manetd.daemon.wiring.message_link` of the configuration (a
``manetd run`` file: ``beacons``, ``mesh.interface``, the roster), so beacons go as
``beacons.delivery`` says, with the routing view ``--neighbours`` (the one-hop
neighbours a unicast beacon goes to). Every datagram goes through the daemon's
verifier, which accepts a new session once it answered a challenge; so the node runs
in steps, each started by a line on stdin:

1. opens the link, prints ``ready``;
2. warm-up: beacons (``x_m = -1``) every 0.05 s for ``--warmup-s`` (s), so that its
   neighbours take its session, then prints ``warm``;
3. sends ``--beacons`` beacons, one every ``--period-s`` (s), beacon ``i`` carrying
   ``x_m = i``, then ``--paths`` path messages to ``--path-to`` (directed), listens
   ``--linger-s`` (s) more and prints one JSON line: ``heard`` (sender -> the numbers
   of its beacons of step 3 accepted), ``paths`` (sender -> path messages accepted),
   ``sent`` (beacons of step 3) and ``link`` (the link's status counters).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from collections import defaultdict

from manetd.daemon.config import load_config
from manetd.daemon.wiring import message_link
from manetd.mission.messages import BEACON_SEQ_MODULUS, Beacon, PathMsg
from manetd.mission.role import Role
from manetd.mission.routeview import RouteView
from manetd.net.beacons import load_team_key
from manetd.net.link import UdpLink


def beacon(sender: str, index: int) -> Beacon:
    """Beacon number ``index`` of ``sender`` (in ``x_m``; ``seq`` as the Brain counts)."""
    return Beacon(sender, time.time(), float(index), 0.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False,
                  None, None, None, None, seq=index % BEACON_SEQ_MODULUS)


WARMUP_PERIOD_S = 0.05


class Tally:
    """What the link accepted, by sender."""

    def __init__(self) -> None:
        self.heard: defaultdict[str, list[int]] = defaultdict(list)
        self.paths: defaultdict[str, int] = defaultdict(int)

    async def follow(self, link: UdpLink) -> None:
        assert link.arrived is not None
        while True:
            await link.arrived.wait()
            link.arrived.clear()
            for msg in link.drain():
                if isinstance(msg, Beacon) and msg.x_m >= 0.0:
                    self.heard[msg.sender].append(int(msg.x_m))
                elif isinstance(msg, PathMsg):
                    self.paths[msg.sender] += 1


async def run(args: argparse.Namespace) -> dict[str, object]:
    cfg = load_config(args.config)
    node = cfg.node.id
    link = message_link(cfg, load_team_key(cfg.beacons.key_file))
    routes = RouteView({n: n for n in args.neighbours.split(",") if n})
    await link.open()
    tally = Tally()
    follower = asyncio.create_task(tally.follow(link))
    try:
        loop = asyncio.get_running_loop()
        print("ready", flush=True)
        await loop.run_in_executor(None, sys.stdin.readline)
        end = loop.time() + args.warmup_s
        while loop.time() < end:
            link.send(None, beacon(node, -1), routes)
            await asyncio.sleep(WARMUP_PERIOD_S)
        print("warm", flush=True)
        await loop.run_in_executor(None, sys.stdin.readline)
        start = loop.time()
        for i in range(args.beacons):
            link.send(None, beacon(node, i), routes)
            await asyncio.sleep(max(0.0, start + (i + 1) * args.period_s - loop.time()))
        for k in range(args.paths if args.path_to else 0):
            link.send(args.path_to, PathMsg(node, node, k + 1, time.time(), (node,)), routes)
            await asyncio.sleep(0.02)
        await asyncio.sleep(args.linger_s)
        counters = dict(link.snapshot())
    finally:
        follower.cancel()
        await link.close()
    return {"node": node, "sent": args.beacons, "heard": dict(tally.heard), "paths": dict(tally.paths),
            "link": counters}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m manetd.testing.beacon_node", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", required=True, help="a manetd run configuration")
    p.add_argument("--neighbours", default="", help="the routing view's one-hop neighbours, comma-separated")
    p.add_argument("--warmup-s", type=float, default=1.5, help="s of warm-up beacons")
    p.add_argument("--beacons", type=int, default=100, help="beacons to send after the warm-up")
    p.add_argument("--period-s", type=float, default=0.01, help="s between two beacons")
    p.add_argument("--linger-s", type=float, default=1.0, help="s to listen after the last beacon")
    p.add_argument("--path-to", default="", help="send path messages to this node at the end")
    p.add_argument("--paths", type=int, default=5, help="how many (0.02 s apart)")
    args = p.parse_args(argv)
    print(json.dumps(asyncio.run(run(args))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
