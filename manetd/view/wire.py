"""The team-state datagram: what each node tells the base for the live team view.

Layout: ``MNVS``, version (1 byte), a msgpack map (the fields of
:class:`TeamState`, short keys), then a 16-byte MAC: HMAC-SHA256, truncated, under
a key derived from the team key (HMAC-SHA256(team key, ``manetd team state``), so
that nothing a beacon says verifies here and the other way round). At most
:data:`MAX_SIZE` bytes. Sent by UDP to the base's roster address, routed hop by hop
by the kernel like the telemetry.

:meth:`TeamStateCodec.decode` raises only :class:`ViewWireError`, whose ``reason``
is one of :data:`REASONS` (the counter of refused datagrams).
"""

from __future__ import annotations

import hashlib
import hmac
import math
from dataclasses import dataclass, field
from typing import Any, Final

import msgpack

from manetd.keys import MAC_BYTES, TruncatedHmac

MAGIC: Final = b"MNVS"
VERSION: Final = 1
MAX_SIZE: Final = 1200
"""Bytes: one datagram, below any mesh MTU."""
MAX_NEIGHBOURS: Final = 32
MAX_COORD_M: Final = 1.0e5
MAX_NAME: Final = 64
KEY_LABEL: Final = b"manetd team state"

NOT_VIEW: Final = "not_team_state"
UNKNOWN_VERSION: Final = "unknown_version"
BAD_SIZE: Final = "bad_size"
BAD_MAC: Final = "bad_mac"
BAD_FIELD: Final = "bad_field"
REASONS: Final = (NOT_VIEW, UNKNOWN_VERSION, BAD_SIZE, BAD_MAC, BAD_FIELD)


class ViewWireError(ValueError):
    """Not a valid team-state datagram; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class TeamState:
    """One node's state for the team view (SI units).

    ``session``: random per daemon start; ``seq``: from 0 in a session; ``send_ns``:
    the sender's wall clock (ns since the epoch); ``links``: per neighbour its name
    and the beacon-measured link quality (0..1, None: not measured yet)."""

    node: str
    kind: str
    session: int
    seq: int
    send_ns: int
    x_m: float
    y_m: float
    theta_rad: float
    role: str | None
    on_path: bool
    predecessor: str | None = None
    successor: str | None = None
    hop_to_base: str | None = None
    links: tuple[tuple[str, float | None], ...] = field(default_factory=tuple)

    def as_dict(self) -> dict[str, Any]:
        return {"node": self.node, "kind": self.kind, "session": self.session, "seq": self.seq,
                "send_ns": self.send_ns, "x_m": self.x_m, "y_m": self.y_m, "theta_rad": self.theta_rad,
                "role": self.role, "on_path": self.on_path, "predecessor": self.predecessor,
                "successor": self.successor, "hop_to_base": self.hop_to_base,
                "links": [{"id": n, "quality": q} for n, q in self.links]}


def view_key(team_key: bytes) -> bytes:
    """The MAC key of team-state datagrams, derived from the team key."""
    return hmac.new(team_key, KEY_LABEL, hashlib.sha256).digest()


def _name(v: Any, key: str, optional: bool = True) -> str | None:
    if v is None and optional:
        return None
    if not isinstance(v, str) or not 0 < len(v) <= MAX_NAME:
        raise ViewWireError(BAD_FIELD, f"{key}: not a name")
    return v


def _real(v: Any, key: str, limit: float = MAX_COORD_M) -> float:
    if type(v) not in (int, float) or not math.isfinite(v) or abs(v) > limit:
        raise ViewWireError(BAD_FIELD, f"{key}: not a finite number within {limit:g}")
    return float(v)


def _int(v: Any, key: str) -> int:
    if type(v) is not int or not 0 <= v < 2**63:
        raise ViewWireError(BAD_FIELD, f"{key}: not a non-negative 63-bit integer")
    return v


class TeamStateCodec:
    """Encodes and verifies team-state datagrams under one team key."""

    def __init__(self, team_key: bytes) -> None:
        self._mac = TruncatedHmac(view_key(team_key))
        self._pack = msgpack.Packer(use_bin_type=True).pack

    def encode(self, s: TeamState) -> bytes:
        body: bytes = self._pack({
            "n": s.node, "k": s.kind, "S": s.session, "q": s.seq, "t": s.send_ns,
            "x": s.x_m, "y": s.y_m, "h": s.theta_rad, "r": s.role, "p": s.on_path,
            "pr": s.predecessor, "su": s.successor, "hb": s.hop_to_base,
            "l": [[n, q] for n, q in s.links[:MAX_NEIGHBOURS]]})
        head = MAGIC + bytes([VERSION]) + body
        data = head + self._mac.mac(head)
        if len(data) > MAX_SIZE:
            raise ValueError(f"team state of {s.node} is {len(data)} bytes, more than {MAX_SIZE}")
        return data

    def decode(self, data: bytes) -> TeamState:
        """The state in ``data``, verified; :class:`ViewWireError` otherwise."""
        if len(data) < len(MAGIC) + 1 + MAC_BYTES or len(data) > MAX_SIZE:
            raise ViewWireError(BAD_SIZE, f"{len(data)} bytes")
        if data[:4] != MAGIC:
            raise ViewWireError(NOT_VIEW, "no MNVS magic")
        if data[4] != VERSION:
            raise ViewWireError(UNKNOWN_VERSION, f"version {data[4]}")
        head, tag = data[:-MAC_BYTES], data[-MAC_BYTES:]
        if not hmac.compare_digest(self._mac.mac(head), tag):
            raise ViewWireError(BAD_MAC, "the MAC does not verify under the team key")
        try:
            m = msgpack.unpackb(head[5:], raw=False, strict_map_key=True, max_array_len=64,
                                max_map_len=32, max_str_len=MAX_NAME, max_bin_len=0)
        except Exception as exc:  # an authenticated but malformed body: a bug or a stolen key
            raise ViewWireError(BAD_FIELD, f"not msgpack: {exc}") from None
        if not isinstance(m, dict):
            raise ViewWireError(BAD_FIELD, "not a map")
        links_raw = m.get("l")
        if not isinstance(links_raw, list) or len(links_raw) > MAX_NEIGHBOURS:
            raise ViewWireError(BAD_FIELD, "l: not a list of at most 32 links")
        links = []
        for item in links_raw:
            if not isinstance(item, list) or len(item) != 2:
                raise ViewWireError(BAD_FIELD, "l: a link is not [name, quality]")
            q = None if item[1] is None else _real(item[1], "l.quality", 1.0)
            links.append((str(_name(item[0], "l.name", optional=False)), q))
        kind = m.get("k")
        if kind not in ("base", "agent", "robot"):
            raise ViewWireError(BAD_FIELD, "k: not base, agent or robot")
        if type(m.get("p")) is not bool:
            raise ViewWireError(BAD_FIELD, "p: not a boolean")
        return TeamState(
            node=str(_name(m.get("n"), "n", optional=False)), kind=kind,
            session=_int(m.get("S"), "S"), seq=_int(m.get("q"), "q"), send_ns=_int(m.get("t"), "t"),
            x_m=_real(m.get("x"), "x"), y_m=_real(m.get("y"), "y"),
            theta_rad=_real(m.get("h"), "h", 100.0), role=_name(m.get("r"), "r"), on_path=m["p"],
            predecessor=_name(m.get("pr"), "pr"), successor=_name(m.get("su"), "su"),
            hop_to_base=_name(m.get("hb"), "hb"), links=tuple(links))
