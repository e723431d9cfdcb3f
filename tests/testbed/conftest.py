"""Testbed fixtures: root and babeld required; under CI=true these tests must run."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from manetd.testbed.netns import existing_namespaces


def require_root_and_babeld() -> None:
    """Skip (outside CI) or fail (CI=true) when the testbed cannot run here."""
    missing = []
    if os.geteuid() != 0:
        missing.append("root")
    for tool in ("babeld", "nft", "ip"):
        if shutil.which(tool) is None:
            missing.append(tool)
    if missing:
        reason = f"testbed needs {', '.join(missing)} (make test installs the tools as root)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"under CI=true the testbed tests must run: {reason}")
        pytest.skip(reason)


@pytest.fixture
def testbed_env(tmp_path: Path) -> Iterator[Path]:
    """A run directory; fails the test if it leaves a namespace behind."""
    require_root_and_babeld()
    before = existing_namespaces()
    yield tmp_path
    leaked = existing_namespaces() - before
    assert not leaked, f"namespaces left behind: {sorted(leaked)}"
