"""Standard modules the robot daemon keeps out of its process (its memory budget).

``manetd run`` calls :func:`keep_out` before anything else is imported. From then
on an import of a module in :data:`KEPT_OUT` raises ``ModuleNotFoundError`` naming
this module: asyncio, ``hmac`` and ``hashlib`` take that as a Python built without
OpenSSL (asyncio offers no TLS, the hashes are Python's own), which is what the
daemon needs of them. A module already imported stays as it is.

Why: asyncio imports ``ssl`` (``_ssl``, OpenSSL's libssl and libcrypto) for a TLS
the daemon never speaks, and ``hmac``/``hashlib`` import ``_hashlib`` (libcrypto)
for a SHA-256 that Python has built in (a beacon's truncated HMAC,
:class:`manetd.keys.TruncatedHmac`, takes about 7.7 us instead of 5.9 us: well under
0.01 % of a core at the daemon's rates). Together 4.7 MB of a 48 MB daemon
(x86-64, README "Running on a robot": memory).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType

KEPT_OUT: dict[str, str] = {
    "ssl": "asyncio's TLS (OpenSSL's libssl): the daemon speaks no TLS",
    "_hashlib": "OpenSSL's hashes (libcrypto): hmac and hashlib use Python's own SHA-256",
}
"""Module -> what it is and why the daemon does without it."""


class KeptOut:
    """A meta path finder that refuses the modules of :data:`KEPT_OUT`."""

    def find_spec(self, fullname: str, path: Sequence[str] | None = None,
                  target: ModuleType | None = None) -> ModuleSpec | None:
        top = fullname.partition(".")[0]
        if top in KEPT_OUT:
            raise ModuleNotFoundError(f"manetd run keeps {top} out of its process ({KEPT_OUT[top]}; "
                                      f"{__name__})", name=fullname)
        return None


def keep_out() -> list[str]:
    """Refuse the modules of :data:`KEPT_OUT` from now on (idempotent); returns those
    refused, i.e. not imported already."""
    if not any(isinstance(f, KeptOut) for f in sys.meta_path):
        sys.meta_path.insert(0, KeptOut())
    return [m for m in KEPT_OUT if m not in sys.modules]
