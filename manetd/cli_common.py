"""What every command line of the package shares: ``--version`` and the plot extra's check."""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import PackageNotFoundError, version

PLOT_EXTRA_HINT = "pip install 'manetd[plot]'"


def package_version() -> str:
    """The installed ``manetd`` distribution's version (``unknown`` when run from a bare source tree)."""
    try:
        return version("manetd")
    except PackageNotFoundError:
        return "unknown"


def add_version(parser: argparse.ArgumentParser) -> None:
    """``--version``: print ``PROG VERSION`` (the package metadata's) and exit 0."""
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")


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
