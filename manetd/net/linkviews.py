"""What the routing daemon and the radio say of each link (sans-IO parsers).

Each parser turns one answer into a :class:`LinkView`: a
:class:`manetd.mission.linkquality.LinkObservation` per team member (addresses mapped
through the roster, ``manetd.net.routes.roster_by_address``) and the entries it left
out, counted by reason. An answer that is not the format at all raises
:class:`LinkViewError` naming what was wrong; a bad entry inside a good answer is
skipped and counted, the others kept.

- olsrd, jsoninfo plugin, ``GET /links`` (:func:`parse_olsrd_links`): a JSON object
  whose ``links`` array has, per link, ``remoteIP``, ``linkQuality`` (LQ: what we
  receive of its hellos), ``neighborLinkQuality`` (NLQ) and ``linkCost`` (ETX; olsrd
  writes ``LINK_COST_BROKEN``, 2^22, for a broken link). The answer may carry its HTTP
  header (jsoninfo sends one unless ``httpheaders`` is off).
- babeld, local interface (``-g PORT`` or ``local-path``), ``dump``
  (:func:`parse_babeld_dump`): lines ``add neighbour ID address ADDR if IFNAME reach
  HHHH ureach HHHH rxcost N txcost N [rtt S rttcost N] cost N`` and ``add route ID
  prefix P from P installed yes|no id EUI metric N refmetric N via ADDR if IFNAME``.
  A neighbour is named by its link-local address; the route it announces itself
  (``refmetric 0``: every node announces its own /32 or /128) says whose it is.
- nl80211 station info (:func:`station_view`): per station its MAC and signal level
  (dBm), mapped to a node through the kernel's neighbour table (IP -> MAC).
"""

from __future__ import annotations

import ipaddress
import json
import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from manetd.mission.linkquality import LinkObservation
from manetd.mission.messages import NodeId
from manetd.net.routes import normalize_address

MAX_ANSWER_BYTES = 1 << 20
"""Longest answer a parser reads (bytes): a mesh of a few hundred links fits well."""
OLSR_LINK_COST_BROKEN = float(1 << 22)
"""olsrd's ``linkCost`` of a broken link (``LINK_COST_BROKEN``, lq_plugin.h)."""


class LinkViewError(ValueError):
    """An answer that is not the expected format; ``str()`` says what was wrong."""


@dataclass
class LinkView:
    """Observations by node, and the entries left out by reason."""

    links: dict[NodeId, LinkObservation] = field(default_factory=dict)
    skipped: Counter[str] = field(default_factory=Counter)

    def merged(self, other: LinkView) -> LinkView:
        """Both views: per node, this one's figures first, ``other``'s where it has none."""
        links = dict(self.links)
        for node, obs in other.links.items():
            mine = links.get(node)
            links[node] = obs if mine is None else mine.merged(obs)
        return LinkView(links, self.skipped + other.skipped)


def _node(addr: Any, by_address: Mapping[str, NodeId]) -> NodeId | None:
    if type(addr) is not str:
        return None
    try:
        return by_address.get(normalize_address(addr))
    except ValueError:
        return None


def _check_size(data: bytes | str) -> None:
    if len(data) > MAX_ANSWER_BYTES:
        raise LinkViewError(f"answer of {len(data)} bytes, more than {MAX_ANSWER_BYTES}")


# --- olsrd jsoninfo ------------------------------------------------------------------------------


def parse_olsrd_links(data: bytes, by_address: Mapping[str, NodeId]) -> LinkView:
    """jsoninfo's answer to ``/links`` (with or without its HTTP header) as a view.

    Skipped, by reason: ``not_an_object`` (an entry that is not a JSON object),
    ``unknown_address`` (``remoteIP`` of no team member), ``bad_figures`` (LQ or NLQ
    not a number in [0, 1], a cost not a number >= 1). Of two links to one node (two
    interfaces) the cheaper is kept.
    """
    _check_size(data)
    if data.startswith(b"HTTP/"):
        head, sep, body = data.partition(b"\r\n\r\n")
        if not sep:
            raise LinkViewError("HTTP answer without the blank line that ends its header")
        status = head.split(b"\r\n", 1)[0].split(b" ")
        if len(status) < 2 or status[1] != b"200":
            raise LinkViewError(f"HTTP status {head[:40]!r}, not 200")
        data = body
    try:
        doc = json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise LinkViewError(f"not JSON: {str(exc)[:80]}") from None
    if type(doc) is not dict:
        raise LinkViewError(f"expected a JSON object, got {type(doc).__name__}")
    links = doc.get("links")
    if type(links) is not list:
        raise LinkViewError("no 'links' array in the answer")
    view = LinkView()
    for entry in links:
        if type(entry) is not dict:
            view.skipped["not_an_object"] += 1
            continue
        node = _node(entry.get("remoteIP"), by_address)
        if node is None:
            view.skipped["unknown_address"] += 1
            continue
        try:
            cost = _number(entry.get("linkCost"))
            if cost is not None and cost >= OLSR_LINK_COST_BROKEN:
                cost = math.inf
            obs = LinkObservation(lq=_number(entry.get("linkQuality")),
                                  nlq=_number(entry.get("neighborLinkQuality")), etx=cost)
        except ValueError:
            view.skipped["bad_figures"] += 1
            continue
        old = view.links.get(node)
        if old is None or (obs.etx or math.inf) < (old.etx or math.inf):
            view.links[node] = obs
    return view


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not a JSON number")


def _number(v: Any) -> float | None:
    """``v`` as a float if it is a JSON number, None if absent; else ValueError."""
    if v is None:
        return None
    if type(v) not in (int, float):
        raise ValueError(f"not a number: {v!r:.20}")
    return float(v)


def olsr_observation(lq: float, nlq: float) -> LinkObservation:
    """An olsrd link entry's figures from its LQ and NLQ (0..1): the etx_ff cost
    ``1 / (LQ * NLQ)``, infinite when either is 0 (the simulator's routing model, which
    has no jsoninfo to ask)."""
    product = lq * nlq
    return LinkObservation(lq=lq, nlq=nlq, etx=1.0 / product if product > 0.0 else math.inf)


# --- babeld local interface ----------------------------------------------------------------------


def babeld_answer_complete(text: str) -> bool:
    """True once ``text`` (what the local socket sent since the command) ends in the
    line ``ok``, ``no ...`` or ``bad`` that closes every answer."""
    if not text.endswith("\n"):
        return False
    last = text[:-1].rsplit("\n", 1)[-1]
    return last == "ok" or last == "bad" or last.startswith("no")


def _pairs(words: list[str]) -> dict[str, str]:
    """``key value`` pairs of a babeld line after its kind, object and id."""
    if len(words) % 2:
        raise ValueError("odd number of words")
    return dict(zip(words[0::2], words[1::2], strict=True))


def _cost(v: str | None) -> int | None:
    if v is None:
        return None
    n = int(v, 10)
    if not 0 <= n <= 0xFFFF:
        raise ValueError(f"cost {n} out of range")
    return n


def parse_babeld_dump(text: str, by_address: Mapping[str, NodeId]) -> LinkView:
    """The lines babeld's local interface prints for ``dump`` (its greeting may come
    first) as a view. Lines of other kinds (interface, xroute, ``ok``...) are ignored.

    Skipped, by reason: ``bad_line`` (a neighbour or route line that does not parse,
    or a cost beyond 0..65535), ``unknown_address`` (a neighbour whose own route
    names no team member, and whose address is none either).
    """
    _check_size(text)
    if not text.startswith(("BABEL", "add ", "change ", "flush ", "ok", "version", "host", "my-id")) \
            and text.strip():
        raise LinkViewError(f"not babeld's local interface: starts with {text[:30]!r}")
    neighbours: dict[str, LinkObservation] = {}
    owner: dict[str, str] = {}  # neighbour address -> address of the prefix it announces itself
    view = LinkView()
    for line in text.split("\n"):
        words = line.split()
        if len(words) < 3 or words[0] not in ("add", "change") or words[1] not in ("neighbour", "route"):
            continue
        try:
            kv = _pairs(words[3:])
            if words[1] == "neighbour":
                neighbours[normalize_address(kv["address"])] = LinkObservation(
                    rxcost=_cost(kv["rxcost"]), txcost=_cost(kv["txcost"]), cost=_cost(kv["cost"]))
            else:
                net = ipaddress.ip_network(kv["prefix"], strict=False)
                via = normalize_address(kv["via"])
                if kv["installed"] not in ("yes", "no"):
                    raise ValueError("installed is neither yes nor no")
                if int(kv["refmetric"], 10) == 0 and net.num_addresses == 1:
                    owner[via] = str(net.network_address)
        except (KeyError, ValueError):
            view.skipped["bad_line"] += 1
    for address, obs in neighbours.items():
        node = by_address.get(owner.get(address, address))
        if node is None:
            view.skipped["unknown_address"] += 1
            continue
        view.links[node] = obs
    return view


# --- nl80211 stations ----------------------------------------------------------------------------


def station_view(stations: Iterable[tuple[str, Any]], address_by_mac: Mapping[str, str],
                 by_address: Mapping[str, NodeId]) -> LinkView:
    """Stations as (MAC, signal dBm) and the kernel's neighbour table (MAC -> IP) as a
    view of signal levels. Skipped: ``unknown_station`` (a MAC no team member's address
    resolves to), ``bad_figures`` (a signal that is not a level in [-150, 30] dBm)."""
    macs = {m.lower(): a for m, a in address_by_mac.items()}
    view = LinkView()
    for mac, signal in stations:
        node = _node(macs.get(str(mac).lower()), by_address)
        if node is None:
            view.skipped["unknown_station"] += 1
            continue
        try:
            view.links[node] = LinkObservation(signal_dbm=_number(signal))
        except ValueError:
            view.skipped["bad_figures"] += 1
    return view
