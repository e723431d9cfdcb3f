"""The route's hop count of a telemetry datagram, from the IP TTL it arrived with.

The sender sets the TTL of its datagrams explicitly (``IP_TTL``, or
``IPV6_UNICAST_HOPS`` over IPv6) to :data:`SENT_TTL`, so the figure does not depend
on the agent's system default (``net.ipv4.ip_default_ttl``). Every router on the
way (each relay of the mesh, forwarding by its kernel's routes) takes one off; the
logger reads what is left (``IP_RECVTTL`` / ``IPV6_RECVHOPLIMIT`` ancillary data of
``recvmsg``), so

    hops = SENT_TTL - received TTL + 1

is 1 for a datagram the base heard from the agent itself, 2 through one relay, and
so on (the hops of the route, as ``manetd status`` counts them).

A received TTL of 0 (never delivered by a kernel that follows RFC 1812: a forged or
broken header) or above :data:`SENT_TTL` (a sender that does not set it, e.g. a
system default of 128, or a forgery) gives no hop count: :func:`hop_count` raises
:class:`TtlError` naming the value, and the logger counts it and keeps the packet
without a hop count. No TTL at all (a kernel that gave no ancillary data) is an
unknown hop count, not an error.
"""

from __future__ import annotations

from typing import Final

SENT_TTL: Final = 64
"""The IP TTL (hop limit) the telemetry sender puts on every datagram."""
MAX_TTL: Final = 255
"""The largest value the 8-bit TTL field can hold."""


class TtlError(ValueError):
    """A received TTL that gives no hop count (the message says why)."""


def hop_count(received_ttl: int, sent_ttl: int = SENT_TTL) -> int:
    """Hops of the route a datagram sent with ``sent_ttl`` took to arrive with
    ``received_ttl`` (1 = direct); :class:`TtlError` when it cannot have."""
    if received_ttl <= 0:
        raise TtlError(f"received TTL {received_ttl}: a router never forwards a TTL of 0 "
                       "(a forged or broken IP header)")
    if received_ttl > MAX_TTL:
        raise TtlError(f"received TTL {received_ttl}: above {MAX_TTL}, not an IP TTL")
    if received_ttl > sent_ttl:
        raise TtlError(f"received TTL {received_ttl}: above the {sent_ttl} the telemetry sender "
                       "sets (a sender that does not set it, or a forgery)")
    return sent_ttl - received_ttl + 1
