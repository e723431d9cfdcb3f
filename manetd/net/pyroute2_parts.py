"""The parts of pyroute2 the daemon uses, imported without the package's ``__init__``.

``import pyroute2`` (and so ``from pyroute2 import IPRoute``, or any submodule,
which runs the package first) loads every API the library has: IPDB, NDB with
sqlite3, conntrack, ethtool, IPVS, WireGuard, plan9... about 160 modules and
11 MB of a daemon's resident memory, of which it uses the route socket
(``iproute.linux``), nl80211 (``iwutil``) and the namespaces' sockets (``netns``):
about 100 modules and 6 MB. :func:`pyroute2_module` imports one of those
submodules with a bare package module in ``sys.modules["pyroute2"]`` (its
``__path__``, none of its ``__init__``), so the submodules and what they import
load and nothing else.

The bare package stays: a later ``import pyroute2.x`` is a submodule import as
before. A name only the package's ``__init__`` defines (``from pyroute2 import
NDB``, ``pyroute2.__version__``) runs that ``__init__`` then, once, into the same
module (PEP 562's module ``__getattr__``), so every other user of pyroute2 in the
process finds the whole package and the same classes. When the whole package is
already imported, :func:`pyroute2_module` just imports the submodule.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import threading
import types
from collections.abc import Callable
from importlib.machinery import ModuleSpec
from typing import Any

PACKAGE = "pyroute2"

_lock = threading.RLock()


def _whole_package(pkg: types.ModuleType, spec: ModuleSpec) -> Callable[[str], Any]:
    """The bare package's ``__getattr__``: a submodule's name is left to the import
    system (AttributeError, as for any package's submodule not imported yet); any
    other name runs the package's ``__init__`` into ``pkg`` (once; another thread
    asking meanwhile waits for it), then is looked up."""
    done = False

    def package_getattr(name: str) -> Any:
        nonlocal done
        if importlib.util.find_spec(f"{PACKAGE}.{name}") is None:
            with _lock:
                if not done:
                    done = True
                    assert spec.loader is not None
                    spec.loader.exec_module(pkg)
            if name in pkg.__dict__:
                return pkg.__dict__[name]
        raise AttributeError(f"module {PACKAGE!r} has no attribute {name!r}")

    return package_getattr


def _bare_package() -> None:
    """Put the bare package in ``sys.modules`` unless pyroute2 is imported already."""
    with _lock:
        if PACKAGE in sys.modules:
            return
        spec = importlib.util.find_spec(PACKAGE)
        if spec is None or spec.loader is None or spec.submodule_search_locations is None:
            raise ImportError(f"{PACKAGE} is not installed (pip install {PACKAGE})", name=PACKAGE)
        pkg = importlib.util.module_from_spec(spec)
        pkg.__getattr__ = _whole_package(pkg, spec)  # type: ignore[method-assign]
        sys.modules[PACKAGE] = pkg


def pyroute2_module(name: str) -> types.ModuleType:
    """``pyroute2.<name>`` (e.g. ``iproute.linux``), imported with pyroute2's logger
    set up as its ``__init__`` does (``config.log``) but without the rest of it."""
    _bare_package()
    importlib.import_module(f"{PACKAGE}.config.log")
    return importlib.import_module(f"{PACKAGE}.{name}")
