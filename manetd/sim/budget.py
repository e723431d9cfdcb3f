"""What a simulated mission will cost before it starts: ticks and memory.

:func:`memory_estimate_bytes` adds up what grows with the scenario (N nodes, T
recorded trace ticks, K ticks, W walls):

- the routing model's topology array ``(N, N, N)`` bool (each node's view of every
  origin's neighbour set, :class:`manetd.sim.routing.LinkStateRouting`) and its
  ``(N, N)`` tables and step temporaries, about ``ROUTING_PAIR_BYTES`` per pair;
  with the ``etx`` metric also the ``(N, N, N)`` float64 topology costs and the
  link quality windows ``(N, N, lq_window)`` int64 twice (:class:`manetd.sim.etx.EtxFF`);
- the radio's ``(N, N)`` matrices each tick (log-distance and shadowing: the pairs
  times the walls crossed test; shadowing: its state and draws), the bus and the
  metrics' link matrix, ``RADIO_PAIR_BYTES`` per pair;
- the trace (:class:`manetd.sim.trace.Trace`): per recorded tick the poses, roles,
  path flags, routing columns (``TRACE_NODE_BYTES`` per node), the bit-packed link
  triangle and one numpy object per array, held twice when saved;
- per tick the agent's distance, per telemetry packet its fate, per localized node
  and recorded tick an error sample;
- the interpreter with numpy, numba and the compiled kernels (``BASE_BYTES``).

:func:`available_memory_bytes` reads ``MemAvailable`` from ``/proc/meminfo``;
``manetd sim`` refuses a run whose estimate is above it, before building anything.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from manetd.sim.scenario import Scenario

BASE_BYTES = 560 << 20
"""The process before the first tick: interpreter, numpy, numba, kernels (bytes). The
first run after an install also compiles the kernels (LLVM): a short swarm50 run
peaked at 380 MB against 263 MB with the kernels cached, and at 479 MiB in a CI run
from a fresh clone once the hop-count and line-extraction kernels had joined them."""
ROUTING_PAIR_BYTES = 120
"""Routing model tables and step temporaries per node pair (bytes)."""
RADIO_PAIR_BYTES = 60
"""Radio matrices, bus and metrics per node pair (bytes), without walls."""
WALL_PAIR_BYTES = 24
"""Log-distance and shadowing radio: per node pair and wall (bytes)."""
SHADOWING_PAIR_BYTES = 64
"""Shadowing radio: its per-pair state and each tick's draws (bytes)."""
ETX_PAIR_BYTES = 100
"""ETX metric: link quality tables and path costs per node pair (bytes)."""
TRACE_NODE_BYTES = 2 * 40
"""Trace per node and recorded tick, kept and then copied when saved (bytes)."""
TRACE_TICK_BYTES = 2 * 900
"""Trace per recorded tick: the numpy objects of one record, kept and copied (bytes)."""
TICK_BYTES = 40
"""Per tick: the agent's distance to the base (bytes)."""
PACKET_BYTES = 120
"""Per telemetry packet: its send time, hop count and fate (bytes)."""
LOC_SAMPLE_BYTES = 120
"""Per localized node and recorded tick: one error sample (bytes)."""

MEMINFO = Path("/proc/meminfo")


def memory_estimate_bytes(scn: Scenario, walls: int) -> int:
    """Peak memory (bytes) a run of ``scn`` on a map of ``walls`` walls needs, about."""
    n = len(scn.node_ids)
    pairs = n * n
    mission_ticks = round(scn.duration_s / scn.tick_s)
    recorded = min(mission_ticks, math.ceil(scn.duration_s / scn.trace_period_s)) + 1
    routing = n**3 + ROUTING_PAIR_BYTES * pairs
    if scn.routing.metric == "etx":
        routing += 8 * n**3 + 2 * 8 * pairs * scn.routing.lq_window + ETX_PAIR_BYTES * pairs
    radio = RADIO_PAIR_BYTES * pairs
    if scn.radio.model != "disk":
        radio += WALL_PAIR_BYTES * pairs * walls
    if scn.radio.model == "shadowing":
        radio += SHADOWING_PAIR_BYTES * pairs
    trace = recorded * (TRACE_NODE_BYTES * n + TRACE_TICK_BYTES + 2 * math.ceil(pairs / 16))
    packets = math.ceil(scn.duration_s * scn.traffic.telemetry_rate_hz) * PACKET_BYTES
    localized = len(scn.mobile_ids) if scn.odometry.pose_source == "ekf" else 0
    loc = recorded * localized * LOC_SAMPLE_BYTES
    return BASE_BYTES + routing + radio + trace + TICK_BYTES * mission_ticks + packets + loc


def available_memory_bytes(meminfo: Path | None = None) -> int | None:
    """``MemAvailable`` (bytes) from ``/proc/meminfo``; None when it cannot be read."""
    try:
        text = (meminfo or MEMINFO).read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    m = re.search(r"^MemAvailable:\s+(\d+)\s*kB", text, re.MULTILINE)
    return int(m.group(1)) * 1024 if m else None


def memory_problem(scn: Scenario, walls: int, available: int | None) -> str | None:
    """Why the run would not fit in ``available`` bytes (None: it fits, or unknown)."""
    need = memory_estimate_bytes(scn, walls)
    if available is None or need <= available:
        return None
    return (f"needs about {need / 2**20:.0f} MiB ({len(scn.node_ids)} nodes, "
            f"{scn.duration_s:g} s, trace every {max(scn.trace_period_s, scn.tick_s):g} s), "
            f"the machine has {available / 2**20:.0f} MiB available")
