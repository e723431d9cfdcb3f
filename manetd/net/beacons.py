"""Authenticated wire form of the mission messages (sans-IO): the sender's codec and
the team key. The wire format and each field's form: :mod:`manetd.net.beacons_wire`;
the receiver: :mod:`manetd.net.beacons_verify`.

Freshness (:mod:`manetd.net.beacons_fresh`): a receiver accepts a sender's messages
only in a session the sender proved live by answering a challenge, so a node is
accepted one round trip after it restarts whatever its clock reads, a restarted
receiver accepts no recording, a message more than 1 s late is refused, and a
counter beyond what the sender can have counted is refused, never adopted. Nothing
is kept across restarts and no wall clock of the sender's is trusted.
"""

from __future__ import annotations

import hmac
import os
import secrets
import struct
import time
from collections.abc import Callable, Mapping

import msgpack

from manetd.keys import MAC_BYTES, MIN_KEY_BYTES, KeyFileError, TruncatedHmac, load_key
from manetd.mission.messages import MESSAGE_TYPES, Message, NodeId
from manetd.net.beacons_fresh import (
    COUNT_HZ,
    COUNT_MAX,
    SESSION_BITS,
    ControlMessage,
    join_counter,
)
from manetd.net.beacons_wire import (
    MAX_DATAGRAM_BYTES,
    WIRE_VERSION,
    BeaconError,
    _build_schema,
    _with_control,
)

TeamKeyError = KeyFileError
"""The team key file is missing, unreadable, exposed or weak. ``str()`` names the file and the fix."""


# --- sender side ---------------------------------------------------------------------------


def new_session() -> int:
    """A random 32-bit session for a sender that starts (``secrets``: the OS's randomness)."""
    return secrets.randbits(SESSION_BITS)


def new_nonce() -> int:
    """A random challenge nonce in [0, 2^63)."""
    return secrets.randbits(63)


class BeaconCodec:
    """Sender side: message -> signed datagram.

    Parameters
    ----------
    team_key:
        shared secret (>= 16 bytes), see :func:`load_team_key`.
    sender:
        this node's id; every encoded message must name it as ``sender``.
    session:
        this process's session (32 bits; default: :func:`new_session`). Counts are
        the milliseconds of ``clock`` (s, monotonic; default ``time.monotonic``) since
        the session began, +1 at least per message; after
        :data:`~manetd.net.beacons_fresh.COUNT_MAX` the codec draws a new session
        from ``sessions``.
    message_types:
        tag -> message dataclass (default ``MESSAGE_TYPES``); the freshness messages
        (:data:`~manetd.net.beacons_fresh.CONTROL_TYPES`) are always added.
    """

    def __init__(self, team_key: bytes, sender: NodeId, *, session: int | None = None,
                 message_types: Mapping[int, type[Message]] = MESSAGE_TYPES,
                 max_datagram_bytes: int = MAX_DATAGRAM_BYTES,
                 sessions: Callable[[], int] = new_session,
                 clock: Callable[[], float] = time.monotonic) -> None:
        _check_key(team_key)
        if session is None:
            session = sessions()
        if not 0 <= session < 2**SESSION_BITS:
            raise ValueError(f"session {session} outside [0, 2^{SESSION_BITS})")
        self._mac = TruncatedHmac(bytes(team_key))
        self.sender = sender
        self.session = session
        self.count = 0
        """Count of the last message encoded in :attr:`session`."""
        self._sessions = sessions
        self._clock = clock
        self._start_s = clock()
        self._max = max_datagram_bytes
        self._specs = {spec.cls: spec for spec in _build_schema(_with_control(message_types)).values()}
        self._pack = msgpack.Packer(use_bin_type=True).pack

    @property
    def counter(self) -> int:
        """Wire counter of the last message encoded."""
        return join_counter(self.session, self.count)

    def encode(self, msg: Message | ControlMessage) -> bytes:
        """Signed datagram of ``msg``; raises :class:`BeaconError` on a field that has no wire form."""
        spec = self._specs.get(type(msg))
        if spec is None:
            raise BeaconError(f"{type(msg).__name__} is not a registered message type")
        if msg.sender != self.sender:
            raise BeaconError(f"message sender {msg.sender!r} is not this node ({self.sender!r})")
        if spec.problem is not None:
            problem = spec.problem(msg)
            if problem is not None:
                raise BeaconError(f"{type(msg).__name__}: {problem}")
        n = 3 + len(spec.fields)
        head = bytes([0x90 | n]) if n < 16 else b"\xdc" + struct.pack(">H", n)
        pack = self._pack
        strs: dict[str, int] = {}
        parts = [f.encode(getattr(msg, f.name), strs) for f in spec.fields]
        count = max(self.count + 1, 1 + int((self._clock() - self._start_s) * COUNT_HZ))
        if count > COUNT_MAX:  # 49 days: receivers challenge the new session once
            self.session, self.count, self._start_s = self._sessions(), 0, self._clock()
            count = 1
        body = b"".join([head, pack(WIRE_VERSION), pack(spec.tag), pack(join_counter(self.session, count)),
                         *parts])
        if len(body) + MAC_BYTES > self._max:
            raise BeaconError(f"{type(msg).__name__} is {len(body) + MAC_BYTES} bytes on the wire, "
                              f"more than {self._max}")
        self.count = count
        return body + self._mac.mac(body)


def sign_body(team_key: bytes, body: bytes) -> bytes:
    """``body`` followed by its MAC: a datagram with any content (tests of the verifier)."""
    return body + hmac.digest(team_key, body, "sha256")[:MAC_BYTES]


# --- team key --------------------------------------------------------------------------------


def _check_key(key: bytes) -> None:
    if not isinstance(key, bytes | bytearray) or len(key) < MIN_KEY_BYTES:
        raise TeamKeyError(f"team key must be at least {MIN_KEY_BYTES} bytes")


def load_team_key(path: str | os.PathLike[str]) -> bytes:
    """The team key in ``path`` under the key-file rule (:func:`manetd.keys.load_key`):
    :class:`TeamKeyError` naming the file and the fix when it is missing, unreadable,
    a symbolic link, open to other users or weak."""
    return load_key(path, "team key")
