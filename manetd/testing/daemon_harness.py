"""A daemon rehearsal: ``manetd run`` as a child process with fake devices and peers.

For the daemon's tests, its benchmark and bring-up rehearsals on a PC:

- :class:`FakePeers`: team members on loopback (``127.0.0.k``) sending signed
  beacons at a fixed rate to the daemon, proving themselves live when it challenges
  them (and challenging it), and counting the messages it sends them;
- :class:`DaemonRehearsal`: a fake Khepera III and a fake URG on real
  pseudo-terminals (``manetd.hw.fake_khepera``, ``manetd.hw.fake_urg``), a team key
  file, a configuration naming the pty paths, a static routing view and a pose
  state file of its own, and the daemon started as ``python -m manetd.cli run
  --config FILE`` with a ``NOTIFY_SOCKET`` of its own (again after :meth:`kill`,
  as systemd restarts it). The fake robot starts at the configuration's
  ``initial_pose``, so its pose is the truth the daemon's is measured against.
  Everything it made is removed by :meth:`close` (the child is stopped by its
  pid), also after a failure.

Addresses: the daemon is ``127.0.0.2``; the base ``127.0.0.10``, the agent
``127.0.0.11``, further peers ``127.0.0.12`` on. All on one UDP port.
"""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from manetd.daemon.status_query import query_status
from manetd.fixedrate import FixedRate
from manetd.geometry import Pose
from manetd.keys import KEY_BYTES
from manetd.mission.messages import Beacon
from manetd.mission.role import Role
from manetd.net.beacons import BeaconCodec
from manetd.net.beacons_verify import BeaconVerifier

DAEMON_ADDRESS = "127.0.0.2"


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port free on ``host`` now (the caller binds it soon after)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class FakePeers:
    """Peers ``{node: (address, (x_m, y_m))}`` beaconing at ``rate_hz`` to ``target``,
    the daemon ``daemon`` (a roster id).

    One thread sends every peer's beacon each period (deadline-scheduled) and reads
    whatever the daemon sent to the peers, each through the peer's own verifier: the
    challenges are answered (and the daemon is challenged in turn) as a daemon would,
    the messages accepted are counted in :attr:`received`, every datagram in
    :attr:`received_bytes`.
    """

    def __init__(self, key: bytes, peers: Mapping[str, tuple[str, tuple[float, float]]],
                 target: tuple[str, int], rate_hz: float = 10.0,
                 roles: Mapping[str, Role] | None = None, daemon: str = "r1") -> None:
        self.target = target
        self.period_s = 1.0 / rate_hz
        self.sent = 0
        self.received = 0
        self.received_bytes = 0
        self._peers: list[tuple[str, socket.socket, BeaconCodec, tuple[float, float], Role]] = []
        self._verifiers: dict[socket.socket, tuple[BeaconCodec, BeaconVerifier]] = {}
        roles = roles or {}
        team = [*peers, daemon]
        # before the sockets: close() reads them after a failed bind
        self._stop = threading.Event()
        self._got = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="fake-peers", daemon=True)
        try:
            for node, (addr, pos) in peers.items():
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                codec = BeaconCodec(key, node)
                self._peers.append((node, s, codec, pos, roles.get(node, Role.OFF_PATH)))
                self._verifiers[s] = (codec, BeaconVerifier(key, team, self_id=node, rate_hz=1e6, burst=1e6))
                s.bind((addr, target[1]))
                s.setblocking(False)
        except OSError:
            self.close()
            raise

    def start(self) -> FakePeers:
        self._thread.start()
        return self

    def _run(self) -> None:
        socks = [p[1] for p in self._peers]
        rate = FixedRate(self.period_s, time.monotonic())
        while not self._stop.is_set():
            now = time.monotonic()
            for node, s, codec, (x, y), role in self._peers:
                msg = Beacon(node, now, x, y, 0.0, 0.0, 0.0, role, False, None, None, None, None)
                with contextlib.suppress(OSError):
                    s.sendto(codec.encode(msg), self.target)
                    self.sent += 1
            deadline = rate.next_after()
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                ready, _, _ = select.select(socks, [], [], left)
                for s in ready:
                    with contextlib.suppress(OSError):
                        while True:
                            self._take(s, *s.recvfrom(65536))
                if self._stop.is_set():
                    return

    def _take(self, s: socket.socket, data: bytes, addr: tuple[str, int]) -> None:
        codec, verifier = self._verifiers[s]
        msg = verifier.decode(data, addr, time.monotonic())
        for _, ctl in verifier.take_outbox():
            s.sendto(codec.encode(ctl), self.target)
        with self._got:
            self.received += msg is not None
            self.received_bytes += len(data)
            self._got.notify_all()

    def wait_received(self, count: int, timeout_s: float = 10.0) -> bool:
        """Block until the peers received ``count`` datagrams (False after ``timeout_s``)."""
        with self._got:
            return self._got.wait_for(lambda: self.received >= count, timeout_s)

    def __enter__(self) -> FakePeers:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)
        for _, s, _, _, _ in self._peers:
            s.close()


class NotifyListener:
    """A Unix datagram socket standing in for systemd's ``NOTIFY_SOCKET``; a thread
    stamps each datagram with ``time.monotonic()`` on arrival."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.05)
        self.messages: list[tuple[float, dict[str, str]]] = []
        self._cond = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._recv, name="notify-listener", daemon=True)
        self._thread.start()

    def _recv(self) -> None:
        while not self._stop:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            t = time.monotonic()
            fields = dict(line.split("=", 1) for line in data.decode(errors="replace").splitlines()
                          if "=" in line)
            with self._cond:
                self.messages.append((t, fields))
                self._cond.notify_all()

    def times(self, key: str) -> list[float]:
        with self._cond:
            return [t for t, f in self.messages if key in f]

    def wait_until(self, pred: Callable[[dict[str, str]], bool], after_s: float = 0.0,
                   timeout_s: float = 20.0) -> tuple[float, dict[str, str]]:
        """The first datagram received after ``after_s`` (``time.monotonic()``) whose
        fields satisfy ``pred``, with its arrival time; AssertionError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for t, f in self.messages:
                    if t > after_s and pred(f):
                        return t, f
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no matching datagram within {timeout_s} s: {self.messages[-5:]}")
                self._cond.wait(left)

    def wait_for(self, key: str, timeout_s: float = 20.0, count: int = 1) -> dict[str, str]:
        """The ``count``-th datagram carrying ``key``; AssertionError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                hits = [f for _, f in self.messages if key in f]
                if len(hits) >= count:
                    return hits[count - 1]
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no {key}= datagram within {timeout_s} s: {self.messages}")
                self._cond.wait(left)

    def environ(self, watchdog_usec: int | None = None) -> dict[str, str]:
        """Environment that points a daemon at this socket (and arms its watchdog)."""
        env = {"NOTIFY_SOCKET": str(self.path)}
        if watchdog_usec is not None:
            env["WATCHDOG_USEC"] = str(watchdog_usec)
            env["WATCHDOG_PID"] = str(os.getpid())
        return env

    def close(self) -> None:
        self._stop = True
        self._thread.join(2.0)
        self.sock.close()


class DaemonRehearsal:
    """``manetd run`` in a child process on fake devices; see the module docstring.

    ``overrides``: configuration sections merged over the defaults (one level deep);
    ``watchdog_usec``: passed as ``WATCHDOG_USEC``; ``cpu``: pin the child to it;
    ``nice``: the child's nice value, as the unit's ``Nice=`` sets it (lowering it
    needs root: ignored otherwise); ``rt_priority``: run the child's main thread
    SCHED_FIFO at that priority with reset-on-fork, as the unit's
    ``CPUSchedulingPolicy=fifo`` (root only, ignored otherwise); ``netns``: run the
    child in that network namespace (``ip netns exec``, which keeps the pid).
    """

    def __init__(self, *, overrides: Mapping[str, Any] | None = None, watchdog_usec: int | None = 1_000_000,
                 cpu: int | None = None, with_laser: bool = True, nice: int | None = None,
                 rt_priority: int | None = None, netns: str | None = None) -> None:
        from manetd.hw.fake_khepera import FakeKhepera
        from manetd.hw.fake_urg import FakeUrg

        self.dir = Path(tempfile.mkdtemp(prefix="mnd-run-"))
        self.proc: subprocess.Popen[bytes] | None = None
        self.khepera: FakeKhepera | None = None
        self.urg: FakeUrg | None = None
        self.notify: NotifyListener | None = None
        self.log_path = self.dir / "daemon.log"
        try:
            self.key = os.urandom(KEY_BYTES)
            self.key_path = self.dir / "team.key"
            self.key_path.write_bytes(self.key)
            self.key_path.chmod(0o600)
            self.status_path = self.dir / "status.sock"
            self.state_path = self.dir / "pose-state.json"
            self.recording_dir = self.dir / "recordings"
            self.port = free_udp_port(DAEMON_ADDRESS)
            self.config = self._config(overrides or {}, with_laser)
            ip = self.config["initial_pose"]
            self.khepera = FakeKhepera(link_dir=str(self.dir),
                                       pose=Pose(ip["x_m"], ip["y_m"], ip["theta_rad"]))
            self.config["hardware"]["base"].setdefault("url", self.khepera.port)
            if with_laser:
                self.urg = FakeUrg(link_dir=str(self.dir))
                self.config["hardware"]["laser"].setdefault("url", self.urg.port)
            self.config_path = self.dir / "robot.yaml"
            self.config_path.write_text(yaml.safe_dump(self.config, sort_keys=False))
            self.notify = NotifyListener(self.dir / "notify.sock")
            self._watchdog_usec = watchdog_usec
            self._cpu = cpu
            self._nice = nice
            self._rt = rt_priority
            self._netns = netns
        except BaseException:
            self.close()
            raise

    def _config(self, overrides: Mapping[str, Any], with_laser: bool) -> dict[str, Any]:
        roster = {"base": "127.0.0.10", "agent": "127.0.0.11", "r1": DAEMON_ADDRESS}
        roster.update({f"p{i}": f"127.0.0.{12 + i}" for i in range(8)})
        laser: dict[str, Any] = {"backend": "urg", "rate_hz": 10.0} if with_laser else {
            "backend": "none"}
        cfg: dict[str, Any] = {
            "node": {"id": "r1", "kind": "robot"},
            "team": {"base": "base", "agent": "agent", "roster": roster},
            "mesh": {"interface": "lo",  # the beacon socket binds to it (loopback rehearsal)
                     "routing": {"source": "static",
                                 "static_routes": {"base": "base", "agent": "agent"}}},
            "beacons": {"port": self.port, "key_file": str(self.key_path)},
            "control": {"rate_hz": 20.0},
            "hardware": {"laser": laser, "base": {"backend": "khepera3",
                                                  "state_file": str(self.state_path)}},
            "status": {"socket": str(self.status_path)},
            "recording": {"dir": str(self.recording_dir)},
            "initial_pose": {"x_m": 2.0, "y_m": 0.5, "theta_rad": 0.0},
        }
        for k, v in overrides.items():
            if isinstance(v, Mapping) and isinstance(cfg.get(k), dict):
                cfg[k] = {**cfg[k], **v}
            else:
                cfg[k] = v
        return cfg

    def start(self, timeout_s: float = 20.0) -> dict[str, str]:
        """Start the child and wait for its ``READY=1``; returns that datagram's fields."""
        assert self.notify is not None
        started_s = time.monotonic()
        env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC",
                                                                 "WATCHDOG_PID")}
        env["NOTIFY_SOCKET"] = str(self.notify.path)
        if self._watchdog_usec is not None:
            env["WATCHDOG_USEC"] = str(self._watchdog_usec)
        cmd = [sys.executable, "-m", "manetd.cli", "run", "--config", str(self.config_path)]
        if self._netns is not None:
            cmd = ["ip", "netns", "exec", self._netns, *cmd]
        cpu, nice, rt = self._cpu, self._nice, self._rt

        def prepare() -> None:
            if cpu is not None:
                os.sched_setaffinity(0, {cpu})
            if nice is not None:
                with contextlib.suppress(OSError):
                    os.setpriority(os.PRIO_PROCESS, 0, nice)
            if rt is not None:
                with contextlib.suppress(OSError):
                    os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(rt))

        with open(self.log_path, "ab") as log:
            self.proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                         cwd=str(self.dir), preexec_fn=prepare)
        try:
            return self.notify.wait_until(lambda f: "READY" in f, started_s, timeout_s)[1]
        except AssertionError:
            raise AssertionError(f"daemon not ready; exit {self.proc.poll()}; log:\n{self.log()}") from None

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def status(self) -> dict[str, Any]:
        return query_status(self.status_path)

    def kill(self) -> int:
        """SIGKILL the child (by pid), as a crash would end it; its exit status."""
        assert self.proc is not None
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        return self.proc.wait(10.0)

    def terminate(self, timeout_s: float = 10.0) -> int:
        """SIGTERM the child (by pid) and wait for its exit status."""
        assert self.proc is not None
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
        return self.proc.wait(timeout_s)

    def peers(self, names: Sequence[str], rate_hz: float = 10.0) -> FakePeers:
        """Fake peers ``names`` (roster ids) beaconing to the daemon; base at (0, 0),
        agent at (10, 0), others spread on y = 1 m."""
        addrs = self.config["team"]["roster"]
        where = {"base": (0.0, 0.0), "agent": (10.0, 0.0)}
        peers = {n: (addrs[n], where.get(n, (float(i), 1.0))) for i, n in enumerate(names)}
        roles = {"base": Role.BASE, "agent": Role.AGENT}
        return FakePeers(self.key, peers, (DAEMON_ADDRESS, self.port), rate_hz, roles,
                         daemon=self.config["node"]["id"])

    def close(self) -> None:
        """Stop the child (SIGTERM, then SIGKILL, by pid) and remove everything made."""
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5.0)
        for dev in (self.urg, self.khepera, self.notify):
            if dev is not None:
                dev.close()
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self) -> DaemonRehearsal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
