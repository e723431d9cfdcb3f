"""``manetd links`` and ``manetd status`` ask one daemon: ``--socket PATH`` or the
socket of ``--config FILE``, never both (which one would win was not said, and
``--socket`` silently did)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("command", ["links", "status"])
def test_socket_and_config_together_are_refused(command: str, tmp_path: Path) -> None:
    p = subprocess.run([sys.executable, "-m", "manetd.cli", command, "--socket", str(tmp_path / "s.sock"),
                        "--config", str(ROOT / "configs" / "robot.yaml")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "--config" in p.stderr and "not allowed with argument --socket" in p.stderr, p.stderr
    assert p.stdout == ""  # nothing asked, nothing printed


@pytest.mark.parametrize("command", ["links", "status"])
def test_help_says_to_give_one_of_them(command: str) -> None:
    p = subprocess.run([sys.executable, "-m", "manetd.cli", command, "--help"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0
    assert "[--socket PATH | --config FILE]" in p.stdout, p.stdout
