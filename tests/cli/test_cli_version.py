"""``--version`` on every command line prints the installed package's version and exits 0."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from importlib.metadata import version

import pytest

from manetd import cli
from manetd.telemetry import lossd, report, sender
from manetd.testbed import cli as testbed_cli


@pytest.mark.parametrize(("prog", "main"), [
    ("manetd", cli.main), ("manet-loss", report.main), ("manet-lossd", lossd.main),
    ("manet-telemetry", sender.main), ("testbed", testbed_cli.main)])
def test_version_prints_the_package_metadata_version(
        prog: str, main: Callable[[Sequence[str]], int], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out == f"{prog} {version('manetd')}\n"
