"""The fast ``__init__`` of the messages built every tick is generated from the fields
(:func:`manetd.mission.messages._fast_init`): a new field needs nothing by hand."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from manetd.mission.messages import _fast_init


def test_a_generated_init_fills_every_field_with_its_keywords_and_defaults() -> None:
    @dataclass(frozen=True, slots=True)
    class Msg:
        sender: str
        time_s: float
        added: int = 7  # a field added later
        tail: tuple[str, ...] = ()

    want = [Msg("a", 1.0), Msg("a", 1.0, 3), Msg(sender="b", time_s=2.0, tail=("x",))]
    _fast_init(Msg)
    got = [Msg("a", 1.0), Msg("a", 1.0, 3), Msg(sender="b", time_s=2.0, tail=("x",))]
    assert got == want and Msg.__init__.__qualname__ == "Msg.__init__"
    with pytest.raises(TypeError):
        Msg("a")  # type: ignore[call-arg]  # a required field is still required
    with pytest.raises(AttributeError):
        got[0].added = 1  # type: ignore[misc]  # still frozen


def test_slots_out_of_field_order_are_refused() -> None:
    @dataclass(frozen=True)
    class NoSlots:
        sender: str

    with pytest.raises(TypeError, match="slots"):
        _fast_init(NoSlots)
