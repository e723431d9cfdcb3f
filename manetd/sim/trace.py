"""Compact per-tick trace of a simulated mission, saved as one compressed ``.npz``.

Arrays (T = recorded ticks, N = nodes in roster order, P = N (N - 1) / 2 pairs):

- ``t_s`` (T,) float64: time (s);
- ``pose`` (T, N, 3) float32: true ``x_m, y_m, theta_rad``;
- ``role`` (T, N) int8: :class:`manetd.mission.role.Role` value;
- ``on_path`` (T, N) bool;
- ``links`` (T, ceil(P / 8)) uint8: radio links in range, upper-triangle pairs
  ``(i, j), i < j`` in row-major order, bit-packed (``numpy.unpackbits``);
- ``hop_to_base``, ``hop_to_agent`` (T, N) int16: index of each node's first hop
  towards the base / the agent in its own routing table, -1 without a route;
- ``hops_to_base`` (T, N) int16: hop count of that route, -1 without;
- ``ids`` (N,) str: node names; ``kinds`` (N,) str: ``base``, ``robot``, ``agent``.

:func:`load_trace` reads it back into a :class:`Trace`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.trace_kernel import record_row

GROW_TICKS = 4096
"""Rows the trace's arrays grow by at least when full."""


class Trace:
    """Recorded ticks; append with :meth:`record`, arrays via :meth:`arrays`. The ticks
    go into arrays that grow by an eighth (at least :data:`GROW_TICKS` rows) when full."""

    def __init__(self, ids: Sequence[str], kinds: Sequence[str]) -> None:
        self.ids = tuple(ids)
        self.kinds = tuple(kinds)
        n = len(self.ids)
        iu, ju = np.triu_indices(n, 1)
        self._iu = iu.astype(np.int64)
        self._ju = ju.astype(np.int64)
        self._t: list[float] = []
        self._cap = 0
        self._pose = np.zeros((0, n, 3), dtype=np.float32)
        self._role = np.zeros((0, n), dtype=np.int8)
        self._on_path = np.zeros((0, n), dtype=bool)
        self._links = np.zeros((0, (iu.size + 7) // 8), dtype=np.uint8)
        self._hb = np.zeros((0, n), dtype=np.int16)
        self._ha = np.zeros((0, n), dtype=np.int16)
        self._hops = np.zeros((0, n), dtype=np.int16)

    def _grow(self) -> None:
        k = len(self._t)
        self._cap = k + max(GROW_TICKS, k // 8)
        for name in ("_pose", "_role", "_on_path", "_links", "_hb", "_ha", "_hops"):
            old = getattr(self, name)
            new = np.zeros((self._cap, *old.shape[1:]), dtype=old.dtype)
            new[:k] = old[:k]
            setattr(self, name, new)

    def record(self, t_s: float, state: FloatArray, roles: Sequence[int], on_path: Sequence[bool],
               link: npt.NDArray[np.bool_], hop_to_base: npt.NDArray[np.int64],
               hop_to_agent: npt.NDArray[np.int64], hops_to_base: npt.NDArray[np.int64]) -> None:
        """Append one tick: true states (N, 3), roles, path flags, the link matrix
        (N, N) and the routing columns (one loop kernel,
        :func:`manetd.sim.trace_kernel.record_row`)."""
        k = len(self._t)
        if k == self._cap:
            self._grow()
        record_row(k, np.asarray(state, dtype=np.float64), np.asarray(roles, dtype=np.int8),
                   np.asarray(on_path, dtype=bool), np.asarray(link, dtype=bool), self._iu, self._ju,
                   np.asarray(hop_to_base, dtype=np.int64), np.asarray(hop_to_agent, dtype=np.int64),
                   np.asarray(hops_to_base, dtype=np.int64), self._pose, self._role, self._on_path,
                   self._links, self._hb, self._ha, self._hops)
        self._t.append(t_s)

    def __len__(self) -> int:
        return len(self._t)

    def arrays(self) -> dict[str, npt.NDArray[np.generic]]:
        k = len(self._t)
        return {
            "t_s": np.asarray(self._t, dtype=np.float64),
            "pose": self._pose[:k].copy(),
            "role": self._role[:k].copy(),
            "on_path": self._on_path[:k].copy(),
            "links": self._links[:k].copy(),
            "hop_to_base": self._hb[:k].copy(),
            "hop_to_agent": self._ha[:k].copy(),
            "hops_to_base": self._hops[:k].copy(),
            "ids": np.asarray(self.ids, dtype=str),
            "kinds": np.asarray(self.kinds, dtype=str),
        }

    def save(self, path: str | Path) -> None:
        np.savez_compressed(path, **self.arrays())  # type: ignore[arg-type]


def unpack_links(packed: npt.NDArray[np.uint8], n: int) -> npt.NDArray[np.bool_]:
    """Symmetric link matrix (N, N) from one tick's packed upper triangle."""
    iu = np.triu_indices(n, 1)
    bits = np.unpackbits(packed)[: iu[0].size].astype(bool)
    m = np.zeros((n, n), dtype=bool)
    m[iu] = bits
    m.T[iu] = bits
    return m


def load_trace(path: str | Path) -> dict[str, npt.NDArray[np.generic]]:
    """The arrays of a saved trace (see the module docstring)."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


HEADING_REVERSAL_RADPS = 2.0
"""Heading rate (rad/s) a turn must exceed, one way and then the other, to count as a
heading reversal in :func:`heading_reversals_per_min`: 0.2 rad (11 degrees) in one
0.1 s tick, about a third of a Khepera III's fastest turn. A robot steering round an
obstacle stays far below it; heading chatter (the heading flipping back and forth
from tick to tick) is far above it."""


def heading_reversals_per_min(t_s: FloatArray, theta_rad: FloatArray,
                              threshold_radps: float = HEADING_REVERSAL_RADPS,
                              window_s: float = 60.0) -> FloatArray:
    """Heading chatter of each node: the most heading reversals in any ``window_s`` (s)
    of the trace, per minute.

    ``t_s`` (T,) are the trace times (s), ``theta_rad`` (T, N) the headings (rad). The
    heading rate is the wrapped heading change over each interval; a reversal is a
    turn faster than ``threshold_radps`` (rad/s) one way following one faster than it
    the other way (slower turns in between are skipped). Returns (N,) reversals per
    minute (0 for a trace shorter than two samples)."""
    t = np.asarray(t_s, dtype=np.float64)
    th = np.asarray(theta_rad, dtype=np.float64)
    n = th.shape[1] if th.ndim == 2 else 0
    out = np.zeros(n)
    if t.size < 2 or n == 0:
        return out
    dth = np.diff(th, axis=0)
    dth = (dth + np.pi) % (2.0 * np.pi) - np.pi  # wrapped into [-pi, pi)
    rate = dth / np.diff(t)[:, None]
    fast = np.sign(rate) * (np.abs(rate) > threshold_radps)
    for j in range(n):
        k = np.flatnonzero(fast[:, j])
        s = fast[k, j]
        at = t[1:][k[1:][s[1:] != s[:-1]]]  # times of the reversals
        if at.size:
            last = np.searchsorted(at, at + window_s, side="left")
            out[j] = float((last - np.arange(at.size)).max()) * 60.0 / window_s
    return out
