"""A systemd unit file read as systemd reads it, for the tests of systemd/."""

from __future__ import annotations

import re
from pathlib import Path

SECTIONS = {"Unit", "Service", "Install"}


def parse_unit(path: Path) -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> values (a key may repeat), refusing what systemd would not
    read as a unit file: an unknown section, a line that is not KEY=VALUE, a
    continuation line (none of ours has one)."""
    out: dict[str, dict[str, list[str]]] = {}
    section = ""
    for n, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        assert not line.endswith("\\"), f"{path.name}:{n}: continuation line"
        if line.startswith("["):
            assert line.endswith("]") and line[1:-1] in SECTIONS, f"{path.name}:{n}: section {line}"
            section = line[1:-1]
            out[section] = {}
            continue
        key, eq, value = line.partition("=")
        assert section and eq and re.fullmatch(r"[A-Za-z]+", key), f"{path.name}:{n}: {line!r}"
        out[section].setdefault(key, []).append(value)
    return out
