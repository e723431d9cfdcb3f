"""The daemon at steady state on fake devices: RSS, CPU, control period error.

``manetd run`` as a child process pinned to CPU 0 with a fake Khepera III and a
fake URG (real ptys, 10 Hz scans), 20 Hz control, 10 Hz beacons to and from 5
one-hop neighbours (fake peers over loopback UDP), localization by the line-feature
EKF (``localization.mode: ekf`` on a map of the fake URG's square room round the
initial pose: every scan extracted, matched and fused) and recording on (the
harness's default), while a busy loop keeps the
other core (CPU 1; the fakes and peers run there too) fully loaded; the daemon
runs with the environment the unit sets (``Environment=`` of
``systemd/manetd@.service``) and keeps its pose state file on a tmpfs as the unit
does (/run/manetd), when the machine has one. Measured over
``BENCH_DAEMON_S`` seconds (default 60) after a short warm-up: resident memory
(peak and final), CPU time of the daemon per wall second, and the lateness of
control ticks after their deadlines (p50/p99/max), overruns.

A second table splits the resident memory by what the daemon imports: one child
process imports the daemon's modules step by step, in the daemon's order (the
unit's environment, ``manetd.daemon.keepout`` first as ``manetd run``), reading its
RSS (``/proc/self/smaps_rollup``) after each step; what the running daemon holds
beyond them is its data.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from tables import Table

from manetd.testing.daemon_harness import DaemonRehearsal

ROOM_HALF_M = 2.0
"""Half-width (m) of the fake URG's room (:func:`manetd.hw.fake_urg.room_scene`)."""

NEIGHBOURS = ["base", "agent", "p0", "p1", "p2"]

UNIT = Path(__file__).resolve().parents[2] / "systemd" / "manetd@.service"

IMPORT_STEPS: list[tuple[str, list[str]]] = [
    ("the command line (manetd.cli, argparse)", ["manetd.cli"]),
    ("asyncio", ["asyncio"]),
    ("numpy", ["numpy"]),
    ("the configuration (PyYAML; control, loc, mission parameters)", ["manetd.daemon.run_cli"]),
    ("the daemon (the Brain, drivers with pyserial, beacons with msgpack)",
     ["manetd.daemon.core", "manetd.daemon.sdnotify", "manetd.daemon.wiring", "manetd.net.beacons",
      "manetd.net.beacons_verify", "manetd.net.link", "manetd.net.routes", "manetd.hw.obstacle_memory",
      "manetd.worldmap"]),
    ("recording, team view (mcap, zstandard, lz4)", ["manetd.daemon.recorder", "manetd.daemon.view_sender"]),
    ("pyroute2 (route socket, nl80211)", ["manetd.net.netlink", "manetd.net.rtnl_socket", "pyroute2:iwutil"]),
]
"""What ``manetd run`` imports, in its order: (step, modules; ``pyroute2:NAME`` through
:func:`manetd.net.pyroute2_parts.pyroute2_module`, as the daemon does)."""

_IMPORT_RSS = r"""
import importlib, json, sys
def rss_mb():
    with open("/proc/self/smaps_rollup") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("Rss:")) / 1024
out = [["the interpreter and site", rss_mb()]]
from manetd.daemon.keepout import keep_out
keep_out()
from manetd.net.pyroute2_parts import pyroute2_module
for step, modules in json.loads(sys.argv[1]):
    for m in modules:
        pyroute2_module(m[9:]) if m.startswith("pyroute2:") else importlib.import_module(m)
    out.append([step, rss_mb()])
print(json.dumps(out))
"""


def unit_environment() -> dict[str, str]:
    """The ``Environment=`` settings of the daemon's unit (``systemd/manetd@.service``)."""
    env: dict[str, str] = {}
    for line in UNIT.read_text().splitlines():
        if line.startswith("Environment="):
            env.update(kv.split("=", 1) for kv in shlex.split(line.partition("=")[2]))
    return env


def rss_by_import(env: dict[str, str]) -> list[tuple[str, float]]:
    """(step, RSS in MB after it) of a child importing :data:`IMPORT_STEPS` in order."""
    res = subprocess.run([sys.executable, "-c", _IMPORT_RSS, json.dumps(IMPORT_STEPS)],
                         capture_output=True, text=True, timeout=120, env={**os.environ, **env})
    if res.returncode != 0:
        raise RuntimeError(f"the import steps failed: {res.stderr.strip()[-500:]}")
    return [(step, float(mb)) for step, mb in json.loads(res.stdout)]


def _proc_cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks  # utime + stime


def _proc_mem_mb(pid: int) -> tuple[float, float]:
    vals = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key, _, rest = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                vals[key] = int(rest.split()[0]) / 1024.0
    return vals["VmRSS"], vals["VmHWM"]


def _tmpfs() -> str | None:
    """A tmpfs mount to keep the pose state file in, as the unit does (its
    RuntimeDirectory, /run/manetd, is a tmpfs on a robot), or None."""
    with open("/proc/mounts") as f:
        mounts = {fields[1]: fields[2] for fields in (line.split() for line in f) if len(fields) > 2}
    for path in ("/run", "/dev/shm"):
        if mounts.get(path) == "tmpfs" and os.access(path, os.W_OK):
            return path
    return None


def _state_file_on_tmpfs(r: DaemonRehearsal, stack: contextlib.ExitStack) -> str:
    """Keep ``r``'s pose state file (written up to 20 times a second) on a tmpfs;
    returns where it is (on ext4 each write took 181 us of CPU, on tmpfs 57 us)."""
    where = _tmpfs()
    if where is None:
        return "state file on the harness's disk"
    folder = stack.enter_context(tempfile.TemporaryDirectory(prefix="mnd-bench-", dir=where))
    r.config["hardware"]["base"]["state_file"] = str(Path(folder) / "pose-state.json")
    r.config_path.write_text(yaml.safe_dump(r.config, sort_keys=False))
    return f"state file on tmpfs ({where})"


def _room_ekf(r: DaemonRehearsal) -> None:
    """Localize ``r``'s daemon with the EKF on a map of the fake URG's room, the
    walls ``ROOM_HALF_M`` from the initial pose (the room has no post on the map)."""
    ip = r.config["initial_pose"]
    x, y, h = ip["x_m"], ip["y_m"], ROOM_HALF_M
    corners = [(x - h, y - h), (x + h, y - h), (x + h, y + h), (x - h, y + h)]
    walls = [[*corners[i], *corners[(i + 1) % 4]] for i in range(4)]
    map_path = r.dir / "room.yaml"
    map_path.write_text(yaml.safe_dump({"name": "room", "walls": walls}))
    r.config["localization"] = {"mode": "ekf", "map": str(map_path)}
    r.config_path.write_text(yaml.safe_dump(r.config, sort_keys=False))


def run() -> list[Table]:
    duration_s = float(os.environ.get("BENCH_DAEMON_S", "60"))
    cpus = sorted(os.sched_getaffinity(0))
    daemon_cpu, other_cpu = (cpus[0], cpus[1]) if len(cpus) > 1 else (cpus[0], cpus[0])
    saved = os.sched_getaffinity(0)
    unit_env = unit_environment()
    t = Table(f"daemon at steady state ({duration_s:g} s, 20 Hz control, 10 Hz laser, "
              f"10 Hz beacons, {len(NEIGHBOURS)} neighbours, CPU {other_cpu} busy; "
              f"{' '.join(f'{k}={v}' for k, v in unit_env.items())})")
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"],
                            preexec_fn=lambda: os.sched_setaffinity(0, {other_cpu}))
    try:
        os.sched_setaffinity(0, {other_cpu})  # fakes and peers (threads made from here on)
        overrides = {
            "mesh": {"interface": "lo",
                     "routing": {"source": "static", "static_routes": {n: n for n in NEIGHBOURS}}},
            "control": {"rate_hz": 20.0, "stats_window": int(duration_s * 20)},
            "brain": {"beacon_period_s": 0.1},
        }
        # scheduling as systemd/manetd@.service sets it (Nice=-10, SCHED_FIFO 10 on the
        # loop's thread, reset on fork); both need root, else the table says so
        with contextlib.ExitStack() as stack, DaemonRehearsal(
                overrides=overrides, watchdog_usec=2_000_000, cpu=daemon_cpu, nice=-10,
                rt_priority=10) as r:
            _room_ekf(r)
            state_file = _state_file_on_tmpfs(r, stack)
            saved_env = dict(os.environ)
            os.environ.update(unit_env)  # the child takes the environment at start
            try:
                r.start()
            finally:
                os.environ.clear()
                os.environ.update(saved_env)
            assert r.proc is not None
            pid = r.proc.pid
            with r.peers(NEIGHBOURS, rate_hz=10.0) as peers:
                time.sleep(3.0)  # warm-up: laser streaming, neighbours known
                st0 = r.status()
                cpu0, w0 = _proc_cpu_s(pid), time.monotonic()
                time.sleep(duration_s)
                cpu1, w1 = _proc_cpu_s(pid), time.monotonic()
                st1 = r.status()
                rss, hwm = _proc_mem_mb(pid)
                nice = os.getpriority(os.PRIO_PROCESS, pid)
                policy = os.sched_getscheduler(pid) & ~os.SCHED_RESET_ON_FORK
                sched = {os.SCHED_FIFO: "fifo", os.SCHED_OTHER: "other"}.get(policy, str(policy))
                received = peers.received
            rc = r.terminate()
    finally:
        busy.kill()
        busy.wait()
        os.sched_setaffinity(0, saved)
    cpu_pct = 100.0 * (cpu1 - cpu0) / (w1 - w0)
    loop = st1["loop"]
    ticks = loop["ticks"] - st0["loop"]["ticks"]
    link = st1["parts"]["link"]
    t.add("RSS peak (VmHWM)", hwm, "MB", "<= 45 MB", hwm <= 45.0, ".1f")
    t.add("RSS at the end", rss, "MB", "", None, ".1f")
    t.add("CPU", cpu_pct, "% of a core", "<= 5 %", cpu_pct <= 5.0, ".2f")
    t.add("control rate", ticks / (w1 - w0), "Hz", "20 Hz", None, ".2f")
    t.add("period error p50", loop["period_error_p50_s"] * 1e3, "ms", "", None, ".3f")
    t.add("period error p99", loop["period_error_p99_s"] * 1e3, "ms", "<= 2 ms",
          loop["period_error_p99_s"] <= 2e-3, ".3f")
    t.add("period error max", loop["period_error_max_s"] * 1e3, "ms", "", None, ".3f")
    t.add("loop thread scheduling (unit: fifo, Nice=-10)", f"{sched}, nice {nice}")
    t.add("pose state file (unit: /run/manetd, a tmpfs)", state_file)
    t.add("overruns / skipped", f"{loop['overruns']} / {loop['skipped']}")
    t.add("beacons accepted by the daemon", link["accepted"], "", "", None, "d")
    t.add("datagrams the daemon sent to peers", received, "", "", None, "d")
    # each peer's first beacon comes in a session not yet proven live: refused, then challenged
    other = {k: v for k, v in st1["rejected"].items() if k != "unknown_session"}
    unproven = st1["rejected"].get("unknown_session", 0)
    t.add("first beacons refused (a session to prove)", unproven, "", f"<= {len(NEIGHBOURS)}",
          unproven <= len(NEIGHBOURS), "d")
    t.add("other rejected datagrams", sum(other.values()), "", "0", not other, "d")
    ekf0, ekf1 = st0["parts"]["localizer"], st1["parts"]["localizer"]
    t.add("EKF scans taken / refused", f"{ekf1['updates'] - ekf0['updates']} / "
          f"{ekf1['refused_scans'] - ekf0['refused_scans']}", "", f"~{10 * duration_s:g} / 0",
          ekf1["refused_scans"] == ekf0["refused_scans"])
    t.add("laser / healthy / exit status", f"{st1['laser']} / {st1['healthy']} / {rc}", "",
          "fresh / True / 0", st1["laser"] == "fresh" and st1["healthy"] and rc == 0)
    return [t, _import_table(rss_by_import(unit_env), rss)]


def _import_table(steps: list[tuple[str, float]], running_mb: float) -> Table:
    t = Table("daemon RSS by import (one process importing the daemon's modules in its order)")
    previous = 0.0
    for step, mb in steps:
        t.add(f"+ {step}" if previous else step, mb - previous, "MB", "", None, ".1f")
        previous = mb
    t.add("all imports", previous, "MB", "", None, ".1f")
    t.add("the running daemon beyond them (data, threads, buffers)", running_mb - previous, "MB", "",
          None, ".1f")
    return t
