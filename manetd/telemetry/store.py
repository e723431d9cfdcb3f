"""The base logger's SQLite store (WAL mode): one row per received packet.

Durability: rows are buffered in memory and written by :meth:`PacketStore.commit`
(the logger calls it every 0.1 s by default). A row is *acknowledged as written*
once the transaction holding it has committed: with ``journal_mode=WAL`` and
``synchronous=FULL`` (the default here) the WAL is fsync'ed at each commit, so a
committed row survives a crash of the process or of the host. Rows still buffered
when the process dies are not in the database; their sequence numbers then count as
lost, exactly like packets that arrived while the logger was down.

Any SQLite failure while writing (locked by another writer, read-only file or file
system, disk full, ``max_bytes`` reached, I/O error) raises
:class:`~manetd.telemetry.store_errors.StoreError` with a message naming the
database and the likely fix (:func:`~manetd.telemetry.store_errors.explain`); the rows not written stay
buffered (:attr:`PacketStore.pending`) so the caller can say how many were not
written.

Schema (version 2): ``packets`` (rows, in arrival order by ``id``), ``sessions``
(one per logger start), ``rejects`` (bad datagrams counted by reason per session;
also ``hops_refused``, stored packets whose TTL gave no hop count), ``meta``.
``run_id`` is stored as a signed 64-bit integer (:func:`to_sql_id`). ``hops`` is the
route's hop count from the datagram's TTL (:mod:`manetd.telemetry.hops`; NULL when
unknown or refused).

Version 1 had no ``hops`` column. The logger adds it to a version-1 database it
opens (its old rows: NULL, unknown); a reader takes either (:attr:`PacketStore.has_hops`
says whether hop counts can be there at all).
"""

from __future__ import annotations

import socket
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import numpy.typing as npt

from manetd.telemetry.analysis import IntArray
from manetd.telemetry.store_errors import StoreError, explain
from manetd.telemetry.wire import FLAG_CLOCK_SYNCED, FLAG_POSE, TelemetryPacket

SCHEMA_VERSION: Final = 2
_MIGRATE_FROM_1 = ("BEGIN IMMEDIATE; ALTER TABLE packets ADD COLUMN hops INTEGER; "
                   "UPDATE meta SET value='2' WHERE key='schema_version'; COMMIT;")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS sessions(
    id INTEGER PRIMARY KEY,
    started_ns INTEGER NOT NULL,
    stopped_ns INTEGER,
    listen TEXT NOT NULL,
    host TEXT NOT NULL,
    clock_synced INTEGER NOT NULL,
    socket_drops INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS packets(
    id INTEGER PRIMARY KEY,
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    run_id INTEGER NOT NULL,
    seq INTEGER NOT NULL,
    send_ns INTEGER NOT NULL,
    recv_ns INTEGER NOT NULL,
    flags INTEGER NOT NULL,
    x_m REAL, y_m REAL, theta_rad REAL,
    size_b INTEGER NOT NULL,
    src TEXT NOT NULL,
    hops INTEGER);
CREATE INDEX IF NOT EXISTS packets_run_seq ON packets(run_id, seq);
CREATE TABLE IF NOT EXISTS rejects(
    session_id INTEGER NOT NULL REFERENCES sessions(id),
    reason TEXT NOT NULL,
    count INTEGER NOT NULL,
    last_src TEXT NOT NULL,
    PRIMARY KEY(session_id, reason));
"""

_INSERT = ("INSERT INTO packets(session_id, run_id, seq, send_ns, recv_ns, flags, x_m, y_m, theta_rad,"
           " size_b, src, hops) VALUES (?,?,?,?,?,?,?,?,?,?,?,?)")
_UPSERT_REJECT = ("INSERT INTO rejects(session_id, reason, count, last_src) VALUES (?,?,?,?) "
                  "ON CONFLICT(session_id, reason) DO UPDATE SET count = count + excluded.count, "
                  "last_src = excluded.last_src")

Row = tuple[int, int, int, int, int, int, float | None, float | None, float | None, int, str, int | None]


def to_sql_id(run_id: int) -> int:
    """Unsigned 64-bit run id -> the signed value SQLite stores."""
    return run_id - 2**64 if run_id >= 2**63 else run_id


def from_sql_id(value: int) -> int:
    """Inverse of :func:`to_sql_id`."""
    return value + 2**64 if value < 0 else value


@dataclass(frozen=True, slots=True)
class RunInfo:
    """A run in the database: ``rows`` stored, receive times (ns) of the first and last."""

    run_id: int
    rows: int
    first_recv_ns: int
    last_recv_ns: int


@dataclass(frozen=True, slots=True)
class RunRows:
    """One run's rows in arrival order (numpy int64 arrays; times in ns)."""

    run_id: int
    seq: IntArray
    send_ns: IntArray
    recv_ns: IntArray
    flags: IntArray


class PacketStore:
    """Buffered writer and reader of a telemetry database. ``close`` is idempotent."""

    def __init__(self, conn: sqlite3.Connection, path: str, readonly: bool) -> None:
        self._conn = conn
        self.has_hops = any(r[1] == "hops" for r in conn.execute("PRAGMA table_info(packets)"))
        """Whether the ``packets`` table has the ``hops`` column (schema 2)."""
        self.path = path
        self.readonly = readonly
        self.session_id: int | None = None
        self._rows: list[Row] = []
        self._rejects: dict[str, tuple[int, str]] = {}
        self.committed = 0
        self.socket_drops = 0

    # --- opening -------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | Path, *, synchronous: str = "FULL", busy_timeout_s: float = 2.0,
             max_bytes: int | None = None) -> PacketStore:
        """Open (create) ``path`` for writing: WAL mode, the schema, the given
        ``synchronous`` level (FULL or NORMAL). Raises :class:`StoreError`."""
        p = str(path)
        if synchronous.upper() not in ("FULL", "NORMAL"):
            raise StoreError(f"{p}: synchronous must be FULL or NORMAL, not {synchronous!r}")
        try:
            conn = sqlite3.connect(p, timeout=busy_timeout_s, isolation_level=None,
                                   check_same_thread=False)
        except sqlite3.Error as exc:
            raise explain(p, "open the database", exc) from exc
        try:
            mode = conn.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise StoreError(f"{p}: cannot switch to WAL mode (got {mode!r}); "
                                 "fix: put the database on a local file system")
            conn.execute(f"PRAGMA synchronous={synchronous.upper()}")
            if max_bytes is not None:
                page = int(conn.execute("PRAGMA page_size").fetchone()[0])
                conn.execute(f"PRAGMA max_page_count={max(1, max_bytes // page)}")
            conn.executescript("BEGIN IMMEDIATE;" + _SCHEMA + "COMMIT;")
            row = conn.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
            if row is None:
                conn.execute("INSERT INTO meta(key, value) VALUES ('schema_version', ?)",
                             (str(SCHEMA_VERSION),))
            elif row[0] == "1":
                conn.executescript(_MIGRATE_FROM_1)
            elif row[0] != str(SCHEMA_VERSION):
                raise StoreError(f"{p}: schema version {row[0]}, this logger writes {SCHEMA_VERSION} "
                                 "(fix: use another --db)")
        except sqlite3.Error as exc:
            conn.close()
            raise explain(p, "prepare the database", exc) from exc
        except StoreError:
            conn.close()
            raise
        return cls(conn, p, readonly=False)

    @classmethod
    def open_readonly(cls, path: str | Path) -> PacketStore:
        """Open an existing database for reading (a running logger may keep writing)."""
        p = Path(path)
        if not p.is_file():
            raise StoreError(f"{p}: no such database file (fix: check the path)")
        try:
            conn = sqlite3.connect(f"file:{p}?mode=ro", uri=True, isolation_level=None,
                                   check_same_thread=False)
            conn.execute("SELECT count(*) FROM packets").fetchone()
        except sqlite3.Error as exc:
            raise explain(str(p), "read the database", exc) from exc
        return cls(conn, str(p), readonly=True)

    def close(self) -> None:
        conn, self._conn = self._conn, None  # type: ignore[assignment]
        if conn is not None:
            conn.close()

    def __enter__(self) -> PacketStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- writing -------------------------------------------------------------------
    def begin_session(self, now_ns: int, listen: str, clock_synced: bool) -> int:
        """Record a logger start; rows added afterwards belong to it."""
        try:
            cur = self._conn.execute(
                "INSERT INTO sessions(started_ns, listen, host, clock_synced) VALUES (?,?,?,?)",
                (now_ns, listen, socket.gethostname(), int(clock_synced)))
        except sqlite3.Error as exc:
            raise explain(self.path, "record the logger session", exc) from exc
        self.session_id = int(cur.lastrowid or 0)
        return self.session_id

    def end_session(self, now_ns: int) -> None:
        """Commit what is buffered and record the logger's stop."""
        self.commit()
        try:
            self._conn.execute("UPDATE sessions SET stopped_ns=?, socket_drops=? WHERE id=?",
                               (now_ns, self.socket_drops, self.session_id))
        except sqlite3.Error as exc:
            raise explain(self.path, "record the logger stop", exc) from exc

    def add(self, pkt: TelemetryPacket, recv_ns: int, src: str, hops: int | None = None) -> None:
        """Buffer one received packet that came by ``hops`` hops (None: unknown;
        written by the next :meth:`commit`)."""
        flags = (FLAG_POSE if pkt.pose else 0) | (FLAG_CLOCK_SYNCED if pkt.clock_synced else 0)
        pose = pkt.pose
        self._rows.append((self.session_id or 0, to_sql_id(pkt.run_id), pkt.seq, pkt.send_time_ns,
                           recv_ns, flags, pose.x_m if pose else None, pose.y_m if pose else None,
                           pose.theta_rad if pose else None, pkt.size_b, src, hops))

    def add_reject(self, reason: str, src: str) -> None:
        """Count one rejected datagram under ``reason``."""
        n, _ = self._rejects.get(reason, (0, ""))
        self._rejects[reason] = (n + 1, src)

    @property
    def pending(self) -> int:
        """Rows buffered, not yet committed."""
        return len(self._rows)

    def commit(self) -> int:
        """Write and commit every buffered row and reject count; returns rows written.

        Raises :class:`StoreError`; the buffer is then kept (nothing is dropped).
        """
        if not self._rows and not self._rejects:
            return 0
        conn = self._conn
        try:
            conn.execute("BEGIN IMMEDIATE")
            try:
                conn.executemany(_INSERT, self._rows)
                conn.executemany(_UPSERT_REJECT, [(self.session_id or 0, r, n, s)
                                                  for r, (n, s) in self._rejects.items()])
                conn.execute("UPDATE sessions SET socket_drops=? WHERE id=?",
                             (self.socket_drops, self.session_id))
                conn.execute("COMMIT")
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
        except sqlite3.Error as exc:
            raise explain(self.path, f"write {len(self._rows)} packets", exc) from exc
        n = len(self._rows)
        self.committed += n
        self._rows = []
        self._rejects = {}
        return n

    # --- reading -------------------------------------------------------------------
    def _query(self, sql: str, args: tuple[object, ...] = ()) -> list[tuple[object, ...]]:
        try:
            return list(self._conn.execute(sql, args).fetchall())
        except sqlite3.Error as exc:
            raise explain(self.path, "read the database", exc) from exc

    def runs(self) -> list[RunInfo]:
        """Every run in the database, by first receive time."""
        rows = self._query("SELECT run_id, count(*), min(recv_ns), max(recv_ns) FROM packets "
                           "GROUP BY run_id ORDER BY min(id)")
        return [RunInfo(from_sql_id(int(r[0])), int(r[1]), int(r[2]), int(r[3]))  # type: ignore[call-overload]
                for r in rows]

    def run_rows(self, run_id: int) -> RunRows:
        """One run's rows in arrival order; :class:`StoreError` when one holds a value
        that is not a 64-bit integer."""
        rows = self._query("SELECT seq, send_ns, recv_ns, flags FROM packets WHERE run_id=? ORDER BY id",
                           (to_sql_id(run_id),))
        try:
            a = np.array(rows, dtype=np.int64).reshape(-1, 4)
        except (ValueError, TypeError, OverflowError) as exc:
            raise StoreError(f"{self.path}: run {run_id:016x}: a row's seq, send_ns, recv_ns or "
                             f"flags is not a 64-bit integer ({exc})") from exc
        return RunRows(run_id, a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy(), a[:, 3].copy())

    def run_positions(self, run_id: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """The stored pose ``x_m``, ``y_m`` (m) of one run's rows, in the order of
        :meth:`run_rows`; NaN where a row has none or holds something not a number."""
        rows = self._query("SELECT CASE WHEN typeof(x_m) IN ('real', 'integer') THEN x_m END, "
                           "CASE WHEN typeof(y_m) IN ('real', 'integer') THEN y_m END "
                           "FROM packets WHERE run_id=? ORDER BY id", (to_sql_id(run_id),))
        a = np.array(rows, dtype=np.float64).reshape(-1, 2)
        return a[:, 0].copy(), a[:, 1].copy()

    def run_hops(self, run_id: int) -> IntArray | None:
        """The stored hop count of one run's rows, in the order of :meth:`run_rows`; -1
        where a row has none or holds something not an integer in [1, 255]. None
        when the database has no ``hops`` column (schema 1: hop counts unknown)."""
        if not self.has_hops:
            return None
        rows = self._query("SELECT CASE WHEN typeof(hops) = 'integer' AND hops BETWEEN 1 AND 255 "
                           "THEN hops ELSE -1 END FROM packets WHERE run_id=? ORDER BY id",
                           (to_sql_id(run_id),))
        return np.array([r[0] for r in rows], dtype=np.int64)

    def iter_packets(self, run_id: int) -> Iterator[tuple[object, ...]]:
        """Every stored column of one run's rows, arrival order (for CSV export; the
        last, ``hops``, NULL in a database of schema 1)."""
        hops = "hops" if self.has_hops else "NULL"
        try:
            yield from self._conn.execute(
                "SELECT id, session_id, seq, send_ns, recv_ns, flags, x_m, y_m, theta_rad, size_b, src, "
                f"{hops} FROM packets WHERE run_id=? ORDER BY id", (to_sql_id(run_id),))
        except sqlite3.Error as exc:
            raise explain(self.path, "read the database", exc) from exc

    def run_logger_synced(self, run_id: int) -> bool:
        """True when every logger session that stored rows of the run had a synced clock."""
        rows = self._query("SELECT min(s.clock_synced) FROM sessions s WHERE s.id IN "
                           "(SELECT DISTINCT session_id FROM packets WHERE run_id=?)", (to_sql_id(run_id),))
        return bool(rows and rows[0][0])

    def gaps(self, run_id: int, window: int) -> tuple[int, int, list[tuple[int, int]], int]:
        """Highest stored sequence number of a run (-1 if none), how many distinct ones
        are stored, the missing ones among the ``window`` below the highest as
        half-open intervals, and the latest send time (ns; for seeding a tracker)."""
        rid = to_sql_id(run_id)
        top = self._query("SELECT max(seq), count(DISTINCT seq), max(send_ns) FROM packets WHERE run_id=?",
                          (rid,))
        if not top or top[0][0] is None:
            return -1, 0, [], -(2**63)
        high, received = int(top[0][0]), int(top[0][1])  # type: ignore[call-overload]
        newest = int(top[0][2])  # type: ignore[call-overload]
        since = high - window
        rows = self._query(
            "SELECT prev + 1, seq FROM (SELECT seq, lag(seq, 1, ?) OVER (ORDER BY seq) AS prev "
            "FROM (SELECT DISTINCT seq FROM packets WHERE run_id=? AND seq > ?)) WHERE seq > prev + 1",
            (max(since, -1), rid, since))
        return high, received, [(int(a), int(b)) for a, b in rows], newest  # type: ignore[call-overload]

    def reject_counts(self) -> dict[str, int]:
        """Rejected datagrams by reason, over all sessions."""
        return {str(r): int(n) for r, n in  # type: ignore[call-overload]
                self._query("SELECT reason, sum(count) FROM rejects GROUP BY reason ORDER BY reason")}

    def sessions(self) -> list[tuple[int, int, int | None, int, int]]:
        """(id, started_ns, stopped_ns or None, clock_synced, socket_drops) of every session."""
        return [(int(a), int(b), None if c is None else int(c), int(d), int(e))  # type: ignore[call-overload]
                for a, b, c, d, e in self._query(
                    "SELECT id, started_ns, stopped_ns, clock_synced, socket_drops "
                    "FROM sessions ORDER BY id")]
