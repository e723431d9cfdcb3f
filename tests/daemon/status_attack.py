"""Hostile and genuine clients of a status socket, run as a separate process (its
own interpreter: the daemon's loop does not share a GIL with the attack).

``python status_attack.py silent PATH N SECONDS``: N clients that connect, say
nothing, and reconnect as soon as the server drops them; prints the reconnects.
``python status_attack.py flood PATH SECONDS``: connect and close in a tight loop;
prints the connections made.
``python status_attack.py poll PATH COUNT INTERVAL_S TIMEOUT_S``: COUNT genuine
queries; prints a JSON object: answered, failed and each answer's time (s).
Each mode prints ``ready`` first, once its clients are connected or it starts.
"""

from __future__ import annotations

import json
import selectors
import socket
import sys
import time


def _connect(path: str) -> socket.socket | None:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.setblocking(False)
    try:
        s.connect(path)
    except BlockingIOError:
        pass  # the backlog is full: connected later, or dropped
    except OSError:
        s.close()
        return None
    return s


def silent(path: str, n: int, seconds: float) -> int:
    sel = selectors.DefaultSelector()
    for _ in range(n):
        s = _connect(path)
        if s is not None:
            sel.register(s, selectors.EVENT_READ)
    print("ready", flush=True)
    reconnects = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for key, _ in sel.select(0.01):
            s = key.fileobj
            assert isinstance(s, socket.socket)
            try:
                data = s.recv(4096)
            except OSError:
                data = b""
            if data:
                continue  # an answer (it never asked): drained, keep waiting
            sel.unregister(s)
            s.close()
            t = _connect(path)  # dropped: straight back
            if t is not None:
                sel.register(t, selectors.EVENT_READ)
                reconnects += 1
        while len(sel.get_map()) < n:
            t = _connect(path)
            if t is None:
                break
            sel.register(t, selectors.EVENT_READ)
            reconnects += 1
    return reconnects


def flood(path: str, seconds: float) -> int:
    print("ready", flush=True)
    made = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            s.connect(path)
            made += 1
        except OSError:
            pass
        finally:
            s.close()
    return made


def poll(path: str, count: int, interval_s: float, timeout_s: float) -> dict[str, object]:
    from manetd.daemon.status import StatusError
    from manetd.daemon.status_query import query_status

    print("ready", flush=True)
    times: list[float] = []
    failed: list[str] = []
    for _ in range(count):
        t0 = time.monotonic()
        try:
            query_status(path, timeout_s)
        except StatusError as exc:
            failed.append(str(exc))
        else:
            times.append(time.monotonic() - t0)
        time.sleep(interval_s)
    return {"answered": len(times), "failed": len(failed), "times_s": times,
            "errors": sorted(set(failed))[:5]}


def main(argv: list[str]) -> None:
    mode, path = argv[0], argv[1]
    if mode == "silent":
        print(silent(path, int(argv[2]), float(argv[3])), flush=True)
    elif mode == "flood":
        print(flood(path, float(argv[2])), flush=True)
    elif mode == "poll":
        print(json.dumps(poll(path, int(argv[2]), float(argv[3]), float(argv[4]))), flush=True)
    else:
        raise SystemExit(f"unknown mode {mode!r}")


if __name__ == "__main__":
    main(sys.argv[1:])
