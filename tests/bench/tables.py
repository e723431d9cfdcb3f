"""Tables for ``make bench``: rows of (name, value, unit, target, met)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass
class Table:
    title: str
    rows: list[tuple[str, str, str, str]] = field(default_factory=list)
    missed: int = 0

    def add(self, name: str, value: float | str, unit: str = "", target: str = "",
            met: bool | None = None, fmt: str = ".3g") -> None:
        """Add a row; ``met`` False flags the row and counts a missed target."""
        v = format(value, fmt) if isinstance(value, float | int) else str(value)
        mark = "" if met is None else ("ok" if met else "MISSED")
        if met is False:
            self.missed += 1
        self.rows.append((name, f"{v} {unit}".strip(), target, mark))

    def render(self) -> str:
        head = ("measure", "value", "target", "")
        cols = [max(len(r[i]) for r in [head, *self.rows]) for i in range(4)]
        line = "  ".join("-" * c for c in cols)
        out = [self.title, line, "  ".join(h.ljust(c) for h, c in zip(head, cols, strict=True)), line]
        out += ["  ".join(x.ljust(c) for x, c in zip(r, cols, strict=True)) for r in self.rows]
        out.append(line)
        return "\n".join(out)


def median_time_s(fn: Callable[[], object], repeat: int = 2000, warmup: int = 200) -> float:
    """Median wall time (s) of one call of ``fn`` over ``repeat`` calls."""
    for _ in range(warmup):
        fn()
    samples = []
    clock = time.perf_counter
    for _ in range(repeat):
        t0 = clock()
        fn()
        samples.append(clock() - t0)
    return statistics.median(samples)
