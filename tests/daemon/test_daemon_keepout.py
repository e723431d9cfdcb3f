"""The standard modules ``manetd run`` keeps out of its process (``manetd.daemon.keepout``):
refused with a message naming why, and what the daemon needs of asyncio, hmac and
hashlib works without them. Each case in a fresh interpreter (what matters is what
a process has imported)."""

from __future__ import annotations

import json
import subprocess
import sys


def _run(code: str) -> dict[str, object]:
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    out: dict[str, object] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


def test_kept_out_modules_are_refused_and_asyncio_and_the_beacon_mac_work_without_them() -> None:
    out = _run("""
import json, sys
from manetd.daemon.keepout import keep_out
refused = keep_out()
import asyncio, hashlib, hmac
from manetd.keys import TruncatedHmac
try:
    import ssl
    error = ""
except ModuleNotFoundError as exc:
    error = str(exc)

async def echo():  # a UDP round trip on the loop, as the beacon link's
    loop = asyncio.get_running_loop()
    got = loop.create_future()
    class P(asyncio.DatagramProtocol):
        def datagram_received(self, data, addr):
            got.set_result(data)
    t, _ = await loop.create_datagram_endpoint(P, local_addr=("127.0.0.1", 0))
    t.sendto(b"ping", t.get_extra_info("sockname"))
    data = await asyncio.wait_for(got, 5.0)
    t.close()
    return data.decode()

# RFC 4231 test case 2
mac = TruncatedHmac(b"Jefe").mac(b"what do ya want for nothing?").hex()
print(json.dumps({"refused": refused, "error": error, "echo": asyncio.run(echo()), "mac": mac,
                  "loaded": [m for m in ("ssl", "_ssl", "_hashlib") if m in sys.modules]}))
""")
    full = "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"
    assert out["refused"] == ["ssl", "_hashlib"] and out["loaded"] == []
    assert "manetd run keeps ssl out" in str(out["error"]) and "manetd.daemon.keepout" in str(out["error"])
    assert out["echo"] == "ping"
    assert full.startswith(str(out["mac"])) and len(str(out["mac"])) >= 16


def test_a_module_imported_before_stays_usable() -> None:
    out = _run("""
import json, ssl
from manetd.daemon.keepout import keep_out
refused = keep_out()
print(json.dumps({"refused": refused, "tls": ssl.create_default_context().protocol.name}))
""")
    refused = out["refused"]
    assert isinstance(refused, list) and "ssl" not in refused
    assert str(out["tls"]).startswith("PROTOCOL_TLS")
