"""The mesh routing daemon of a testbed run, olsrd or babeld (the scenario's
``routing.daemon``): its command line in each namespace, the kernel routes it
writes, and what each node's manetd reads of it (``mesh.routing`` and
``mesh.link_quality`` of the generated configuration).

- olsrd (:mod:`manetd.testbed.olsr`): the shipped ``configs/olsrd.conf`` with the
  interface and the scenario's timers, one file per node in the run's folder; its
  routes are read with the file's ``RtProto`` and ``RtTable``, its link figures from
  jsoninfo on the namespace's loopback.
- babeld (:mod:`manetd.testbed.babel`): protocol 42, table 254, link costs from its
  local interface on a Unix socket in the run's folder.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from manetd.net.routes import RT_TABLE_MAIN
from manetd.sim.olsrconf import OlsrConfError, routes_and_jsoninfo, templated
from manetd.sim.routing_timers import RoutingTimers
from manetd.testbed.babel import BABEL_PROTO, babeld_command, babeld_path, babeld_socket
from manetd.testbed.netns import MESH_IF, Mesh, TestbedError, sh
from manetd.testbed.olsr import INSTALL_HINT, SHIPPED_CONF, olsrd_command, olsrd_path
from manetd.testbed.procs import ManagedProcess

DaemonName = Literal["olsrd", "babeld"]


class RoutingDaemons:
    """One routing daemon per node of ``mesh``; ``work``: where configurations,
    sockets and state files go, ``logs``: babeld's log files.

    ``hello_interval_s`` overrides the scenario's ``timers.hello_interval_s``;
    ``olsrd_conf``: the olsrd configuration to template (default: the scenario's
    ``routing.daemon_config``, else the shipped one). babeld's ``smoothing-half-life``
    is ``timers.smoothing_half_life_s`` (the model's; 0 when unset).
    Raises :class:`TestbedError` saying what is wrong with an olsrd configuration
    that cannot be templated, and (:attr:`binary`, :meth:`command`) naming the binary
    and how to install it when it is missing.
    """

    def __init__(self, daemon: DaemonName, mesh: Mesh, work: Path, logs: Path, timers: RoutingTimers,
                 hello_interval_s: float | None = None, olsrd_conf: Path | None = None) -> None:
        self.name: DaemonName = daemon
        self.mesh = mesh
        self.work = work
        self.logs = logs
        self.timers = timers
        self.hello_interval_s = hello_interval_s
        self.babeld_smoothing_s = timers.smoothing_half_life_s or 0.0
        if daemon == "olsrd":
            conf = olsrd_conf or (Path(timers.daemon_config) if timers.daemon_config else SHIPPED_CONF)
            try:
                text = conf.read_text(encoding="utf-8")
                spec = routes_and_jsoninfo(text)
                self._conf_text = templated(text, MESH_IF, timers, hello_interval_s)
            except (OSError, OlsrConfError) as exc:
                raise TestbedError(f"olsrd configuration {conf}: {exc}") from None
            self.protocol, self.table, self._jsoninfo = spec.protocol, spec.table, spec.jsoninfo
        else:
            self._conf_text = ""
            self.protocol, self.table, self._jsoninfo = BABEL_PROTO, RT_TABLE_MAIN, ""

    @property
    def binary(self) -> str:
        """The daemon's binary; TestbedError naming it and how to install it if missing."""
        return olsrd_path() if self.name == "olsrd" else babeld_path()

    @property
    def install_hint(self) -> str:
        """How to get the binary (for error messages)."""
        return INSTALL_HINT if self.name == "olsrd" else "tools/install-sysdeps installs babeld"

    def command(self, node: str) -> list[str]:
        """The command line of ``node``'s daemon (writes its olsrd configuration)."""
        if self.name == "olsrd":
            conf = self.work / f"olsrd-{node}.conf"
            conf.write_text(self._conf_text, encoding="utf-8")
            return olsrd_command(conf)
        hello = self.hello_interval_s or self.timers.hello_interval_s
        cmd = babeld_command(self.mesh, node, self.work, hello, self.babeld_smoothing_s)
        cmd[cmd.index("-L") + 1] = str(self.logs / f"babeld-{node}.log")  # its log with the others
        return cmd

    def check_running(self, procs: Mapping[str, ManagedProcess]) -> None:
        """TestbedError naming the binary, how to get it and the log of the first of
        ``procs`` (node -> its daemon process) that has exited."""
        for node, p in procs.items():
            ex = p.poll()
            if ex is not None:
                raise TestbedError(f"{self.binary} (node {node}) exited with status {ex.returncode} "
                                   f"({self.install_hint}); its log: {p.log_tail(1500)}")

    def mesh_section(self, node: str) -> dict[str, Any]:
        """``mesh.routing`` and ``mesh.link_quality`` of ``node``'s manetd configuration."""
        routing = {"source": "netlink", "daemon": self.name, "protocol": self.protocol, "table": self.table}
        if self.name == "olsrd":
            return {"routing": routing, "link_quality": {"olsrd_jsoninfo": self._jsoninfo, "signal": False}}
        return {"routing": routing,
                "link_quality": {"babeld_local": str(babeld_socket(self.work, node)), "signal": False}}

    def routes(self, node: str) -> dict[str, str]:
        """Destination address -> gateway of the daemon's unicast routes in ``node``'s
        kernel table (its protocol and table)."""
        out = sh(["ip", "netns", "exec", self.mesh.ns(node), "ip", "-json", "-4", "route", "show",
                  "table", str(self.table), "proto", str(self.protocol)], check=False)
        try:
            entries = json.loads(out or "[]")
        except ValueError:
            return {}
        return {str(r.get("dst", "")).split("/")[0]: str(r.get("gateway", r.get("dst", "")))
                for r in entries if isinstance(r, dict) and r.get("type", "unicast") == "unicast"}
