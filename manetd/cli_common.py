"""What every command line of the package shares: ``--version`` and the plot extra's check."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

PLOT_EXTRA_HINT = "pip install 'manetd[plot]'"


def package_version() -> str:
    """The installed ``manetd`` distribution's version (``unknown`` when run from a bare source tree)."""
    # imported here: importlib.metadata (email, zipfile, csv, ...) is 2.3 MB of a
    # daemon's resident memory that only --version needs
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("manetd")
    except PackageNotFoundError:
        return "unknown"


class _VersionAction(argparse.Action):
    """argparse's ``version`` action, the version read when the option is given."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: Any = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0,
                         help=help or "show program's version number and exit")

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> NoReturn:
        parser._print_message(f"{parser.prog} {package_version()}\n", sys.stdout)
        parser.exit()


def add_version(parser: argparse.ArgumentParser) -> None:
    """``--version``: print ``PROG VERSION`` (the package metadata's) and exit 0."""
    parser.add_argument("--version", action=_VersionAction)


def plots_available(prog: str) -> bool:
    """True if matplotlib imports; otherwise say on stderr which extra brings it, for ``prog``'s
    caller to write everything but the plots."""
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        print(f"{prog}: no plots: matplotlib is not installed ({exc}); install the plot extra: "
              f"{PLOT_EXTRA_HINT} (or pass --no-plots)", file=sys.stderr)
        return False
    return True
