"""The Khepera driver's line reader gives exactly what pyserial's ``read_until`` gives
(line by line, over the same bytes: several lines at once, a line too long, a line
cut by the timeout), reading what has arrived instead of one byte at a time."""

from __future__ import annotations

import pytest
import serial

from manetd.hw.khepera import _read_line
from manetd.hw.khepera_codec import MAX_REPLY_BYTES

CASES = {
    "one reply": b"d\r\n",
    "noise, then the reply": b"garbage\r\nxx,1\r\ne,12,34\r\n",
    "a line too long": b"n," + b"9" * (2 * MAX_REPLY_BYTES) + b"\r\ne,1,2\r\n",
    "a newline at the size limit": b"x" * (MAX_REPLY_BYTES - 1) + b"\nd\r\n",
    "cut by the timeout": b"e,12,3",
}


def _lines(data: bytes, ours: bool) -> list[bytes]:
    port = serial.serial_for_url("loop://", timeout=0.05)
    try:
        port.write(data)
        out, pending = [], bytearray()
        for _ in range(8):
            line = _read_line(port, pending) if ours else port.read_until(b"\n", MAX_REPLY_BYTES)
            out.append(line)
            if not line.endswith(b"\n") and len(line) < MAX_REPLY_BYTES:
                break  # timed out: nothing more came
        return out
    finally:
        port.close()


@pytest.mark.parametrize("data", CASES.values(), ids=CASES.keys())
def test_the_line_reader_gives_what_read_until_gives(data: bytes) -> None:
    assert _lines(data, ours=True) == _lines(data, ours=False)
