"""The mission trace keeps every recorded tick as recorded: poses to float32, the link
matrix bit-packed (and unpacked back), roles, path flags and routing columns, across
the arrays' growth and a save and load; the same without numba."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from manetd.sim import trace as trace_mod
from manetd.sim import trace_kernel
from manetd.sim.jit import plain
from manetd.sim.trace import GROW_TICKS, Trace, load_trace, unpack_links


@pytest.mark.parametrize(("n", "compiled"), [(1, True), (7, True), (23, True), (7, False)])
def test_a_trace_gives_back_every_tick_it_recorded(n: int, compiled: bool, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    if not compiled:
        monkeypatch.setattr(trace_mod, "record_row", plain(trace_kernel.record_row))
    rng = np.random.default_rng(n)
    ticks = GROW_TICKS + 300 if compiled else 300  # past a growth of the arrays
    ids = tuple(f"n{i}" for i in range(n))
    tr = Trace(ids, ("base", *("robot",) * (n - 1)))
    want: list[tuple[np.ndarray, ...]] = []
    for k in range(ticks):
        state = rng.normal(0.0, 40.0, (n, 3))
        roles = rng.integers(0, 9, n).tolist()
        on_path = (rng.random(n) < 0.5).tolist()
        link = rng.random((n, n)) < 0.4
        link = (link | link.T) & ~np.eye(n, dtype=bool)
        hops = rng.integers(-1, n, (3, n))
        tr.record(0.1 * k, state, roles, on_path, link, hops[0], hops[1], hops[2])
        want.append((state, np.array(roles), np.array(on_path), link, hops))
    tr.save(tmp_path / "trace.npz")
    got = load_trace(tmp_path / "trace.npz")
    assert len(tr) == ticks and got["pose"].shape == (ticks, n, 3) and got["pose"].dtype == np.float32
    assert got["links"].shape == (ticks, (n * (n - 1) // 2 + 7) // 8)
    for k in (0, 1, ticks // 2, ticks - 1):
        state, roles, on_path, link, hops = want[k]
        assert np.array_equal(got["pose"][k], state.astype(np.float32))
        assert np.array_equal(got["role"][k], roles) and np.array_equal(got["on_path"][k], on_path)
        assert np.array_equal(unpack_links(got["links"][k], n), link)
        for name, row in zip(("hop_to_base", "hop_to_agent", "hops_to_base"), hops, strict=True):
            assert got[name].dtype == np.int16 and np.array_equal(got[name][k], row)
    assert np.array_equal(got["t_s"], 0.1 * np.arange(ticks)) and tuple(got["ids"]) == ids
