"""``make bench`` / hw: full-scan SCIP decode, ours against the ``hokuyolx`` package.

One 682-step MD reply (URG-04LX, 3-char values straddling 64-char lines) is
decoded (a) by our vectorised codec as the driver runs it (``ScanDecoder``), (b) by
our generic path (``parse_reply`` + ``decode_scan``) and (c) in the same run by the
decoder of ``hokuyolx`` (pure Python, PyPI), installed for the benchmark only into
``.venv/bench-deps`` and run in a child process with that folder on PYTHONPATH, so
the project never imports it. Target: ours >= 20x faster, <= 40 us median.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from tables import Table, median_time_s

from manetd.geometry import Pose, raycast
from manetd.hw import scip_commands, scip_scans
from manetd.hw.obstacles import scan_to_obstacles

ROOT = Path(__file__).resolve().parents[2]
DEPS = ROOT / ".venv" / "bench-deps"
HOKUYOLX = "hokuyolx==0.9.0"

REFERENCE = r"""
import json, statistics, sys, time
from codecs import decode
from hokuyolx.hokuyo import HokuyoLX
reply = open(sys.argv[1], "rb").read()
lx = object.__new__(HokuyoLX)  # its decoding methods need no connection

def ref():
    lines = decode(reply[:-2], "ascii").split("\n")  # as HokuyoLX._recv splits a reply
    HokuyoLX._check_sum(lines[1])                     # status
    ts = HokuyoLX._convert2int(HokuyoLX._check_sum(lines[2]))
    return ts, lx._process_scan_data(lines[3:], False)

for _ in range(20):
    ref()
samples = []
for _ in range(int(sys.argv[2])):
    t0 = time.perf_counter()
    ref()
    samples.append(time.perf_counter() - t0)
ts, values = ref()
print(json.dumps({"median_s": statistics.median(samples), "timestamp": ts,
                  "values": [int(v) for v in values]}))
"""


def _install_hokuyolx() -> str:
    """'' when hokuyolx can be imported from DEPS, else why not."""
    if (DEPS / "hokuyolx").is_dir():
        return ""
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--disable-pip-version-check",
                        "--no-deps", "--target", str(DEPS), HOKUYOLX],
                       capture_output=True, text=True, timeout=300, check=False)
    if r.returncode != 0 or not (DEPS / "hokuyolx").is_dir():
        return (r.stderr.strip().splitlines() or ["pip failed"])[-1]
    return ""


def _reference(reply: bytes, repeat: int) -> dict[str, object] | str:
    why = _install_hokuyolx()
    if why:
        return why
    with tempfile.NamedTemporaryFile(suffix=".scip") as f:
        f.write(reply)
        f.flush()
        env = dict(os.environ, PYTHONPATH=str(DEPS))
        r = subprocess.run([sys.executable, "-c", REFERENCE, f.name, str(repeat)], env=env,
                           capture_output=True, text=True, timeout=600, check=False)
    if r.returncode != 0:
        return (r.stderr.strip().splitlines() or ["reference failed"])[-1]
    out: dict[str, object] = json.loads(r.stdout)
    return out


def run() -> list[Table]:
    rng = np.random.default_rng(4)
    values = rng.integers(20, 5600, 682)
    values[::50] = 0  # a few error codes, as real scans have
    echo = b"MD0044072501000"
    reply = scip_scans.encode_scan_reply(echo, "99", 12_345_678, values)
    (block,) = scip_commands.ReplyFramer().feed(reply)

    dec = scip_scans.ScanDecoder()
    dec.expect(echo)
    assert np.array_equal(dec.decode_block(block).values, values)
    ours = median_time_s(lambda: dec.decode_block(block), repeat=5000, warmup=500)
    generic = median_time_s(lambda: scip_scans.decode_scan(scip_commands.parse_reply(block)), repeat=3000)

    tables = [_obstacles_table()]
    t = Table("hw: SCIP full-scan decode (682 steps, MD reply -> timestamp + values)")
    tables.insert(0, t)
    t.add("ours, ScanDecoder (what the driver runs)", ours * 1e6, "us", "<= 40 us",
          ours <= 40e-6, fmt=".1f")
    t.add("ours, parse_reply + decode_scan", generic * 1e6, "us", fmt=".1f")
    ref = _reference(reply, 500)
    if isinstance(ref, str):
        t.add("hokuyolx 0.9.0 decoder", f"unavailable: {ref[:60]}", "", ">= 20x slower", False)
        return tables
    ref_s = float(ref["median_s"])  # type: ignore[arg-type]
    same = ref["values"] == values.tolist() and ref["timestamp"] == 12_345_678
    t.add("hokuyolx 0.9.0 decoder, same reply", ref_s * 1e6, "us", fmt=".1f")
    t.add("speed-up, ours vs hokuyolx", ref_s / ours, "x", ">= 20x", ref_s / ours >= 20.0,
          fmt=".1f")
    t.add("same values and timestamp as hokuyolx", "yes" if same else "NO", "", "yes", same)
    return tables


def _obstacles_table() -> Table:
    """scan_to_obstacles on a simulated room scan (what the Brain's tick takes)."""
    a = (np.arange(44, 726) - 384) * 2 * np.pi / 1024
    walls = np.array([[-1, -1, 3, -1], [3, -1, 3, 2], [3, 2, -1, 2], [-1, 2, -1, -1],
                      [1, 0.2, 1.2, 0.5]], dtype=np.float64)
    clean = raycast(0.0, 0.0, a, walls, 5.6)
    noisy = clean + np.random.default_rng(1).normal(0.0, 0.01, clean.shape)  # URG: +-10 mm
    t = Table("hw: obstacles from a 682-step scan (room 4 x 3 m and a post)")
    for name, r in (("clean", clean), ("1 cm noise", noisy)):
        n = len(scan_to_obstacles(r, a, Pose(0.0, 0.0, 0.0)))
        s = median_time_s(lambda r=r: scan_to_obstacles(r, a, Pose(0.0, 0.0, 0.0)), repeat=300,
                          warmup=20)
        t.add(f"scan_to_obstacles, {name}: {n} obstacles", s * 1e6, "us", fmt=".0f")
    return t
