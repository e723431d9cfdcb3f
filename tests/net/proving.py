"""A receiver put in step with a sender as the transport would do it (tests of the verifier)."""

from __future__ import annotations

from collections import Counter
from typing import Any

from manetd.mission.messages import Beacon
from manetd.mission.role import Role
from manetd.net.beacons import BeaconCodec
from manetd.net.beacons_fresh import Challenge, ChallengeReply
from manetd.net.beacons_verify import BeaconVerifier


def prove(v: BeaconVerifier, codec: BeaconCodec, now: float, src: tuple[Any, ...]) -> None:
    """``codec``'s node's first message to ``v`` is refused (a session not proven live) and
    challenged; the node answers. ``v``'s rejection counts are left as they were."""
    rejected = Counter(v.rejected)
    probe = Beacon(codec.sender, now, 0.0, 0.0, 0.0, 0.0, 0.0, Role.OFF_PATH, False, None, None, None, None)
    assert v.decode(codec.encode(probe), src, now) is None
    assert v.rejected - rejected == Counter({"unknown_session": 1})
    (_, ch), = [x for x in v.take_outbox() if x[0] == codec.sender]
    assert isinstance(ch, Challenge) and ch.to == codec.sender
    assert v.decode(codec.encode(ChallengeReply(codec.sender, ch.sender, ch.nonce)), src, now) is None
    assert v.last_counter(codec.sender) == codec.counter
    v.rejected = rejected
