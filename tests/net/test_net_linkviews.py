"""Parsers of the routing daemons' link views: olsrd jsoninfo ``/links`` (its HTTP
answer, fields as jsoninfo prints them) and babeld's local interface ``dump`` (captured
from babeld 1.12.1 on a veth pair, one direction losing 40 % of frames), nl80211
stations; hostile answers raise or are skipped and counted, never crash."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.mission.linkquality import LinkObservation
from manetd.net.linkviews import (
    MAX_ANSWER_BYTES,
    LinkViewError,
    babeld_answer_complete,
    parse_babeld_dump,
    parse_olsrd_links,
    station_view,
)
from manetd.net.routes import roster_by_address

HERE = Path(__file__).parent / "linkviews"
OLSR_TEAM = roster_by_address({"base": "10.88.0.1", "r1": "10.88.0.2", "r2": "10.88.0.3", "r3": "10.88.0.4"})
BABEL_TEAM = roster_by_address({"a": "10.99.0.1", "b": "10.99.0.2"})


def fixture(name: str) -> bytes:
    return (HERE / name).read_bytes()


def test_olsrd_jsoninfo_links_answer() -> None:
    view = parse_olsrd_links(fixture("olsrd-jsoninfo-links.http"), OLSR_TEAM)
    assert view.links == {
        "base": LinkObservation(lq=1.0, nlq=1.0, etx=1.0),
        "r2": LinkObservation(lq=0.443137, nlq=0.372549, etx=6.058),  # etx_ff's window filling up
        "r3": LinkObservation(lq=0.0, nlq=0.0, etx=math.inf),          # LINK_COST_BROKEN
    }
    assert view.skipped == {"unknown_address": 1}  # 10.88.0.77 is not in the team


def test_olsrd_answer_without_http_header_and_the_cheaper_of_two_links() -> None:
    doc = json.loads(fixture("olsrd-jsoninfo-links.http").split(b"\r\n\r\n", 1)[1])
    second = dict(doc["links"][1], linkCost=2.5, linkQuality=0.8, neighborLinkQuality=0.5, ifName="wlan1")
    doc["links"].append(second)
    view = parse_olsrd_links(json.dumps(doc).encode(), OLSR_TEAM)
    assert view.links["r2"] == LinkObservation(lq=0.8, nlq=0.5, etx=2.5)


@pytest.mark.parametrize(("answer", "problem"), [
    (b"", "not JSON"),
    (b"HTTP/1.1 404 Not Found\r\n\r\n", "not 200"),
    (b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\n", "blank line"),
    (b"[1, 2]", "JSON object"),
    (b'{"pid": 5}', "'links'"),
    (b'{"links": {"remoteIP": "10.88.0.1"}}', "'links'"),
    (b"\xff\xfe{}", "not JSON"),
    (b"[" * 100_000 + b"]" * 100_000, "not JSON"),
    (b" " * (MAX_ANSWER_BYTES + 1), "more than"),
])
def test_olsrd_answers_that_are_not_jsoninfo_raise_with_the_reason(answer: bytes, problem: str) -> None:
    with pytest.raises(LinkViewError, match=problem):
        parse_olsrd_links(answer, OLSR_TEAM)


def test_olsrd_hostile_entries_are_skipped_and_counted_and_good_ones_kept() -> None:
    good = {"remoteIP": "10.88.0.1", "linkQuality": 0.9, "neighborLinkQuality": 0.8, "linkCost": 1.389}
    bad_figures = [dict(good, linkQuality=1.5), dict(good, neighborLinkQuality=-0.1),
                   dict(good, linkCost=0.5), dict(good, linkQuality="0.9"), dict(good, linkQuality=True),
                   dict(good, linkCost=[1])]
    hostile = [*bad_figures, 7, "x", None, [good], dict(good, remoteIP="not an address"),
               dict(good, remoteIP=None), dict(good, remoteIP="10.88.0.200")]
    answer = json.dumps({"links": [*hostile, dict(good, remoteIP="10.88.0.3")]}).encode()
    view = parse_olsrd_links(answer, OLSR_TEAM)
    assert view.links == {"r2": LinkObservation(lq=0.9, nlq=0.8, etx=1.389)}
    assert view.skipped == {"bad_figures": 6, "not_an_object": 4, "unknown_address": 3}
    nan = answer.replace(b"1.389", b"NaN")  # jsoninfo prints NaN as 0.0; anyone else: not JSON
    with pytest.raises(LinkViewError, match="not JSON"):
        parse_olsrd_links(nan, OLSR_TEAM)


def test_babeld_dump_of_a_lossy_link_from_both_ends() -> None:
    """a's frames to b lose 40 %: b receives a's hellos badly (rxcost 346 > 256), a
    learns it from b's IHU (txcost 279, smoothed); both see cost = ETX x 256."""
    a = parse_babeld_dump(fixture("babeld-1.12.1-a-lossy.dump").decode(), BABEL_TEAM)
    b = parse_babeld_dump(fixture("babeld-1.12.1-b-lossy.dump").decode(), BABEL_TEAM)
    assert a.links == {"b": LinkObservation(rxcost=256, txcost=279, cost=279)}
    assert b.links == {"a": LinkObservation(rxcost=346, txcost=256, cost=346)}
    assert not a.skipped and not b.skipped
    clean = parse_babeld_dump(fixture("babeld-1.12.1-a.dump").decode(), BABEL_TEAM)
    assert clean.links == {"b": LinkObservation(rxcost=256, txcost=256, cost=256)}


def test_babeld_neighbour_without_its_own_route_is_named_by_its_address_or_skipped() -> None:
    text = fixture("babeld-1.12.1-a-lossy.dump").decode()
    no_route = "\n".join(ln for ln in text.split("\n") if not ln.startswith("add route"))
    assert parse_babeld_dump(no_route, BABEL_TEAM).skipped == {"unknown_address": 1}
    by_ll = roster_by_address({"b": "fe80::689c:3cff:fe9c:f6a5"})  # an IPv6 roster of link-locals
    assert parse_babeld_dump(no_route, by_ll).links == {
        "b": LinkObservation(rxcost=256, txcost=279, cost=279)}


def test_babeld_hostile_lines_are_skipped_and_counted() -> None:
    text = fixture("babeld-1.12.1-a-lossy.dump").decode()
    neighbour = next(ln for ln in text.split("\n") if ln.startswith("add neighbour"))
    bad = [neighbour.replace("rxcost 256", "rxcost 70000"), neighbour.replace("rxcost 256", "rxcost -1"),
           neighbour.replace("rxcost 256", "rxcost 0x10"), neighbour.replace("rxcost 256", "rxcost nan"),
           neighbour.replace(" cost 279", ""), neighbour.replace("address fe80", "address zz80"),
           neighbour + " dangling", "add neighbour", "add route 1 prefix 10.99.0.9/33 refmetric 0 via x"]
    view = parse_babeld_dump(text + "\n".join(bad) + "\n", BABEL_TEAM)
    assert view.links == {"b": LinkObservation(rxcost=256, txcost=279, cost=279)}
    assert view.skipped == {"bad_line": len(bad) - 1}  # "add neighbour" alone is too short to be one
    with pytest.raises(LinkViewError, match="not babeld"):
        parse_babeld_dump("HTTP/1.1 200 OK\r\n\r\n{}", BABEL_TEAM)
    with pytest.raises(LinkViewError, match="more than"):
        parse_babeld_dump("add " * MAX_ANSWER_BYTES, BABEL_TEAM)


def test_babeld_answer_ends_with_its_status_line() -> None:
    dump = fixture("babeld-1.12.1-a.dump").decode()
    greeting, rest = dump.split("ok\n", 1)
    assert babeld_answer_complete(greeting + "ok\n") and babeld_answer_complete(dump)
    assert not babeld_answer_complete(dump[:-1]) and not babeld_answer_complete(rest[:40])
    assert babeld_answer_complete("bad\n") and babeld_answer_complete("no such command\n")


def test_station_signal_levels_through_the_neighbour_table() -> None:
    arp = {"AA:BB:CC:00:00:01": "10.88.0.1", "aa:bb:cc:00:00:03": "10.88.0.3"}
    stations = [("aa:bb:cc:00:00:01", -61), ("aa:bb:cc:00:00:03", -200), ("aa:bb:cc:00:00:09", -50),
                ("AA:BB:CC:00:00:03", "-70"), ("aa:bb:cc:00:00:03", -83.0)]
    view = station_view(stations, arp, OLSR_TEAM)
    assert view.links == {"base": LinkObservation(signal_dbm=-61.0), "r2": LinkObservation(signal_dbm=-83.0)}
    assert view.skipped == {"unknown_station": 1, "bad_figures": 2}


def test_views_merge_per_node_daemon_first() -> None:
    olsr = parse_olsrd_links(fixture("olsrd-jsoninfo-links.http"), OLSR_TEAM)
    radio = station_view([("aa:bb:cc:00:00:01", -61)], {"aa:bb:cc:00:00:01": "10.88.0.1"}, OLSR_TEAM)
    both = olsr.merged(radio)
    assert both.links["base"] == LinkObservation(lq=1.0, nlq=1.0, etx=1.0, signal_dbm=-61.0)
    assert both.links["r2"] == olsr.links["r2"] and both.skipped == {"unknown_address": 1}


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400) | st.text(max_size=400).map(str.encode))
def test_any_bytes_give_a_view_or_a_link_view_error(data: bytes) -> None:
    for parse in (lambda: parse_olsrd_links(data, OLSR_TEAM),
                  lambda: parse_babeld_dump(data.decode("utf-8", "replace"), BABEL_TEAM)):
        try:
            view = parse()
        except LinkViewError:
            continue
        assert all(isinstance(o, LinkObservation) for o in view.links.values())
