"""``tools/install-sysdeps`` when olsrd cannot be had (root: the script installs
nothing otherwise): no olsrd source, or a source whose build fails, is an error that
names olsrd, the source and the build log; under CI=true it fails ``make test``
(exit status 1) instead of letting the olsrd tests skip, elsewhere it says they will
skip and goes on (0). The olsrd already installed is left as it was. About 1 s."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from manetd.testbed.olsr import olsrd_path

from .conftest import ROOT, require_root_and_babeld

SYSDEPS = ROOT / "tools" / "install-sysdeps"


def install_sysdeps(tmp_path: Path, src: Path, ci: bool) -> subprocess.CompletedProcess[str]:
    """The script forced to build olsrd from ``src`` into a folder under ``tmp_path``."""
    env = {**os.environ, "OLSRD_SRC": str(src), "OLSRD_BUILD_DIR": str(tmp_path / "olsrd-build"),
           "OLSRD_FORCE_BUILD": "1", "CI": "true" if ci else "false"}
    return subprocess.run([str(SYSDEPS)], env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("ci", [True, False])
def test_no_olsrd_source_names_it_and_fails_only_under_ci(tmp_path: Path, ci: bool) -> None:
    require_root_and_babeld()
    installed = Path(olsrd_path()).stat().st_mtime_ns
    res = install_sysdeps(tmp_path, tmp_path / "no-such-olsrd", ci)
    assert res.returncode == (1 if ci else 0), res
    assert f"no olsrd source at {tmp_path / 'no-such-olsrd'}" in res.stderr and "OLSRD_SRC" in res.stderr, res
    assert "olsrd tests will skip (fail under CI=true)" in res.stderr, res.stderr
    assert Path(olsrd_path()).stat().st_mtime_ns == installed


def test_failing_olsrd_build_names_the_log_and_fails_under_ci(tmp_path: Path) -> None:
    require_root_and_babeld()
    installed = Path(olsrd_path()).stat().st_mtime_ns
    src = tmp_path / "olsrd-src"  # an olsrd source whose build stops with a compiler error
    (src / "lib" / "jsoninfo").mkdir(parents=True)
    (src / "Makefile").write_text("olsrd:\n\t@echo 'src/main.c:1: error: expected declaration'; exit 1\n")
    res = install_sysdeps(tmp_path, src, ci=True)
    assert res.returncode == 1, res
    log = tmp_path / "olsrd-build.log"
    assert f"building olsrd from {src}" in res.stderr and f"failed (log: {log}" in res.stderr, res.stderr
    assert "src/main.c:1: error: expected declaration" in res.stderr  # the log's tail is shown
    assert "expected declaration" in log.read_text()
    assert Path(olsrd_path()).stat().st_mtime_ns == installed
