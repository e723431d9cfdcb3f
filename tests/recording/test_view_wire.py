"""Team-state datagrams (``manetd.view.wire``) and the base's table of them: what
an outsider or a broken sender can do is refused and counted, never raised."""

from __future__ import annotations

import os

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from manetd.keys import TruncatedHmac
from manetd.view.table import TeamTable
from manetd.view.wire import MAGIC, REASONS, VERSION, TeamState, TeamStateCodec, ViewWireError, view_key

KEY = bytes(range(32))
STATE = TeamState("r1", "robot", 7, 3, 1_800_000_000_000_000_000, 12.5, -1.5, 0.3, "on_path", True,
                  "base", "agent", "base", (("base", 0.9), ("agent", None)))


def test_round_trip() -> None:
    c = TeamStateCodec(KEY)
    assert c.decode(c.encode(STATE)) == STATE


@given(st.integers(0, 200), st.integers(1, 255))
@settings(max_examples=200, deadline=None)
def test_any_changed_byte_is_refused_by_reason(pos: int, flip: int) -> None:
    c = TeamStateCodec(KEY)
    data = bytearray(c.encode(STATE))
    data[pos % len(data)] ^= flip
    with pytest.raises(ViewWireError) as err:
        c.decode(bytes(data))
    assert err.value.reason in REASONS


def test_other_keys_truncations_and_junk_are_refused() -> None:
    data = TeamStateCodec(os.urandom(32)).encode(STATE)
    c = TeamStateCodec(KEY)
    with pytest.raises(ViewWireError, match="bad_mac"):
        c.decode(data)
    for cut in (0, 5, 20, len(data) - 1):
        with pytest.raises(ViewWireError):
            c.decode(data[:cut])
    with pytest.raises(ViewWireError, match="bad_size"):
        c.decode(bytes(5000))
    with pytest.raises(ViewWireError, match="not_team_state"):
        c.decode(b"\x9e" + bytes(60))  # a beacon's first byte


def _signed(body: object) -> bytes:
    head = MAGIC + bytes([VERSION]) + msgpack.packb(body, use_bin_type=True)
    return head + TruncatedHmac(view_key(KEY)).mac(head)


@pytest.mark.parametrize("change", [
    {"x": float("nan")}, {"x": 1e9}, {"q": -1}, {"q": 2**63}, {"n": ""}, {"n": "x" * 100},
    {"k": "drone"}, {"p": 1}, {"l": [["a", 2.0]]}, {"l": [["a"]]}, {"l": [["a", 0.5]] * 40},
    {"S": "s"}, {"t": 1.5},
])
def test_authenticated_but_malformed_fields_are_refused(change: dict[str, object]) -> None:
    body = {"n": "r1", "k": "robot", "S": 1, "q": 1, "t": 1, "x": 0.0, "y": 0.0, "h": 0.0, "r": None,
            "p": False, "pr": None, "su": None, "hb": None, "l": []}
    c = TeamStateCodec(KEY)
    assert c.decode(_signed(body)).node == "r1"
    with pytest.raises(ViewWireError, match="bad_field"):
        c.decode(_signed({**body, **change}))


def test_the_table_takes_news_from_the_roster_address_only() -> None:
    t = TeamTable({"r1": "10.0.0.11", "base": "10.0.0.1"})
    s = STATE
    assert t.offer(s, "10.0.0.11", 1.0)
    assert not t.offer(s, "10.0.0.11", 1.1)  # a copy
    older = TeamState(**{**s.__dict__, "seq": s.seq - 1})
    assert not t.offer(older, "10.0.0.11", 1.2)
    assert not t.offer(TeamState(**{**s.__dict__, "seq": 9}), "10.0.0.99", 1.3)  # another address
    assert not t.offer(TeamState(**{**s.__dict__, "node": "ghost"}), "10.0.0.11", 1.4)
    # a restarted daemon: a new session with a later send time is taken, a recorded
    # datagram of an older session is not
    restarted = TeamState(**{**s.__dict__, "session": 8, "seq": 0, "send_ns": s.send_ns + 10**9})
    assert t.offer(restarted, "10.0.0.11", 2.0)
    assert not t.offer(TeamState(**{**s.__dict__, "seq": 99}), "10.0.0.11", 2.1)
    assert t.refused == {"replay": 3, "wrong_source": 1, "unknown_node": 1}
    v = t.view(3.0)
    assert v["nodes"]["r1"]["session"] == 8 and v["nodes"]["r1"]["age_s"] == 1.0 and v["accepted"] == 2
