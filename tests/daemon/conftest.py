"""Fixtures for the daemon tests: a captured NOTIFY_SOCKET and small configurations."""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.daemon_harness import NotifyListener


@pytest.fixture
def short_tmp() -> Iterator[Path]:
    """A short temporary folder (Unix socket paths are limited to 107 bytes)."""
    with tempfile.TemporaryDirectory(prefix="mnd-") as d:
        yield Path(d)


@pytest.fixture
def notify(short_tmp: Path) -> Iterator[NotifyListener]:
    cap = NotifyListener(short_tmp / "notify.sock")
    try:
        yield cap
    finally:
        cap.close()


