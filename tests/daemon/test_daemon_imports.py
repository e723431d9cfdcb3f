"""What a running ``manetd run`` has imported: its resident memory is mostly the
modules it loads (README "Running on a robot": memory), so what it does not use
must not load. The modules come from the daemon process itself (``python -v``
through ``PYTHONVERBOSE``: every module loaded, on its stderr; an import refused
has no line)."""

from __future__ import annotations

import re
import time

import pytest

from manetd.testing.daemon_harness import DaemonRehearsal

UNUSED = {
    "importlib.metadata": "only --version reads the package metadata",
    "pyroute2.ndb": "pyroute2's package __init__ (manetd.net.pyroute2_parts)",
    "pyroute2.ipdb": "pyroute2's package __init__",
    "pyroute2.conntrack": "pyroute2's package __init__",
    "sqlite3": "pyroute2's NDB",
    "manetd.sim": "the simulator",
    "manetd.testbed": "the testbed",
    "manetd.testing": "test support",
    "matplotlib": "plots",
    "numba": "the simulator's compiled kernels (~115 MB)",
    "hypothesis": "tests",
    "ssl": "asyncio's TLS (manetd.daemon.keepout)",
    "_hashlib": "OpenSSL's hashes (manetd.daemon.keepout)",
    "pyroute2.iproute": "pyroute2's IPRoute API (manetd.net.rtnl_socket)",
    "unittest": "pyroute2's IPRoute mock",
    "numpy.ma": "np.percentile's np.unique (the loop statistics: manetd.daemon.ticker.percentiles)",
}
"""Module -> what it belongs to; none of them (nor their submodules) is the daemon's."""

_IMPORT = re.compile(r"^import '([\w.]+)' # ", re.MULTILINE)


def test_the_running_daemon_loads_no_module_it_does_not_use(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PYTHONVERBOSE", "1")
    r = DaemonRehearsal()
    try:
        r.start()
        # the link reader's first radio poll (a worker thread) imports pyroute2's parts
        deadline = time.monotonic() + 20.0
        while r.status()["parts"]["links"]["signal"] == "starting" and time.monotonic() < deadline:
            time.sleep(0.1)
        links = r.status()["parts"]["links"]
        time.sleep(1.0)  # a few ticks, a recording flush
        assert r.terminate() == 0
        log = r.log()
    finally:
        r.close()
    assert links["signal"].startswith("not wireless"), links
    loaded = set(_IMPORT.findall(log))
    # the log does list the daemon's imports, those after start-up too (the radio poll's)
    assert {"numpy", "asyncio", "manetd.daemon.core", "mcap", "pyroute2.iwutil"} <= loaded
    found = {m: why for m, why in UNUSED.items() if any(n == m or n.startswith(m + ".") for n in loaded)}
    assert found == {}
