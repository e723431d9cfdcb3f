"""The device backends a node's configuration may name: one table that both the
configuration check (:mod:`manetd.daemon.config`) and the wiring
(:func:`manetd.daemon.wiring.build_parts`) read, as python-can keeps its bus
interfaces (name -> module and class, imported only when chosen: a backend's
missing dependency fails only on the node that names it).

``hardware.base.backend`` names the wheels and ``hardware.laser.backend`` the laser:
a name :data:`BACKENDS` lists for that kind, or ``none`` (no such device). Each
entry is ``"module:factory"``; the factory takes the node's
:class:`~manetd.daemon.config.DaemonConfig` and returns the part
(:class:`~manetd.daemon.parts.Wheels`, :class:`~manetd.daemon.parts.Laser`). Every
backend opens the pyserial URL of its section's ``url`` (``manetd check-config``
checks that the device is there). A fake device on a pty (:mod:`manetd.hw.fakes`,
the testbed's) is named as the real one, ``urg``/``khepera3``; the simulator drives
the core without devices.

To add a backend: write its factory, add its line here (a base backend its wheel
stop too, :data:`WHEEL_STOPS`); nothing else names it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal

from manetd.yamlconf import ConfigError
from manetd.yamlstrict import quote

if TYPE_CHECKING:
    from manetd.daemon.config import DaemonConfig
    from manetd.daemon.parts import Laser, Wheels

DeviceKind = Literal["base", "laser"]

NO_DEVICE = "none"
"""The backend name of a device the node does not have."""

BACKENDS: dict[DeviceKind, dict[str, str]] = {
    "base": {"khepera3": "manetd.daemon.wiring:khepera_wheels"},
    "laser": {"urg": "manetd.daemon.wiring:urg_laser"},
}

WHEEL_STOPS: dict[str, str] = {"khepera3": "manetd.hw.wheelstop:stop_wheels"}
"""Each base backend's wheel stop for a robot whose daemon is gone (``manetd
stop-wheels``, systemd's ``ExecStopPost=``): ``"module:function"``, the function
``(url, baudrate, timeout_s, tries) -> the try answered``, raising on no answer."""

WheelStop = Callable[[str, int, float, int], int]


class BackendError(ValueError):
    """A backend name the table does not list, or whose factory cannot be imported."""


def backend_names(kind: DeviceKind) -> tuple[str, ...]:
    """What ``hardware.<kind>.backend`` may be: the registered backends, then ``none``."""
    return (*BACKENDS[kind], NO_DEVICE)


def check_backend(kind: DeviceKind, name: str) -> None:
    """Raise :class:`ConfigError` (key ``backend``) naming the choices unless ``name``
    is one of :func:`backend_names`."""
    names = backend_names(kind)
    if name not in names:
        raise ConfigError("", "backend", f"{quote(name)} is not one of {list(names)}",
                          f"use one of {', '.join(names)}")


def load_wheels(name: str) -> Callable[[DaemonConfig], Wheels]:
    """The factory registered as base backend ``name``."""
    factory: Callable[[DaemonConfig], Wheels] = _load("base", name)
    return factory


def load_laser(name: str) -> Callable[[DaemonConfig], Laser]:
    """The factory registered as laser backend ``name``."""
    factory: Callable[[DaemonConfig], Laser] = _load("laser", name)
    return factory


def load_wheel_stop(name: str) -> WheelStop:
    """The wheel stop registered for base backend ``name``."""
    stop: WheelStop = _load("base", name, WHEEL_STOPS)
    return stop


def _load(kind: DeviceKind, name: str, table: dict[str, str] | None = None) -> Any:
    table = BACKENDS[kind] if table is None else table
    target = table.get(name)
    if target is None:
        raise BackendError(f"hardware.{kind}.backend: unknown backend {name!r} "
                           f"(known: {', '.join(table)})")
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise BackendError(f"hardware.{kind}.backend: {name!r} cannot be loaded ({target}): {exc}") from exc
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise BackendError(f"hardware.{kind}.backend: {name!r}: {target} names no factory")
    return factory
