"""One tick of the trace as one loop kernel (compiled by :mod:`manetd.sim.jit`):
:meth:`manetd.sim.trace.Trace.record` writes a tick into its arrays in one call
instead of eight numpy conversions (each a microsecond or more however few the nodes).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from manetd.geometry import FloatArray
from manetd.sim.jit import compiled

IntArray = npt.NDArray[np.int64]


@compiled
def record_row(k: int, state: FloatArray, roles: npt.NDArray[np.int8], on_path: npt.NDArray[np.bool_],
               link: npt.NDArray[np.bool_], iu: IntArray, ju: IntArray, hop_to_base: IntArray,
               hop_to_agent: IntArray, hops_to_base: IntArray, pose: npt.NDArray[np.float32],
               role: npt.NDArray[np.int8], path: npt.NDArray[np.bool_], links: npt.NDArray[np.uint8],
               hb: npt.NDArray[np.int16], ha: npt.NDArray[np.int16], hops: npt.NDArray[np.int16]) -> None:
    """Row ``k`` of the trace's arrays from one tick: the states (N, 3) as float32, the
    roles, the path flags, the link matrix's upper triangle (pairs ``iu[p], ju[p]``)
    packed eight pairs a byte, first pair in the high bit (``numpy.packbits``), and the
    routing columns as int16 (values fit: node indices and hop counts)."""
    for i in range(state.shape[0]):
        for c in range(3):
            pose[k, i, c] = np.float32(state[i, c])
        role[k, i] = roles[i]
        path[k, i] = on_path[i]
        hb[k, i] = np.int16(hop_to_base[i])
        ha[k, i] = np.int16(hop_to_agent[i])
        hops[k, i] = np.int16(hops_to_base[i])
    for b in range(links.shape[1]):
        links[k, b] = 0
    for p in range(iu.size):
        if link[iu[p], ju[p]]:
            links[k, p >> 3] |= np.uint8(128 >> (p & 7))
