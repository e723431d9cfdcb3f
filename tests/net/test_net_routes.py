"""Routing view on the route shapes babeld and olsrd write (sans-IO)."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.net.routes import (
    AF_INET,
    AF_INET6,
    RTM_DELROUTE,
    RTM_NEWROUTE,
    RTN_BLACKHOLE,
    RouteEntry,
    RouteEvent,
    RouteFilter,
    RouteTable,
    entry_from_netlink,
    event_from_netlink,
    route_view,
)
from manetd.testing.routeshapes import babeld_route, babeld_unreachable, connected_route, olsrd_route

ROSTER4 = {"10.0.0.1": "base", "10.0.0.2": "r1", "10.0.0.3": "r2", "10.0.0.4": "r3", "10.0.0.9": "agent"}
ROSTER6 = {"fd00::1": "base", "fd00::2": "r1", "fd00::3": "r2", "fd00::4": "r3", "fd00::9": "agent"}
BABEL = RouteFilter(table=254, protocol=42)


def test_babeld_chain_one_hop_first_hops_and_unreachable_ignored() -> None:
    # r1's table: base and r2 one hop away, agent via r2, r3 unreachable (infinite metric)
    entries = [
        connected_route("10.0.0.0/24"),
        babeld_route("10.0.0.1", "10.0.0.1"),
        babeld_route("10.0.0.3", "10.0.0.3"),
        babeld_route("10.0.0.9", "10.0.0.3"),
        babeld_unreachable("10.0.0.4"),
    ]
    view = route_view(entries, ROSTER4, BABEL, self_id="r1")
    assert view.next_hop == {"base": "base", "r2": "r2", "agent": "r2"}
    assert view.neighbours == {"base", "r2"}
    assert view.reachable == {"base", "r2", "agent"}
    assert view.first_hop("agent") == "r2"
    assert view.first_hop("r3") is None


def test_babeld_ipv6_routes() -> None:
    entries = [babeld_route("fd00::1", "fd00::1"), babeld_route("fd00::9", "fd00::1"),
               babeld_unreachable("fd00::3")]
    view = route_view(entries, ROSTER6, BABEL)
    assert view.next_hop == {"base": "base", "agent": "base"}


def test_olsrd_routes_with_configured_rtproto_flat_metric_and_onlink() -> None:
    entries = [olsrd_route("10.0.0.2", "10.0.0.2", rt_proto=100),
               olsrd_route("10.0.0.9", "10.0.0.2", rt_proto=100),
               olsrd_route("10.0.0.3", "10.0.0.3", rt_proto=3),  # another daemon's (boot) route
               babeld_route("10.0.0.4", "10.0.0.4")]
    assert all(e.priority == 2 and e.onlink for e in entries[:3])  # 2-hop routes onlink too (real olsrd)
    view = route_view(entries, ROSTER4, RouteFilter(table=254, protocol=100))
    assert view.next_hop == {"r1": "r1", "agent": "r1"}
    # protocol None keeps every protocol's routes
    assert route_view(entries, ROSTER4, RouteFilter(protocol=None)).reachable == {"r1", "agent", "r2", "r3"}


def test_onlink_host_route_without_gateway_is_one_hop() -> None:
    e = dataclasses.replace(babeld_route("10.0.0.2", "10.0.0.2"), gateway=None, onlink=True)
    assert route_view([e], ROSTER4, BABEL).next_hop == {"r1": "r1"}


def test_table_prefix_type_and_unknown_addresses_filter() -> None:
    good = babeld_route("10.0.0.2", "10.0.0.2")
    entries = [
        babeld_route("10.0.0.3", "10.0.0.3", table=100),                   # other table
        dataclasses.replace(good, dst="10.0.0.0", dst_len=24),             # subnet, not host route
        dataclasses.replace(babeld_route("10.0.0.4", "10.0.0.4"), type=RTN_BLACKHOLE),
        babeld_route("10.0.0.9", "10.0.0.77"),                             # gateway not in roster
        babeld_route("10.0.0.55", "10.0.0.2"),                             # destination not in roster
        good,
    ]
    assert route_view(entries, ROSTER4, BABEL).next_hop == {"r1": "r1"}
    assert route_view(entries, ROSTER4, RouteFilter(table=100)).next_hop == {"r2": "r2"}


def test_two_address_families_to_one_node_prefer_lower_metric_then_ipv4() -> None:
    roster = {**ROSTER4, **ROSTER6}
    v4 = babeld_route("10.0.0.9", "10.0.0.3")          # metric 0 (None)
    v6 = babeld_route("fd00::9", "fd00::2")            # metric 1024
    assert route_view([v6, v4], roster, BABEL).next_hop == {"agent": "r2"}
    v4_worse = dataclasses.replace(v4, priority=2000)
    assert route_view([v4_worse, v6], roster, BABEL).next_hop == {"agent": "r1"}
    same = dataclasses.replace(v6, priority=None)
    assert route_view([same, v4], roster, BABEL).next_hop == {"agent": "r2"}


def test_route_table_follows_events_and_reset_drops_stale_routes() -> None:
    t = RouteTable(ROSTER4, BABEL, self_id="r1")
    t.reset([babeld_route("10.0.0.1", "10.0.0.1"), babeld_route("10.0.0.9", "10.0.0.1")])
    assert t.view().next_hop == {"base": "base", "agent": "base"}
    # babeld switches the agent's route to r2 (route replace: same key)
    assert t.apply(RouteEvent(RTM_NEWROUTE, babeld_route("10.0.0.9", "10.0.0.3")))
    assert t.view().next_hop == {"base": "base", "agent": "r2"}
    assert not t.apply(RouteEvent(RTM_NEWROUTE, babeld_route("10.0.0.9", "10.0.0.3")))  # no change
    # the route goes unreachable in place (replace to type unreachable)
    assert t.apply(RouteEvent(RTM_NEWROUTE, babeld_unreachable("10.0.0.9")))
    assert t.view().next_hop == {"base": "base"}
    assert t.apply(RouteEvent(RTM_DELROUTE, babeld_route("10.0.0.1", "10.0.0.1")))
    assert t.view().next_hop == {}
    assert not t.apply(RouteEvent(RTM_DELROUTE, babeld_route("10.0.0.1", "10.0.0.1")))
    # irrelevant routes are not stored (bounded by the roster)
    assert not t.apply(RouteEvent(RTM_NEWROUTE, babeld_route("10.9.9.9", "10.0.0.1")))
    t.apply(RouteEvent(RTM_NEWROUTE, babeld_route("10.0.0.3", "10.0.0.3")))
    t.reset([babeld_route("10.0.0.4", "10.0.0.4")])
    assert t.view().next_hop == {"r3": "r3"}
    assert len(t.entries()) == 1


def _rtmsg(**over: Any) -> dict[str, Any]:
    msg: dict[str, Any] = {"family": AF_INET, "dst_len": 32, "table": 254, "proto": 42, "type": 1,
                           "flags": 0, "header": {"type": RTM_NEWROUTE},
                           "attrs": [("RTA_DST", "10.0.0.2"), ("RTA_GATEWAY", "10.0.0.2"), ("RTA_OIF", 3)]}
    msg.update(over)
    return msg


def test_entry_from_netlink_message_shapes() -> None:
    e = entry_from_netlink(_rtmsg())
    assert e == RouteEntry("10.0.0.2", 32, "10.0.0.2", 3, 254, 42, 1, AF_INET, None, False)
    big_table = entry_from_netlink(_rtmsg(table=252, attrs=[("RTA_DST", "10.0.0.2"), ("RTA_TABLE", 1000)]))
    assert big_table is not None and big_table.table == 1000 and big_table.gateway is None
    v6 = entry_from_netlink(_rtmsg(family=AF_INET6, dst_len=128, flags=4,
                                   attrs=[("RTA_DST", "FD00:0::2"), ("RTA_GATEWAY", "fe80::1%v0"),
                                          ("RTA_PRIORITY", 1024)]))
    assert v6 is not None
    assert (v6.dst, v6.gateway, v6.priority, v6.onlink) == ("fd00::2", "fe80::1", 1024, True)
    via = entry_from_netlink(_rtmsg(attrs=[("RTA_DST", "10.0.0.2"), ("RTA_VIA", {"addr": "fe80::2"})]))
    assert via is not None and via.gateway == "fe80::2"
    default = entry_from_netlink(_rtmsg(dst_len=0, attrs=[("RTA_GATEWAY", "10.0.0.1")]))
    assert default is not None and default.dst == "0.0.0.0"
    ev = event_from_netlink(_rtmsg(header={"type": RTM_DELROUTE}))
    assert ev is not None and ev.op == RTM_DELROUTE
    assert event_from_netlink(_rtmsg(header={"type": 16})) is None  # RTM_NEWLINK


def test_entry_from_netlink_rejects_malformed_messages() -> None:
    bad = [
        _rtmsg(family=7),                                          # not IP
        _rtmsg(dst_len=33),
        _rtmsg(dst_len="32"),
        _rtmsg(proto=True),
        _rtmsg(type=-1),
        _rtmsg(attrs=[("RTA_DST", "not-an-address")]),
        _rtmsg(attrs=[("RTA_DST", "fd00::2")]),                    # v6 address in a v4 message
        _rtmsg(attrs=[("RTA_DST", "10.0.0.2"), ("RTA_OIF", "eth0")]),
        {"family": AF_INET},                                       # fields missing
        None, 42, "route",
    ]
    for msg in bad:
        assert entry_from_netlink(msg) is None, msg
        assert event_from_netlink(msg) is None


_values = st.one_of(st.none(), st.integers(-(2**40), 2**40), st.text(max_size=8), st.booleans(),
                    st.sampled_from(["10.0.0.2", "fd00::2", "::", "0.0.0.0"]), st.binary(max_size=4))


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(["family", "dst_len", "table", "proto", "type", "flags", "header"]),
                       _values),
       st.lists(st.tuples(st.sampled_from(["RTA_DST", "RTA_GATEWAY", "RTA_OIF", "RTA_TABLE", "RTA_PRIORITY",
                                           "RTA_VIA", "RTA_MULTIPATH"]), _values), max_size=5))
def test_entry_from_netlink_never_raises(fields: dict[str, Any], attrs: list[tuple[str, Any]]) -> None:
    msg = {**fields, "attrs": attrs}
    e = entry_from_netlink(msg)
    if e is not None:  # whatever it accepted is a well-formed entry
        assert e.family in (AF_INET, AF_INET6) and 0 <= e.dst_len <= 128
    event_from_netlink(msg)


_addr = st.sampled_from([*sorted(ROSTER4), "10.0.0.77"])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.booleans(), _addr, _addr, st.sampled_from([None, 0, 2, 1024])), max_size=20),
       st.randoms())
def test_incremental_table_matches_a_fresh_view_of_the_final_routes(
        ops: list[tuple[bool, str, str, int | None]], rnd: Any) -> None:
    t = RouteTable(ROSTER4, BABEL)
    final: dict[Any, RouteEntry] = {}
    for add, dst, gw, prio in ops:
        e = dataclasses.replace(babeld_route(dst, gw), priority=prio)
        t.apply(RouteEvent(RTM_NEWROUTE if add else RTM_DELROUTE, e))
        if add:
            final[e.key] = e
        else:
            final.pop(e.key, None)
    entries = list(final.values())
    rnd.shuffle(entries)  # the view does not depend on the order of a dump
    assert t.view() == route_view(entries, ROSTER4, BABEL)


def test_roster_by_address_accepts_several_addresses_per_node() -> None:
    from manetd.net.routes import roster_by_address

    roster = roster_by_address({"base": "10.0.0.1", "r1": ["10.0.0.2", "10.0.1.2", "FE80::2%wlan0"]})
    assert roster == {"10.0.0.1": "base", "10.0.0.2": "r1", "10.0.1.2": "r1", "fe80::2": "r1"}
    # a loopback-announced node: babeld's next hop is its interface address, still one hop
    entries = [babeld_route("10.0.0.2", "10.0.1.2"), babeld_route("10.0.0.1", "10.0.1.2")]
    view = route_view(entries, roster, BABEL)
    assert view.next_hop == {"r1": "r1", "base": "r1"} and view.neighbours == {"r1"}
    bad: list[tuple[dict[str, Any], str]] = [({"r1": "10.0.0.300"}, "'r1'"),
                                             ({"a": "10.0.0.1", "b": ["10.0.0.1"]}, "both 'a' and 'b'")]
    for team, match in bad:
        with pytest.raises(ValueError, match=match):
            roster_by_address(team)
