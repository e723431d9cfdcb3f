"""What goes wrong with the logger's database (:mod:`manetd.telemetry.store`), in
words: :class:`StoreError`, and :func:`explain`, which names the database, why an
SQLite error happened (locked, read-only, full, not a database, ...) and the fix.
"""

from __future__ import annotations

import os
import sqlite3


class StoreError(Exception):
    """The database cannot be opened, read or written; the message says why and what to do."""


def _read_only_fs(path: str) -> bool:
    """True when the file system holding ``path`` (or its directory) is mounted read-only."""
    for candidate in (path, os.path.dirname(os.path.abspath(path))):
        try:
            return bool(os.statvfs(candidate).f_flag & os.ST_RDONLY)
        except OSError:
            continue
    return False


def explain(path: str, action: str, exc: sqlite3.Error) -> StoreError:
    """A :class:`StoreError` for ``exc`` raised while doing ``action`` on ``path``."""
    name = getattr(exc, "sqlite_errorname", "")
    text = str(exc)
    if _read_only_fs(path) and not name.startswith(("SQLITE_BUSY", "SQLITE_LOCKED")):
        why = "the file system holding the database is mounted read-only"
        fix = "remount it read-write or use a --db on a writable file system"
    elif name.startswith(("SQLITE_BUSY", "SQLITE_LOCKED")) or "locked" in text:
        why = "the database is locked by another writer (another manet-lossd on the same file?)"
        fix = "stop the other writer or use another --db"
    elif name.startswith("SQLITE_READONLY") or "readonly" in text:
        why = "the database is read-only"
        fix = "check the file's and directory's permissions and that the file system is writable"
    elif name.startswith("SQLITE_FULL") or "full" in text:
        why = "the disk is full (or the --max-db-bytes limit is reached)"
        fix = "free space, raise --max-db-bytes, or use another --db"
    elif name.startswith("SQLITE_CANTOPEN"):
        why = "the database file cannot be opened"
        fix = "check that the directory exists and is writable"
    elif name.startswith(("SQLITE_NOTADB", "SQLITE_CORRUPT")):
        why = "the file is not a usable SQLite database"
        fix = "choose another --db"
    else:
        why = "SQLite error"
        fix = "check the file system"
    return StoreError(f"{path}: cannot {action}: {why} [{name or type(exc).__name__}: {text}] (fix: {fix})")
