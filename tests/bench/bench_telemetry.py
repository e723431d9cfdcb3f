"""Telemetry benchmark, over loopback.

Two loggers and three senders (signing with one telemetry key) run at the same time
for ``MANET_BENCH_TELEMETRY_S`` seconds (default 60): logger A receives 1000 packets/s
(all must be recorded; its CPU is read from ``/proc/<pid>/stat`` over the sending
window, target <= 20 % of one core); logger B receives a 10 Hz and a 100 Hz sender,
whose rates are measured from B's receive times (target: within 1 % of nominal over
the whole run).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tables import Table

from manetd.keys import write_key
from manetd.telemetry.analysis import summarise
from manetd.telemetry.store import PacketStore

DURATION_S = float(os.environ.get("MANET_BENCH_TELEMETRY_S", "60"))
LOOPBACK = "127.0.0.1"


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((LOOPBACK, 0))
        return int(s.getsockname()[1])


def _cpu_s(pid: int) -> float:
    """User + system CPU time (s) of process ``pid``."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _lossd(db: Path, port: int, key: Path) -> subprocess.Popen[str]:
    p = subprocess.Popen([sys.executable, "-m", "manetd.telemetry.lossd", "--db", str(db),
                          "--listen", LOOPBACK, "--port", str(port), "--quiet", "--key-file", str(key)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout is not None
    line = p.stdout.readline()
    if not line.startswith("manet-lossd: listening"):
        p.kill()
        raise RuntimeError(f"lossd did not start: {line!r} {p.communicate()[1]!r}")
    return p


def _sender(port: int, rate_hz: float, count: int, key: Path) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "manetd.telemetry.sender", f"{LOOPBACK}:{port}",
                             "--rate", f"{rate_hz:g}", "--count", str(count), "--status-socket", "",
                             "--quiet", "--key-file", str(key)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run() -> list[Table]:
    with tempfile.TemporaryDirectory(prefix="bench-telemetry-") as tmp:
        db_a, db_b = Path(tmp) / "a.db", Path(tmp) / "b.db"
        port_a, port_b = _port(), _port()
        key = Path(tmp) / "telemetry.key"
        write_key(key, group=None)
        procs: list[subprocess.Popen[str]] = []
        try:
            la = _lossd(db_a, port_a, key)
            procs.append(la)
            lb = _lossd(db_b, port_b, key)
            procs.append(lb)
            n_fast = round(1000 * DURATION_S)
            cpu0, t0 = _cpu_s(la.pid), time.monotonic()
            senders = [_sender(port_a, 1000, n_fast, key), _sender(port_b, 10, round(10 * DURATION_S), key),
                       _sender(port_b, 100, round(100 * DURATION_S), key)]
            procs += senders
            senders[0].wait()
            cpu1, t1 = _cpu_s(la.pid), time.monotonic()
            for s in senders:
                s.wait()
            for lg in (la, lb):
                lg.send_signal(signal.SIGTERM)
                lg.wait(30)
            sender_out = [s.communicate()[0].strip() for s in senders]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()

        cpu_pct = 100.0 * (cpu1 - cpu0) / (t1 - t0)
        t_a = Table(f"telemetry logger at 1000 packets/s over loopback, {DURATION_S:g} s")
        with PacketStore.open_readonly(db_a) as st:
            (run_a,) = st.runs()
            rows = st.run_rows(run_a.run_id)
            sa = summarise(run_a.run_id, rows.seq, rows.send_ns, rows.recv_ns, rows.flags, False)
            drops = sum(s[4] for s in st.sessions())
        t_a.add("packets sent", sa.sent, "", f"{n_fast}", sa.sent == n_fast, fmt="d")
        t_a.add("packets recorded", sa.received, "", f"{n_fast} (all)",
                sa.received == n_fast and sa.rows == n_fast, fmt="d")
        t_a.add("lost", sa.lost, "", "0", sa.lost == 0, fmt="d")
        t_a.add("socket buffer drops", drops, "", "0", drops == 0, fmt="d")
        t_a.add("logger CPU", cpu_pct, "% of a core", "<= 20 %", cpu_pct <= 20.0, fmt=".1f")
        t_a.add("logger CPU per packet", 1e6 * (cpu1 - cpu0) / n_fast, "us", fmt=".1f")
        t_a.add("sender's own account", sender_out[0].split(": ", 1)[-1].split(",")[0])

        t_b = Table(f"telemetry sender rate from the logger's receive times, {DURATION_S:g} s")
        with PacketStore.open_readonly(db_b) as st:
            runs = st.runs()
            by_rows = sorted(runs, key=lambda r: r.rows)
            for nominal, info in zip((10.0, 100.0), by_rows, strict=True):
                r = st.run_rows(info.run_id)
                s = summarise(info.run_id, r.seq, r.send_ns, r.recv_ns, r.flags, False)
                span_s = (int(r.recv_ns.max()) - int(r.recv_ns.min())) / 1e9
                rate = (len(r.recv_ns) - 1) / span_s if span_s > 0 else 0.0
                err = abs(rate / nominal - 1.0) * 100.0
                t_b.add(f"{nominal:g} Hz: measured rate", rate, "Hz", fmt=".5f")
                t_b.add(f"{nominal:g} Hz: rate error", err, "%", "<= 1 %", err <= 1.0, fmt=".4f")
                fit_period_ns = float(np.polyfit(r.seq.astype(np.float64),
                                                 (r.recv_ns - r.recv_ns[0]).astype(np.float64), 1)[0])
                t_b.add(f"{nominal:g} Hz: least-squares rate", 1e9 / fit_period_ns, "Hz", fmt=".5f")
                gaps_ms = (r.recv_ns[1:] - r.recv_ns[:-1]) / 1e6
                dev = np.abs(gaps_ms - 1e3 / nominal)
                t_b.add(f"{nominal:g} Hz: receive interval p50/p99/max off period",
                        f"{np.percentile(dev, 50):.3f}/{np.percentile(dev, 99):.3f}/{dev.max():.3f}", "ms")
                t_b.add(f"{nominal:g} Hz: lost", s.lost, "", "0", s.lost == 0, fmt="d")
        return [t_a, t_b]


if __name__ == "__main__":
    for table in run():
        print(table.render())
        print()
