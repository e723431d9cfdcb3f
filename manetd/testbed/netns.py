"""Namespaces, veth links and a shared bridge for the testbed, with a teardown record.

Layout: one namespace per node (``<prefix>-<node>``) with interface ``mesh0``; one hub
namespace (``<prefix>-hub``) holding bridge ``br0`` and the far ends of every node's
veth pair (``v-<node>``). Nothing is created in the caller's namespace, so a run
cannot disturb the host's network. Per-pair link emulation acts on the hub's bridge
(see :mod:`manetd.testbed.linkemu`).
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

MESH_IF = "mesh0"
"""Name of every node's mesh interface."""
BRIDGE = "br0"
SUBNET_PREFIX = "10.77.0."
"""IPv4 /24 of the mesh; node i gets ``10.77.0.(i + 1)``."""
OUTSIDER_ADDRESS = f"{SUBNET_PREFIX}200"
"""Where :meth:`Mesh.add_outsider` puts a namespace that is no team member."""


class TestbedError(RuntimeError):
    """A namespace, link or process operation failed; the message names which."""


def sh(cmd: Sequence[str], *, check: bool = True, timeout_s: float = 20.0) -> str:
    """Run a command, return its stdout; raise :class:`TestbedError` naming it on failure."""
    try:
        res = subprocess.run(list(cmd), capture_output=True, text=True, timeout=timeout_s,
                             check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise TestbedError(f"{' '.join(cmd)}: {exc}") from exc
    if check and res.returncode != 0:
        raise TestbedError(f"{' '.join(cmd)}: exit {res.returncode}: {res.stderr.strip()}")
    return res.stdout


def ns_cmd(ns: str, cmd: Sequence[str]) -> list[str]:
    """``cmd`` run inside namespace ``ns``."""
    return ["ip", "netns", "exec", ns, *cmd]


def existing_namespaces() -> set[str]:
    """Names of the network namespaces that exist now."""
    out = sh(["ip", "-json", "netns", "list"], check=False).strip()
    if not out:
        return set()
    try:
        return {str(e["name"]) for e in json.loads(out)}
    except (ValueError, KeyError, TypeError):
        return set()


@dataclass
class RunRecord:
    """What a run created, written to ``path`` before each creation, read by cleanup."""

    path: Path
    namespaces: list[str] = field(default_factory=list)
    pids: list[int] = field(default_factory=list)

    def save(self) -> None:
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"namespaces": self.namespaces, "pids": self.pids}))
        os.replace(tmp, self.path)

    @classmethod
    def load(cls, path: Path) -> RunRecord:
        data = json.loads(path.read_text())
        return cls(path=path, namespaces=[str(n) for n in data.get("namespaces", [])],
                   pids=[int(p) for p in data.get("pids", [])])


def _kill_pid(pid: int, grace_s: float = 3.0) -> None:
    """SIGTERM then SIGKILL one of our processes (by pid), and reap it if it is our child."""
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline:
        try:
            done, _ = os.waitpid(pid, os.WNOHANG)
            if done:
                return
        except ChildProcessError:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return
        time.sleep(0.05)
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass


def teardown(record: RunRecord) -> list[str]:
    """Stop every recorded process, delete every recorded namespace (which removes its
    links); return what could not be removed. Idempotent."""
    problems: list[str] = []
    for pid in reversed(record.pids):
        _kill_pid(pid)
    record.pids.clear()
    present = existing_namespaces()
    for ns in reversed(record.namespaces):
        if ns in present:
            # Processes left in the namespace (started by us through ip netns exec)
            for pid_s in sh(["ip", "netns", "pids", ns], check=False).split():
                _kill_pid(int(pid_s), grace_s=1.0)
            try:
                sh(["ip", "netns", "del", ns])
            except TestbedError as exc:
                problems.append(str(exc))
    record.namespaces.clear()
    record.save()
    return problems


@dataclass
class Mesh:
    """A bridge-backed mesh of node namespaces; build with :meth:`create`."""

    prefix: str
    nodes: list[str]
    record: RunRecord

    @property
    def hub(self) -> str:
        return f"{self.prefix}-hub"

    def ns(self, node: str) -> str:
        """Namespace name of ``node``."""
        return f"{self.prefix}-{node}"

    def address(self, node: str) -> str:
        """IPv4 address of ``node`` on the mesh."""
        return f"{SUBNET_PREFIX}{self.nodes.index(node) + 1}"

    def port(self, node: str) -> str:
        """Hub-side bridge port name of ``node``'s link."""
        return f"v{self.nodes.index(node)}"

    def exec(self, node: str, cmd: Sequence[str], *, check: bool = True) -> str:
        return sh(ns_cmd(self.ns(node), cmd), check=check)

    @classmethod
    def create(cls, nodes: Sequence[str], state_dir: Path, prefix: str | None = None) -> Mesh:
        """Create the hub, one namespace per node, and link them through the bridge.

        The record is saved before each namespace is made, so a failure midway is
        still torn down by :func:`teardown`.
        """
        prefix = prefix or f"mt{secrets.token_hex(3)}"
        state_dir.mkdir(parents=True, exist_ok=True)
        record = RunRecord(path=state_dir / f"{prefix}.json")
        mesh = cls(prefix=prefix, nodes=list(nodes), record=record)
        try:
            mesh._build()
        except BaseException:
            teardown(record)
            raise
        return mesh

    def _add_ns(self, name: str) -> None:
        self.record.namespaces.append(name)
        self.record.save()
        sh(["ip", "netns", "add", name])
        sh(ns_cmd(name, ["ip", "link", "set", "lo", "up"]))

    def _build(self) -> None:
        self._add_ns(self.hub)
        hub = self.hub
        sh(ns_cmd(hub, ["ip", "link", "add", BRIDGE, "type", "bridge"]))
        sh(ns_cmd(hub, ["ip", "link", "set", BRIDGE, "up"]))
        for node in self.nodes:
            ns = self.ns(node)
            self._add_ns(ns)
            port = self.port(node)
            sh(ns_cmd(hub, ["ip", "link", "add", port, "type", "veth", "peer", "name",
                            MESH_IF, "netns", ns]))
            sh(ns_cmd(hub, ["ip", "link", "set", port, "master", BRIDGE, "up"]))
            for key in ("net.ipv4.ip_forward=1", "net.ipv4.conf.all.send_redirects=0",
                        "net.ipv4.conf.all.accept_redirects=0", "net.ipv4.conf.all.rp_filter=0",
                        f"net.ipv4.conf.{MESH_IF}.send_redirects=0",
                        f"net.ipv4.conf.{MESH_IF}.rp_filter=0",
                        "net.ipv6.conf.all.accept_redirects=0"):
                sh(ns_cmd(ns, ["sysctl", "-q", "-w", key]))
            sh(ns_cmd(ns, ["ip", "addr", "add", f"{self.address(node)}/24", "dev", MESH_IF]))
            sh(ns_cmd(ns, ["ip", "link", "set", MESH_IF, "up"]))

    def add_outsider(self, name: str = "outsider") -> tuple[str, str]:
        """A namespace ``<prefix>-<name>`` on the bridge that is no node of the team, at
        :data:`OUTSIDER_ADDRESS`, hearing every frame as anyone in radio range would: the
        bridge floods all of them (no address learning) and its ``mesh0`` is
        promiscuous; no link emulation applies to it. Torn down with the mesh. Returns
        (namespace, address)."""
        ns, hub = f"{self.prefix}-{name}", self.hub
        self._add_ns(ns)
        sh(ns_cmd(hub, ["ip", "link", "add", "vx", "type", "veth", "peer", "name", MESH_IF, "netns", ns]))
        sh(ns_cmd(hub, ["ip", "link", "set", "vx", "master", BRIDGE, "up"]))
        sh(ns_cmd(hub, ["ip", "link", "set", BRIDGE, "type", "bridge", "ageing_time", "0"]))
        sh(ns_cmd(ns, ["ip", "addr", "add", f"{OUTSIDER_ADDRESS}/24", "dev", MESH_IF]))
        sh(ns_cmd(ns, ["ip", "link", "set", MESH_IF, "promisc", "on", "up"]))
        return ns, OUTSIDER_ADDRESS

    def add_pid(self, pid: int) -> None:
        """Record a process we started, so teardown stops it."""
        self.record.pids.append(pid)
        self.record.save()

    def close(self) -> list[str]:
        """Tear down everything of this mesh. Idempotent."""
        return teardown(self.record)


def cleanup_leftovers(state_dir: Path) -> list[str]:
    """Tear down every run recorded in ``state_dir`` (after an interrupted run)."""
    done: list[str] = []
    if not state_dir.is_dir():
        return done
    for path in sorted(state_dir.glob("*.json")):
        try:
            rec = RunRecord.load(path)
        except (OSError, ValueError):
            continue
        done.extend(rec.namespaces)
        teardown(rec)
        path.unlink(missing_ok=True)
    return done
