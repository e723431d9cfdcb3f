"""Fixtures for the daemon tests: a captured NOTIFY_SOCKET and small configurations;
:func:`require` for what a test needs of the machine."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.testing.daemon_harness import NotifyListener


def require(present: bool, missing: str, fix: str) -> None:
    """Skip the test when ``present`` is false, saying that ``missing`` is missing and
    ``fix``; under ``CI=true`` fail instead (nothing is skipped in CI)."""
    if present:
        return
    reason = f"{missing} is missing ({fix})"
    if os.environ.get("CI") == "true":
        pytest.fail(f"{reason}; CI=true forbids skipping")
    pytest.skip(reason)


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


