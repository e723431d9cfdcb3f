"""What an olsrd configuration file says (pure functions of its text): the routing
model's timers and metric (:func:`model_fields`; :func:`with_daemon_config` for a
scenario's ``routing.daemon_config``), the kernel table and protocol of its routes and
jsoninfo's address (:func:`routes_and_jsoninfo`, for the testbed's manetd), and
the same file with another interface and other timers (:func:`templated`, the
testbed's olsrd in each namespace).

Only what ``configs/olsrd.conf`` uses is read: a key must be on exactly one line
(``Key value``; the interface block's keys are the one interface's). Errors are
:class:`OlsrConfError` naming the key.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from manetd.sim.routing_timers import RoutingTimers
from manetd.yamlconf import ConfigError
from manetd.yamlstrict import quote

TIMER_KEYS = {"HelloInterval": "hello_interval_s", "HelloValidityTime": "neighbour_hold_s",
              "TcInterval": "tc_interval_s", "TcValidityTime": "topology_hold_s"}
"""olsrd.conf interface keys -> the routing model's (and a scenario's ``routing:``) keys."""
METRIC_BY_LQ_LEVEL = {"0": "hop_count", "2": "etx"}
"""``LinkQualityLevel`` -> the model's metric (2 is etx_ff's ETX, the only LQ algorithm modelled)."""


class OlsrConfError(ValueError):
    """A configuration that does not say what is needed; ``str()`` names the key."""


def value(text: str, key: str) -> str:
    """The value of the one line ``key VALUE`` (quotes removed)."""
    found = re.findall(rf"^[ \t]*{key}[ \t]+(\S+)", text, re.MULTILINE)
    if len(found) != 1:
        raise OlsrConfError(f"olsrd.conf: expected one {key} line, found {len(found)}")
    return str(found[0]).strip('"')


def _seconds(text: str, key: str) -> float:
    v = value(text, key)
    try:
        s = float(v)
    except ValueError:
        raise OlsrConfError(f"olsrd.conf: {key} {v!r} is not a number of seconds") from None
    if not 0.0 < s < 3600.0:
        raise OlsrConfError(f"olsrd.conf: {key} {v} s is out of (0, 3600)")
    return s


def _int(key: str, v: str) -> int:
    if not v.isdigit():
        raise OlsrConfError(f"olsrd.conf: {key} {v!r} is not a number")
    return int(v)


def model_fields(text: str) -> dict[str, Any]:
    """The routing model's fields the file fixes: the four timers (s), ``metric``
    from ``LinkQualityLevel``, ``lq_fisheye`` from ``LinkQualityFishEye`` and, with
    no ``UseHysteresis yes``, one hello to detect a link."""
    out: dict[str, Any] = {attr: _seconds(text, key) for key, attr in TIMER_KEYS.items()}
    level = value(text, "LinkQualityLevel")
    if level not in METRIC_BY_LQ_LEVEL:
        raise OlsrConfError(f"olsrd.conf: LinkQualityLevel {level} is not modelled (0 or 2)")
    out["metric"] = METRIC_BY_LQ_LEVEL[level]
    if level == "2" and value(text, "LinkQualityAlgorithm") != "etx_ff":
        raise OlsrConfError("olsrd.conf: only LinkQualityAlgorithm \"etx_ff\" is modelled")
    out["lq_fisheye"] = value(text, "LinkQualityFishEye") == "1"
    if re.search(r"^[ \t]*UseHysteresis[ \t]+yes", text, re.MULTILINE):
        raise OlsrConfError("olsrd.conf: UseHysteresis yes is not modelled")
    out["hellos_to_detect"] = 1
    return out


@dataclass(frozen=True)
class OlsrdRoutes:
    """The kernel table and protocol of olsrd's routes and jsoninfo's ``HOST:PORT``."""

    table: int
    protocol: int
    jsoninfo: str


def routes_and_jsoninfo(text: str) -> OlsrdRoutes:
    """``RtTable``, ``RtProto`` and jsoninfo's ``accept`` address and ``port``."""
    block = re.search(r'LoadPlugin\s+"olsrd_jsoninfo[^"]*"\s*\{([^}]*)\}', text)
    if block is None:
        raise OlsrConfError("olsrd.conf: no LoadPlugin \"olsrd_jsoninfo...\" block")
    params = dict(re.findall(r'PlParam\s+"([^"]+)"\s+"([^"]*)"', block.group(1)))
    port = _int('jsoninfo PlParam "port"', params.get("port", "9090"))
    return OlsrdRoutes(table=_int("RtTable", value(text, "RtTable")),
                       protocol=_int("RtProto", value(text, "RtProto")),
                       jsoninfo=f"{params.get('accept', '127.0.0.1')}:{port}")


def templated(text: str, interface: str, timers: RoutingTimers, hello_interval_s: float | None = None) -> str:
    """``text`` with its one ``Interface`` block renamed to ``interface`` and the four
    timers set from ``timers`` (s); ``hello_interval_s`` overrides ``HelloInterval``.
    Nothing else changes."""
    names = re.findall(r'^[ \t]*Interface[ \t]+"[^"]*"', text, re.MULTILINE)
    if len(names) != 1:
        raise OlsrConfError(f"olsrd.conf: expected one Interface block, found {len(names)}")
    out = re.sub(r'^([ \t]*Interface[ \t]+)"[^"]*"', rf'\g<1>"{interface}"', text, flags=re.MULTILINE)
    for key, attr in TIMER_KEYS.items():
        value(out, key)
        seconds = getattr(timers, attr)
        if key == "HelloInterval" and hello_interval_s is not None:
            seconds = hello_interval_s
        out = re.sub(rf"^([ \t]*{key}[ \t]+)\S+", rf"\g<1>{olsr_seconds(seconds)}", out, flags=re.MULTILINE)
    return out


def olsr_seconds(seconds: float) -> str:
    """``seconds`` as olsrd's parser takes a time: a decimal with a point (``1.0``,
    ``0.25``; it refuses ``1`` as a syntax error), to the microsecond."""
    text = f"{seconds:.6f}".rstrip("0")
    return text + "0" if text.endswith(".") else text


def with_daemon_config(routing: RoutingTimers, data: Any, source: str, base_dir: Path) -> RoutingTimers:
    """A scenario's ``routing`` (``data``: the scenario as YAML gave it, from file
    ``source`` in ``base_dir``) with the timers, metric and fisheye of the olsrd
    configuration its ``daemon_config`` names, resolved. ConfigError when the file
    cannot be read or used, the daemon is not olsrd, or the scenario also gives one of
    the file's keys."""
    key = "routing.daemon_config"
    if routing.daemon != "olsrd":
        raise ConfigError(source, key, f"reads olsrd configurations, but routing.daemon is {routing.daemon}",
                          "set routing.daemon: olsrd, or remove daemon_config")
    path = (base_dir / routing.daemon_config).resolve()
    try:
        fields = model_fields(path.read_text(encoding="utf-8"))
    except (OSError, OlsrConfError) as exc:
        raise ConfigError(source, key, f"{quote(routing.daemon_config)}: {exc}",
                          "name an olsrd.conf relative to the scenario file") from None
    given = sorted(set(fields) & set(data.get("routing") or {}))
    if given:
        raise ConfigError(source, f"routing.{given[0]}", f"is {path.name}'s (daemon_config)",
                          f"remove it, or change it in {path.name}")
    out = dataclasses.replace(routing, daemon_config=str(path), **fields)
    try:
        out.validate()
    except ConfigError as exc:
        raise ConfigError(source, key, f"{path.name}: {exc.key}: {exc.problem}", exc.fix) from None
    return out
