"""``manetd view --config BASE.yaml``: the live team view at the base.

Listens for team-state datagrams (:mod:`manetd.view.wire`) on the base's roster
address at ``view.port``, keeps each node's latest (:class:`TeamTable`), records
every accepted one (MCAP channel ``/team``, ``manetd.TeamState``, files
``teamview-*.mcap`` in ``recording.dir``, bounded as the daemon's recording), and
serves on ``view.http``:

- ``GET /``: a page that draws the team twice a second: every node at its pose
  with its name and role, links coloured by their beacon-measured quality (green
  good, orange fair, red poor, grey unmeasured) and the agent's path (the on-path
  robots' links to their predecessors) thick;
- ``GET /team.json``: the table (per node its latest state and age in s).

HTTP is plain HTTP/1.0, one request per connection, a request head of at most
8 KiB read within 2 s, at most 16 connections at once (more are closed at once,
counted). Refused datagrams are counted by reason and shown in ``/team.json``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import json
import logging
import secrets
import signal
import sys
import time
from collections import Counter
from typing import Any

from manetd.daemon.config import DaemonConfig, load_config
from manetd.daemon.recorder import encode, file_metadata
from manetd.net.routes import roster_by_address
from manetd.recording.files import RecordingFiles
from manetd.recording.schemas import TEAM, VIEW_CHANNELS
from manetd.view.page import PAGE
from manetd.view.table import TeamTable
from manetd.view.wire import TeamStateCodec, ViewWireError
from manetd.yamlconf import ConfigError

log = logging.getLogger("manetd.view")

MAX_HEAD = 8192
HEAD_TIMEOUT_S = 2.0
MAX_CONNECTIONS = 16
RECORDING_NODE = "teamview"


class TeamView:
    """The view server of the base ``cfg`` (see the module docstring)."""

    def __init__(self, cfg: DaemonConfig, team_key: bytes) -> None:
        self.cfg = cfg
        self.codec = TeamStateCodec(team_key)
        canonical = roster_by_address(cfg.team.roster)
        self.table = TeamTable({node: addr for addr, node in canonical.items()})
        self.refused: Counter[str] = Counter()
        self.http_refused: Counter[str] = Counter()
        self.served = 0
        self._connections = 0
        self._transport: asyncio.DatagramTransport | None = None
        self._server: asyncio.Server | None = None
        self.files: RecordingFiles | None = None
        if cfg.recording.enabled:
            self.files = RecordingFiles(cfg.recording, RECORDING_NODE,
                                        {**file_metadata(cfg), "node": RECORDING_NODE, "kind": "view"},
                                        secrets.token_hex(4), channels=VIEW_CHANNELS)
        self._next_flush = 0.0

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        addr = self.cfg.beacons.bind_address or self.cfg.own_address
        self._transport, _ = await loop.create_datagram_endpoint(
            lambda: _Datagrams(self), local_addr=(addr, self.cfg.view.port))
        host, _, port = self.cfg.view.http.rpartition(":")
        self._server = await asyncio.start_server(self._client, host.strip("[]"), int(port),
                                                  limit=MAX_HEAD)
        if self.files is not None:
            self.files.open()
        log.info("team view: datagrams on %s:%d, page on http://%s/", addr, self.cfg.view.port,
                 self.cfg.view.http)

    async def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._server.wait_closed(), 2.0)
        if self.files is not None:
            self.files.close()

    # -- datagrams -----------------------------------------------------------------

    def datagram(self, data: bytes, src: str) -> None:
        try:
            state = self.codec.decode(data)
        except ViewWireError as exc:
            self.refused[exc.reason] += 1
            return
        now = time.monotonic()
        if self.table.offer(state, src, now) and self.files is not None:
            self.files.write(TEAM, time.time_ns(), encode(state.as_dict()))
        if self.files is not None and now >= self._next_flush:
            self._next_flush = now + self.cfg.recording.flush_interval_s
            self.files.flush()

    def snapshot(self) -> dict[str, Any]:
        view = self.table.view(time.monotonic())
        view["refused"] = {**dict(self.refused), **view["refused"]}
        view["http"] = {"served": self.served, "refused": dict(self.http_refused)}
        if self.files is not None:
            view["recording"] = self.files.snapshot()
        return view

    # -- http ----------------------------------------------------------------------

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self._connections >= MAX_CONNECTIONS:
            self.http_refused["too_many"] += 1
            writer.close()
            return
        self._connections += 1
        try:
            try:
                head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), HEAD_TIMEOUT_S)
            except (TimeoutError, asyncio.IncompleteReadError, asyncio.LimitOverrunError, ConnectionError):
                self.http_refused["bad_request"] += 1
                return
            line = head.split(b"\r\n", 1)[0].decode("latin-1").split()
            if len(line) != 3 or line[0] != "GET":
                await self._send(writer, 405, "text/plain", b"only GET\n")
                return
            path = line[1].split("?", 1)[0]
            if path == "/":
                await self._send(writer, 200, "text/html; charset=utf-8", PAGE.encode())
            elif path == "/team.json":
                await self._send(writer, 200, "application/json",
                                 json.dumps(self.snapshot(), allow_nan=False, default=str).encode())
            else:
                await self._send(writer, 404, "text/plain", b"not found\n")
        finally:
            self._connections -= 1
            with contextlib.suppress(Exception):
                writer.close()

    async def _send(self, writer: asyncio.StreamWriter, code: int, ctype: str, body: bytes) -> None:
        reason = {200: "OK", 404: "Not Found", 405: "Method Not Allowed"}[code]
        writer.write(f"HTTP/1.0 {code} {reason}\r\nContent-Type: {ctype}\r\n"
                     f"Content-Length: {len(body)}\r\nCache-Control: no-store\r\n"
                     f"Connection: close\r\n\r\n".encode() + body)
        try:
            await asyncio.wait_for(writer.drain(), HEAD_TIMEOUT_S)
            self.served += 1
        except (TimeoutError, ConnectionError):
            self.http_refused["slow_client"] += 1


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, view: TeamView) -> None:
        self.view = view

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        try:
            src = str(ipaddress.ip_address(str(addr[0]).split("%", 1)[0]))
        except ValueError:
            self.view.refused["bad_source"] += 1
            return
        self.view.datagram(data, src)


# ----------------------------------------------------------------------------- cli


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", "-c", required=True, metavar="FILE",
                        help="the base's configuration (view: and team: sections)")


async def _serve(view: TeamView) -> int:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    try:
        await view.start()
    except OSError as exc:
        print(f"manetd view: cannot listen ({view.cfg.own_address}:{view.cfg.view.port}, "
              f"http {view.cfg.view.http}): {exc.strerror or exc}", file=sys.stderr)
        await view.close()
        return 1
    try:
        while not stop.is_set():
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(stop.wait(), 0.5)
            if view.files is not None:
                view.files.flush()
    finally:
        await view.close()
    return 0


def run(args: argparse.Namespace) -> int:
    from manetd.net.beacons import TeamKeyError, load_team_key

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        cfg = load_config(args.config)
        key = load_team_key(cfg.beacons.key_file)
    except (ConfigError, TeamKeyError) as exc:
        print(f"manetd view: {exc}", file=sys.stderr)
        return 2
    return asyncio.run(_serve(TeamView(cfg, key)))
