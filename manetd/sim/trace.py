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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray


@dataclass
class Trace:
    """Recorded ticks; append with :meth:`record`, arrays via :meth:`arrays`."""

    ids: tuple[str, ...]
    kinds: tuple[str, ...]
    _t: list[float] = field(default_factory=list)
    _pose: list[npt.NDArray[np.float32]] = field(default_factory=list)
    _role: list[npt.NDArray[np.int8]] = field(default_factory=list)
    _on_path: list[npt.NDArray[np.bool_]] = field(default_factory=list)
    _links: list[npt.NDArray[np.uint8]] = field(default_factory=list)
    _hb: list[npt.NDArray[np.int16]] = field(default_factory=list)
    _ha: list[npt.NDArray[np.int16]] = field(default_factory=list)
    _hops: list[npt.NDArray[np.int16]] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = len(self.ids)
        self._iu = np.triu_indices(n, 1)

    def record(self, t_s: float, state: FloatArray, roles: Sequence[int], on_path: Sequence[bool],
               link: npt.NDArray[np.bool_], hop_to_base: npt.NDArray[np.int64],
               hop_to_agent: npt.NDArray[np.int64], hops_to_base: npt.NDArray[np.int64]) -> None:
        """Append one tick: true states (N, 3), roles, path flags, the link matrix
        (N, N) and the routing columns."""
        self._t.append(t_s)
        self._pose.append(state.astype(np.float32))
        self._role.append(np.asarray(roles, dtype=np.int8))
        self._on_path.append(np.asarray(on_path, dtype=bool))
        self._links.append(np.packbits(link[self._iu]))
        self._hb.append(hop_to_base.astype(np.int16))
        self._ha.append(hop_to_agent.astype(np.int16))
        self._hops.append(hops_to_base.astype(np.int16))

    def __len__(self) -> int:
        return len(self._t)

    def arrays(self) -> dict[str, npt.NDArray[np.generic]]:
        n = len(self.ids)
        npairs = n * (n - 1) // 2
        empty_links = np.zeros((0, (npairs + 7) // 8), dtype=np.uint8)
        return {
            "t_s": np.asarray(self._t, dtype=np.float64),
            "pose": np.asarray(self._pose, dtype=np.float32).reshape(-1, n, 3),
            "role": np.asarray(self._role, dtype=np.int8).reshape(-1, n),
            "on_path": np.asarray(self._on_path, dtype=bool).reshape(-1, n),
            "links": np.asarray(self._links, dtype=np.uint8) if self._links else empty_links,
            "hop_to_base": np.asarray(self._hb, dtype=np.int16).reshape(-1, n),
            "hop_to_agent": np.asarray(self._ha, dtype=np.int16).reshape(-1, n),
            "hops_to_base": np.asarray(self._hops, dtype=np.int16).reshape(-1, n),
            "ids": np.asarray(self.ids, dtype=str),
            "kinds": np.asarray(self.kinds, dtype=str),
        }

    def save(self, path: str | Path) -> None:
        np.savez_compressed(path, **self.arrays())  # type: ignore[arg-type]

    def link_matrix(self, k: int) -> npt.NDArray[np.bool_]:
        """Link matrix (N, N) of recorded tick ``k``."""
        return unpack_links(self._links[k], len(self.ids))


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
