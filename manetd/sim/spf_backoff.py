"""olsrd's SPF backoff in the routing model (:mod:`manetd.sim.routing`, metric
``etx``): a node runs its route computation at most once in ``spf_backoff_s``
(1 s, fixed in ``olsr_spf.c``); a change within that time is dropped and computed
at the next run, which a hello that counts as a change starts (with link quality
olsrd counts every hello that lists another symmetric neighbour, as it resets and
re-adds the 2-hop path costs it carries: ``process_package.c``), or a hello
interval after the backoff when none comes.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

BoolArray = npt.NDArray[np.bool_]


class SpfBackoff:
    """The backoff of ``n`` nodes' route computations (s: ``backoff_s``,
    ``hello_interval_s``)."""

    def __init__(self, n: int, backoff_s: float, hello_interval_s: float) -> None:
        self.backoff_s = backoff_s
        self.hello_interval_s = hello_interval_s
        self._ready = np.full(n, -math.inf)  # [m]: m's SPF backoff ends at (s)
        self._missed = np.zeros(n, dtype=bool)  # [m]: a change was dropped since m's last SPF

    def runs(self, now_s: float, dirty: BoolArray, hello_change: BoolArray) -> BoolArray:
        """The nodes whose tables are recomputed now, of those with a change
        (``dirty``) or a hello that counts as one (``hello_change``); starts the
        backoff of every node that ran its computation (olsrd runs it whether or not
        anything changed)."""
        ready = self._ready <= now_s
        overdue = self._missed & (self._ready + self.hello_interval_s <= now_s)
        runs = ready & (dirty | hello_change | overdue)
        self._missed |= dirty & ~ready
        self._ready[runs] = now_s + self.backoff_s
        out = runs & (dirty | self._missed)
        self._missed[runs] = False
        return out

    def due(self) -> float:
        """When a dropped change is computed at the latest (s; inf: none dropped): a
        hello interval after the backoff, when no hello came (a node that lost its
        neighbours; olsrd's link timers and LQ changes would trigger it about then)."""
        if not self._missed.any():
            return math.inf
        return float(np.min(self._ready[self._missed])) + self.hello_interval_s

    def reset(self, m: int) -> None:
        """Node ``m``'s daemon restarted: no backoff, nothing dropped."""
        self._ready[m] = -math.inf
        self._missed[m] = False
