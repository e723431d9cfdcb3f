"""Registry of device backends: configuration names a kind and a backend, the
registry gives the class, imported only when chosen (a missing dependency fails
only for the backend that needs it), as python-can does for its interfaces.

    cls = load_backend("laser", "urg")    # -> manetd.hw.urg.UrgDriver
    drv = cls(url, config)

Kinds and names: ``laser``: ``urg``, ``fake-urg``; ``base``: ``khepera3``,
``fake-khepera3``. The simulator drives the same sans-IO core with its own devices
and needs no entry here; the fakes serve a pty that the real drivers open.
"""

from __future__ import annotations

import importlib

BACKENDS: dict[str, dict[str, str]] = {
    "laser": {"urg": "manetd.hw.urg:UrgDriver", "fake-urg": "manetd.hw.fake_urg:FakeUrg"},
    "base": {"khepera3": "manetd.hw.khepera:KheperaDriver",
             "fake-khepera3": "manetd.hw.fake_khepera:FakeKhepera"},
}


class BackendError(LookupError):
    """Unknown kind or backend name, or its module cannot be imported."""


def load_backend(kind: str, name: str) -> type:
    """The class registered as ``name`` for ``kind``."""
    names = BACKENDS.get(kind)
    if names is None:
        raise BackendError(f"unknown device kind {kind!r} (known: {', '.join(BACKENDS)})")
    target = names.get(name)
    if target is None:
        raise BackendError(f"unknown {kind} backend {name!r} (known: {', '.join(names)})")
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise BackendError(f"{kind} backend {name!r} cannot be loaded: {exc}") from exc
    cls = getattr(module, attr)
    if not isinstance(cls, type):
        raise BackendError(f"{target} is not a class")
    return cls
