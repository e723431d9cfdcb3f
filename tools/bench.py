#!/usr/bin/env python3
"""``make bench``: run every ``tests/bench/bench_*.py`` and print its tables.

Each bench module defines ``run() -> list[Table]`` (see ``tests/bench/tables.py``).
Pass module names to run only some: ``python tools/bench.py tick sim``.
Targets are compared against a reference measured in the same run where the
issue asks for a ratio; a missed target is flagged in the table, not fatal.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "tests" / "bench"


def load(path: Path) -> object:
    spec = importlib.util.spec_from_file_location(f"bench_{path.stem}", path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str]) -> int:
    sys.path.insert(0, str(BENCH))  # for tables.py, the bench helpers
    known = sorted(p.stem.removeprefix("bench_") for p in BENCH.glob("bench_*.py"))
    wanted = set(argv)
    if wanted - set(known):
        print(f"bench: unknown area(s) {', '.join(sorted(wanted - set(known)))}; "
              f"known: {', '.join(known)}", file=sys.stderr)
        return 2
    failed = 0
    for path in sorted(BENCH.glob("bench_*.py")):
        if wanted and path.stem.removeprefix("bench_") not in wanted:
            continue
        mod = load(path)
        for table in mod.run():  # type: ignore[attr-defined]
            print(table.render())
            print()
            failed += table.missed
    print(f"bench: {failed} target(s) missed" if failed else "bench: all targets met")
    return 0  # a missed target is a figure to read, not a failed run


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
