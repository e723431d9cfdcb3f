"""Wire form of each message field, and the message schemas built from the message
dataclasses (sans-IO): what :class:`~manetd.net.beacons.BeaconCodec` writes and
:class:`~manetd.net.beacons_verify.BeaconVerifier` checks.

Wire format (version 4, :data:`WIRE_VERSION`)::

    datagram = body || mac
    body     = msgpack array [version, tag, counter, field_1, ..., field_n]
    mac      = HMAC-SHA256(team_key, body)[:16]          (128 bits kept)

- ``version`` is 4 (3 counted from the sender's wall clock in microseconds, 2 sent
  every string in full and speeds as float32, 1 had no beacon counter and link
  report); ``tag`` the message type (``manetd.mission.messages.MESSAGE_TYPES``, and
  the freshness messages of :data:`manetd.net.beacons_fresh.CONTROL_TYPES`);
  ``counter`` (uint64) is ``session << 32 | count``: a random session per sender
  start, and the milliseconds of the sender's monotonic clock since (+1 at least
  per message: it counts messages and tells when each was sent); fields
  follow the message dataclass in declaration order (``sender`` first).
- Generic over the dataclasses: each field's annotation gives its check.
  ``float`` fields whose name ends in ``_m``, ``_rad``, ``_mps`` or ``_radps`` go on
  the wire as float32 (resolution 61 um at 1 km, 0.24 urad at pi: far below what the
  robots measure); every other float (times ``*_s``: the sender's clock may read
  1e9 s) as float64; an ``Annotated[float, FixedPoint(per_unit, limit)]`` (the
  beacon's speeds: mm/s) as the integer ``round(value * per_unit)``, within
  ``limit``. Floats must be finite. ``int`` must fit int64, and the range of
  an ``Annotated[int, IntRange(lo, hi)]`` (``Beacon.seq``, each ``Beacon.lq_rx``
  figure); ``str`` at most :data:`MAX_STR_CHARS` characters; ``Role`` (any
  ``IntEnum``) by value; ``X | None``; ``tuple[X, ...]`` at most
  :data:`MAX_TUPLE_ITEMS` items. Then the message's check across its fields, if it
  has one (``manetd.mission.messages.MESSAGE_CHECKS``: a beacon's link report has as
  many figures as names); the sender runs the same checks before it signs.
- Names: a string the message already carried (a tuple item too) goes as a positive
  fixint, the index of its first appearance among the message's non-empty strings
  (``sender`` is 0; the first :data:`MAX_STRING_REFS`): a beacon names its
  predecessor and first hops, and reports on the same neighbours, once each. A
  reference to a string not yet read is a ``bad_field``.
- A Beacon is 74 to 78 bytes on the wire with short node names (``r2``, its
  predecessor and successor ``r1``/``r3``) and no link report; each new name costs
  its length + 1 byte, a repeated one 1 byte, each reported figure 1 byte. At full
  speed: 92 bytes reporting on ``r1 r3 r4 r5 r6``, 97 on ``r1 r3 r4 base agent``
  (``tests/net/test_net_beacons.py``). A :class:`~manetd.net.beacons_fresh.Challenge`
  or its reply is about 40 bytes.
"""

from __future__ import annotations

import enum
import math
import struct
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

import msgpack

from manetd.mission.messages import MESSAGE_CHECKS, FixedPoint, IntRange, Message
from manetd.net.beacons_fresh import CONTROL_TYPES

WIRE_VERSION = 4
MAX_DATAGRAM_BYTES = 512
"""Largest datagram accepted or produced (bytes)."""
MAX_STR_CHARS = 32
MAX_TUPLE_ITEMS = 32
MAX_STRING_REFS = 128
"""Strings of one message a later string may refer to (a positive fixint, one byte)."""
INT_MIN, INT_MAX = -(2**63), 2**63 - 1
FLOAT32_SUFFIXES = ("_m", "_rad", "_mps", "_radps")
F32_MAX = 3.4028234663852886e38


class BeaconError(ValueError):
    """A message cannot be encoded (bad field value, too large, wrong sender)."""


# --- schema: field checks from the message dataclasses ----------------------------------


class _RejectError(Exception):
    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail


_F32 = struct.Struct(">Bf")
_F64 = struct.Struct(">Bd")


@dataclass(frozen=True, slots=True)
class _Field:
    name: str
    encode: Callable[[Any, dict[str, int]], bytes]
    """Wire bytes of a value; the dict: strings written so far in this message -> index."""
    check: Callable[[Any, list[str]], Any]
    """Checked value of a decoded item; the list: strings read so far in this message."""


def _bad(name: str, what: str, value: Any) -> _RejectError:
    text = repr(value)
    return _RejectError("bad_field", f"{name}: expected {what}, got {text[:40]}")


def _field_for(name: str, tp: Any, pack: Callable[[Any], bytes]) -> _Field:
    """Encoder and checker of one field of annotation ``tp``."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    meta = getattr(tp, "__metadata__", ())

    if tp is float:
        return _float_field(name)

    if origin is typing.Annotated and args[0] is float:
        return _fixed_field(name, meta, pack)

    if tp is bool:
        return _bool_field(name)

    if tp is int or (origin is typing.Annotated and args[0] is int):
        return _int_field(name, meta, pack)

    if tp is str:
        return _str_field(name, pack)

    if isinstance(tp, type) and issubclass(tp, enum.IntEnum):
        return _enum_field(name, tp, pack)

    if origin in (typing.Union, types.UnionType) and len(args) == 2 and type(None) in args:
        return _optional_field(name, args, pack)

    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        return _tuple_field(name, args, pack)

    raise TypeError(f"message field {name!r}: type {tp!r} has no wire form "
                    "(allowed: float, int, Annotated[int, IntRange], Annotated[float, FixedPoint], "
                    "bool, str, IntEnum, X | None, tuple[X, ...])")


def _float_field(name: str) -> _Field:
    """A float: float32 when the name ends in :data:`FLOAT32_SUFFIXES`, else float64; finite."""
    f32 = name.endswith(FLOAT32_SUFFIXES)

    def enc_float(v: Any, strs: dict[str, int]) -> bytes:
        if isinstance(v, bool) or not isinstance(v, float | int) or not math.isfinite(v):
            raise BeaconError(f"{name}: expected a finite float, got {v!r}")
        if f32:
            if abs(v) > F32_MAX:
                raise BeaconError(f"{name}: {v!r} does not fit float32")
            return _F32.pack(0xCA, v)
        return _F64.pack(0xCB, v)

    def chk_float(v: Any, strs: list[str]) -> Any:
        if type(v) is not float or not math.isfinite(v):
            raise _bad(name, "a finite float", v)
        return v

    return _Field(name, enc_float, chk_float)


def _fixed_field(name: str, meta: tuple[Any, ...], pack: Callable[[Any], bytes]) -> _Field:
    """An ``Annotated[float, FixedPoint]``: the integer ``round(value * per_unit)`` within its limit."""
    (fixed,) = (m for m in meta if isinstance(m, FixedPoint))
    per_unit, limit = fixed.per_unit, round(fixed.limit * fixed.per_unit)
    what = f"a count of 1/{per_unit} within +-{limit}"

    def enc_fixed(v: Any, strs: dict[str, int]) -> bytes:
        if isinstance(v, bool) or not isinstance(v, float | int) or not math.isfinite(v) \
                or abs(v) > fixed.limit:
            raise BeaconError(f"{name}: expected a finite float within +-{fixed.limit}, got {v!r}")
        return pack(round(v * per_unit))

    def chk_fixed(v: Any, strs: list[str]) -> Any:
        if type(v) is not int or not -limit <= v <= limit:
            raise _bad(name, what, v)
        return v / per_unit

    return _Field(name, enc_fixed, chk_fixed)


def _bool_field(name: str) -> _Field:
    """A bool."""
    def enc_bool(v: Any, strs: dict[str, int]) -> bytes:
        if not isinstance(v, bool):
            raise BeaconError(f"{name}: expected a bool, got {v!r}")
        return b"\xc3" if v else b"\xc2"

    def chk_bool(v: Any, strs: list[str]) -> Any:
        if type(v) is not bool:
            raise _bad(name, "a bool", v)
        return v

    return _Field(name, enc_bool, chk_bool)


def _int_field(name: str, meta: tuple[Any, ...], pack: Callable[[Any], bytes]) -> _Field:
    """An int64, within an ``IntRange`` of ``meta`` if there is one."""
    lo, hi, what = INT_MIN, INT_MAX, "an int64"
    for r in meta:
        if isinstance(r, IntRange):
            lo, hi, what = max(lo, r.lo), min(hi, r.hi), f"an int in [{r.lo}, {r.hi}]"

    def enc_int(v: Any, strs: dict[str, int]) -> bytes:
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise BeaconError(f"{name}: expected {what}, got {v!r}")
        return pack(v)

    def chk_int(v: Any, strs: list[str]) -> Any:
        if type(v) is not int or not lo <= v <= hi:
            raise _bad(name, what, v)
        return v

    return _Field(name, enc_int, chk_int)


def _str_field(name: str, pack: Callable[[Any], bytes]) -> _Field:
    """A string of at most :data:`MAX_STR_CHARS` characters, or a reference to one written before."""
    def enc_str(v: Any, strs: dict[str, int]) -> bytes:
        if not isinstance(v, str) or len(v) > MAX_STR_CHARS:
            raise BeaconError(f"{name}: expected a string of <= {MAX_STR_CHARS} chars, got {v!r}")
        ref = strs.get(v)
        if ref is not None:
            return bytes((ref,))  # a positive fixint: the string written ref-th
        if v and len(strs) < MAX_STRING_REFS:
            strs[v] = len(strs)
        return pack(v)

    def chk_str(v: Any, strs: list[str]) -> Any:
        if type(v) is int:
            if not 0 <= v < len(strs):
                raise _bad(name, f"a string or a reference to one of the {len(strs)} before", v)
            return strs[v]
        if type(v) is not str or len(v) > MAX_STR_CHARS:
            raise _bad(name, f"a string of <= {MAX_STR_CHARS} chars", v)
        if v and len(strs) < MAX_STRING_REFS:
            strs.append(v)
        return v

    return _Field(name, enc_str, chk_str)


def _enum_field(name: str, tp: type[enum.IntEnum], pack: Callable[[Any], bytes]) -> _Field:
    """An ``IntEnum`` member, by value."""
    enum_tp: type[enum.IntEnum] = tp
    values = {int(m): m for m in enum_tp}

    def enc_enum(v: Any, strs: dict[str, int]) -> bytes:
        if not isinstance(v, enum_tp):
            raise BeaconError(f"{name}: expected a {enum_tp.__name__}, got {v!r}")
        return pack(int(v))

    def chk_enum(v: Any, strs: list[str]) -> Any:
        if type(v) is not int or v not in values:
            raise _bad(name, f"a {enum_tp.__name__} value", v)
        return values[v]

    return _Field(name, enc_enum, chk_enum)


def _optional_field(name: str, args: tuple[Any, ...], pack: Callable[[Any], bytes]) -> _Field:
    """``X | None`` (``args``: X and None)."""
    inner = _field_for(name, next(a for a in args if a is not type(None)), pack)

    def enc_opt(v: Any, strs: dict[str, int]) -> bytes:
        return b"\xc0" if v is None else inner.encode(v, strs)

    def chk_opt(v: Any, strs: list[str]) -> Any:
        return None if v is None else inner.check(v, strs)

    return _Field(name, enc_opt, chk_opt)


def _tuple_field(name: str, args: tuple[Any, ...], pack: Callable[[Any], bytes]) -> _Field:
    """``tuple[X, ...]`` of at most :data:`MAX_TUPLE_ITEMS` items (``args``: X, Ellipsis)."""
    item = _field_for(f"{name}[]", args[0], pack)

    def enc_tuple(v: Any, strs: dict[str, int]) -> bytes:
        if not isinstance(v, tuple) or len(v) > MAX_TUPLE_ITEMS:
            raise BeaconError(f"{name}: expected a tuple of <= {MAX_TUPLE_ITEMS} items, got {v!r}")
        head = bytes([0x90 | len(v)]) if len(v) < 16 else b"\xdc" + struct.pack(">H", len(v))
        return head + b"".join([item.encode(x, strs) for x in v])

    def chk_tuple(v: Any, strs: list[str]) -> Any:
        if type(v) is not tuple or len(v) > MAX_TUPLE_ITEMS:
            raise _bad(name, f"a list of <= {MAX_TUPLE_ITEMS} items", v)
        return tuple([item.check(x, strs) for x in v])

    return _Field(name, enc_tuple, chk_tuple)


@dataclass(frozen=True, slots=True)
class _MessageSpec:
    tag: int
    cls: type[Any]
    """A mission message (``Message``) or a freshness message (``ControlMessage``)."""
    fields: tuple[_Field, ...]
    problem: Callable[[Any], str | None] | None
    """Check across the fields (``MESSAGE_CHECKS``), or None."""


def _build_schema(message_types: Mapping[int, type[Any]]) -> dict[int, _MessageSpec]:
    pack = msgpack.Packer(use_bin_type=True).pack
    out: dict[int, _MessageSpec] = {}
    for tag, cls in message_types.items():
        hints = typing.get_type_hints(cls, include_extras=True)
        flds = fields(cls)
        if any(not f.init or f.kw_only for f in flds):
            raise TypeError(f"{cls.__name__}: every field must be a positional __init__ argument")
        names = [f.name for f in flds]
        if not names or names[0] != "sender":
            raise TypeError(f"{cls.__name__}: the first field must be 'sender'")
        out[tag] = _MessageSpec(tag, cls, tuple(_field_for(n, hints[n], pack) for n in names),
                                MESSAGE_CHECKS.get(cls))
    return out


def _with_control(message_types: Mapping[int, type[Message]]) -> dict[int, type[Any]]:
    clash = set(message_types) & set(CONTROL_TYPES)
    if clash:
        raise TypeError(f"message tags {sorted(clash)} are the freshness messages' (CONTROL_TYPES)")
    return {**message_types, **CONTROL_TYPES}
