"""The testbed's mission figures read what the daemons' status really holds."""

from __future__ import annotations

from manetd.mission.brain import Brain
from manetd.mission.params import BrainParams
from manetd.testbed.status_poller import help_requests_made


def test_help_requests_are_read_from_the_brains_status() -> None:
    """``help_requests`` sums each node's requester counter as ``manetd status``
    shows it (the daemon's status embeds ``Brain.snapshot()`` as ``brain``); a key
    that is not there would read 0 for every node."""
    brain = Brain("r1", "robot", "base", "agent", BrainParams(), ())
    assert help_requests_made({"brain": brain.snapshot()}) == 0
    brain.requester.requests_sent = 3
    assert help_requests_made({"brain": brain.snapshot()}) == 3
    assert help_requests_made({}) == 0  # a node not heard from yet
