"""Shared secrets: the one rule for key files, making a key, and the truncated HMAC.

Two keys, one rule. The *team key* (``beacons.key_file``, every node) signs the
mission messages; the *telemetry key* (``telemetry.key_file``, the agent and the
base only) signs the agent's telemetry. Each is a file that:

- is a regular file, not a symbolic link (a link is refused whatever it points to);
- is owned by root or by the user reading it, and gives nobody else write access,
  nor others any access: ``root:manetd``, mode 0640 (or stricter: 0600, 0440,
  0400). The daemon's user (``manetd``) reads it through the group;
- holds at least 16 random bytes: hex text (``manetd keygen`` writes 32 bytes as 64
  hex digits) or raw bytes (``head -c 32 /dev/urandom``). Text that is not hex (a
  password), fewer than 8 different byte values (all zeros, a repeated pattern) or
  hex of text are weak keys: refused. A random 16-byte key is taken for text with a
  chance of about 1e-7, for a repeated pattern never.

:func:`load_key` refuses anything else with :class:`KeyFileError`, whose text names
the file, what is wrong and the command that fixes it. :func:`write_key` (``manetd
keygen``) makes a key that follows the rule. :class:`TruncatedHmac` is the MAC both
wire formats sign with.
"""

from __future__ import annotations

import contextlib
import grp
import hashlib
import os
import secrets
import stat
from pathlib import Path

MIN_KEY_BYTES = 16
"""Shortest key accepted (bytes, 128 bits)."""
KEY_BYTES = 32
"""What :func:`write_key` makes (bytes, 256 bits)."""
MAX_KEY_FILE_BYTES = 4096
MIN_DISTINCT_BYTES = 8
KEY_GROUP = "manetd"
MAC_BYTES = 16
"""Truncated HMAC-SHA256 length on the wire (bytes)."""

_HEX = frozenset(b"0123456789abcdefABCDEF")
_TEXT = frozenset(range(0x20, 0x7F)) | {0x09, 0x0A, 0x0D}


class KeyFileError(ValueError):
    """A key file is missing, unreadable, exposed or weak. ``str()`` names the file and the fix."""


def _fix_mode(p: Path) -> str:
    return f"fix: chown root:{KEY_GROUP} {p} && chmod 640 {p}"


def _fix_new(p: Path, exists: bool = True) -> str:
    force = "--force " if exists else ""
    return f"fix: manetd keygen {force}{p}, then copy that file to every node that needs it"


def key_problem(key: bytes) -> str | None:
    """Why ``key`` (the decoded bytes) is too weak to use, or None."""
    if len(key) < MIN_KEY_BYTES:
        return f"is {len(key)} bytes, at least {MIN_KEY_BYTES} needed"
    distinct = len(set(key))
    if distinct < MIN_DISTINCT_BYTES:
        return f"is weak: only {distinct} different byte values (all zeros or a repeated pattern)"
    if _TEXT.issuperset(key):
        return "is weak: it is text (a password or a passphrase), not random bytes"
    return None


def load_key(path: str | os.PathLike[str], what: str = "key") -> bytes:
    """The key in ``path`` (``what`` names it in errors: "team key"), checked against
    the rule of the module docstring; :class:`KeyFileError` otherwise."""
    p = Path(path)
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        raise KeyFileError(f"{p}: {what} file not found ({_fix_new(p, exists=False)})") from None
    except OSError as exc:
        raise KeyFileError(f"{p}: cannot read the {what} file: {exc.strerror} "
                           f"(fix: let the program's user reach it: {_fix_mode(p)[5:]})") from None
    if stat.S_ISLNK(st.st_mode):
        raise KeyFileError(f"{p}: {what} file is a symbolic link (to {os.readlink(p)}): refused, "
                           f"the key must be the file itself ({_fix_new(p)})")
    if not stat.S_ISREG(st.st_mode):
        raise KeyFileError(f"{p}: {what} file is not a regular file ({_fix_new(p)})")
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o007 or mode & 0o020:
        who = "other users" if mode & 0o007 else "its group"
        raise KeyFileError(f"{p}: {what} file may be read or changed by {who} (mode {mode:o}): "
                           f"refused ({_fix_mode(p)})")
    if st.st_uid not in (0, os.geteuid()):
        raise KeyFileError(f"{p}: {what} file is owned by uid {st.st_uid}, who could change it: "
                           f"refused ({_fix_mode(p)})")
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError as exc:
        raise KeyFileError(f"{p}: cannot read the {what} file: {exc.strerror} "
                           f"(fix: let the program's user read it: {_fix_mode(p)[5:]})") from None
    with os.fdopen(fd, "rb") as f:
        now = os.fstat(f.fileno())
        if (now.st_ino, now.st_dev) != (st.st_ino, st.st_dev):
            raise KeyFileError(f"{p}: {what} file changed while it was read (fix: read it again)")
        raw = f.read(MAX_KEY_FILE_BYTES + 1)
    if len(raw) > MAX_KEY_FILE_BYTES:
        raise KeyFileError(f"{p}: {what} file is larger than {MAX_KEY_FILE_BYTES} bytes: not a key "
                           f"({_fix_new(p)})")
    text = raw.strip()
    is_hex = bool(text) and _HEX.issuperset(text)
    if is_hex and len(text) % 2:
        raise KeyFileError(f"{p}: {what} looks like hex but has an odd number of digits ({_fix_new(p)})")
    key = bytes.fromhex(text.decode("ascii")) if is_hex else raw
    problem = key_problem(key)
    if problem is not None:
        raise KeyFileError(f"{p}: {'hex ' if is_hex else ''}{what} {problem} ({_fix_new(p)})")
    return key


def write_key(path: str | os.PathLike[str], *, group: str | None = KEY_GROUP, force: bool = False) -> str:
    """Make a new key in ``path``: :data:`KEY_BYTES` random bytes as hex, owned by the
    caller, ``group`` (None: the caller's, mode 0600) and mode 0640, written aside and
    renamed into place. Refuses (:class:`KeyFileError`) an existing file unless
    ``force``, a symbolic link always, and a group that does not exist. Returns a line
    saying what it made."""
    p = Path(path)
    try:
        st: os.stat_result | None = os.lstat(p)
    except FileNotFoundError:
        st = None
    if st is not None and stat.S_ISLNK(st.st_mode):
        raise KeyFileError(f"{p}: is a symbolic link (to {os.readlink(p)}): refused (fix: remove it "
                           "and make the key in its place)")
    if st is not None and not force:
        raise KeyFileError(f"{p}: exists (fix: keep it, or replace it with manetd keygen --force {p}: "
                           "every node then needs the new one)")
    gid = -1
    if group is not None:
        try:
            gid = grp.getgrnam(group).gr_gid
        except KeyError:
            raise KeyFileError(f"{p}: group {group} does not exist (fix: create it with "
                               "systemd-sysusers (systemd/manetd-sysusers.conf), or name another "
                               "with --group)") from None
    mode = 0o640 if group is not None else 0o600
    tmp = p.with_name(f".{p.name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    except OSError as exc:
        raise KeyFileError(f"{p}: cannot write in {p.parent}: {exc.strerror} "
                           "(fix: run as root, or name a folder you may write)") from None
    try:
        with os.fdopen(fd, "w", encoding="ascii") as f:
            if gid >= 0:
                os.fchown(f.fileno(), -1, gid)
            os.fchmod(f.fileno(), mode)
            f.write(secrets.token_hex(KEY_BYTES) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise KeyFileError(f"{p}: cannot make the key: {exc.strerror} (fix: run as root)") from None
    owner = "root" if os.geteuid() == 0 else f"uid {os.geteuid()}"
    return (f"{p}: {KEY_BYTES} random bytes as hex, owner {owner}, "
            f"group {group or 'yours'}, mode {mode:o}")


class TruncatedHmac:
    """HMAC-SHA256 (RFC 2104) under one key, truncated to :data:`MAC_BYTES`.

    The padded-key hash states are computed once, so a MAC costs two SHA-256 state
    copies (about 5x faster than ``hmac.digest``, which sets the key up per call).
    """

    def __init__(self, key: bytes) -> None:
        if len(key) > 64:
            key = hashlib.sha256(key).digest()
        padded = key.ljust(64, b"\0")
        self._inner = hashlib.sha256(bytes(b ^ 0x36 for b in padded))
        self._outer = hashlib.sha256(bytes(b ^ 0x5C for b in padded))

    def mac(self, data: bytes) -> bytes:
        """The first :data:`MAC_BYTES` bytes of HMAC-SHA256(key, ``data``)."""
        inner = self._inner.copy()
        inner.update(data)
        outer = self._outer.copy()
        outer.update(inner.digest())
        return outer.digest()[:MAC_BYTES]
