"""``manetd routes``: a missing ``--netns`` is refused (never created), a bad ``--protocol``
is argparse's usage error (exit 2)."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator

import pytest

from manetd import cli


def _netns_names() -> set[str]:
    out = subprocess.run(["ip", "netns", "list"], check=True, capture_output=True, text=True).stdout
    return {line.split()[0] for line in out.splitlines() if line.strip()}


@pytest.fixture
def absent_netns() -> Iterator[str]:
    if shutil.which("ip") is None:
        pytest.skip("needs iproute2's ip")
    name = f"manetd-absent-{os.getpid()}"
    assert name not in _netns_names()
    yield name
    if name in _netns_names():  # the old code made it: leave the machine as it was
        subprocess.run(["ip", "netns", "delete", name], check=False)


def test_routes_refuses_a_namespace_that_does_not_exist(
        absent_netns: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["routes", "--netns", absent_netns]) == 1
    assert absent_netns not in _netns_names()
    err = capsys.readouterr().err
    assert f"--netns '{absent_netns}': no such network namespace" in err


@pytest.mark.parametrize("bad", ["foo", "300", "-1"])
def test_routes_bad_protocol_is_a_usage_error(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["routes", "--protocol", bad])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "usage: manetd routes" in err
    assert f"argument --protocol: '{bad}'" in err


@pytest.mark.parametrize(("given", "kept"), [("any", None), ("42", 42), ("0", 0)])
def test_routes_protocol_values_reach_the_filter(given: str, kept: int | None) -> None:
    import argparse

    from manetd.daemon.routes_cli import _settings, add_arguments

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    _, flt, _ = _settings(parser.parse_args(["--protocol", given]))
    assert flt.protocol == kept
