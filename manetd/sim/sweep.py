"""``manetd sim SCENARIO --seeds 1-20 --out DIR``: one scenario over many seeds.

Each seed is one task: :func:`run_seed` loads nothing from disk (the scenario travels
with the task), runs the mission, writes its report directory and hands it back as a
tar archive with its metrics, so the same task runs in a local process
(``--jobs N``: a :class:`concurrent.futures.ProcessPoolExecutor`), in this process
(``--jobs 1``) or on a Dask ``distributed`` cluster (``--scheduler ADDRESS``, the
optional ``dask`` extra) on machines that share no file system. The results are
those of running each seed alone: a run is deterministic for its seed and nothing
is shared between tasks.

``DIR`` receives ``seed-N/`` (each seed's report, as ``manetd sim --seed N --out``
writes it), ``sweep.json`` (every seed's metrics, where it ran, the aggregates) and
``sweep.md``, the table printed at the end: one row per seed, then the median, the
minimum and the maximum of every figure, the target and how many seeds met it
(:data:`~manetd.sim.sweep_table.TARGETS`, the README's link-quality targets). Progress goes to stderr: a
line per seed done with the seeds done, the time taken and an estimate of the time
left. A seed that fails is reported by name and the others go on (exit status 1).
"""

from __future__ import annotations

import dataclasses
import importlib
import io
import json
import math
import os
import shutil
import socket
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from manetd.sim.scenario import LoadedScenario, with_overrides
from manetd.sim.sweep_table import TARGETS, aggregate, markdown, rows
from manetd.yamlconf import ConfigError

MAX_SEEDS = 10_000
"""Most seeds one sweep runs (a bound on what ``--seeds`` may expand to)."""


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``--seeds``: ``1-20``, ``1,3,5`` or ``1-3,7`` (ranges inclusive).

    Raises ValueError naming the part that is wrong: not a number or range, a range
    that runs backwards, a seed listed twice, more than :data:`MAX_SEEDS`."""
    seeds: list[int] = []
    for part in text.split(","):
        a, dash, b = part.strip().partition("-")
        try:
            lo = int(a)
            hi = int(b) if dash else lo
        except ValueError:
            raise ValueError(f"--seeds: {part.strip()!r} is not a seed or a range A-B "
                             f"(e.g. 1-20 or 1,3,5)") from None
        if hi < lo:
            raise ValueError(f"--seeds: the range {lo}-{hi} runs backwards (write {hi}-{lo})")
        if len(seeds) + hi - lo + 1 > MAX_SEEDS:
            raise ValueError(f"--seeds: more than {MAX_SEEDS} seeds")
        seeds.extend(range(lo, hi + 1))
    twice = sorted({s for s in seeds if seeds.count(s) > 1}) if len(set(seeds)) < len(seeds) else []
    if twice:
        raise ValueError(f"--seeds: seed {twice[0]} is listed twice")
    return seeds


def check_jobs(jobs: int) -> int:
    """``--jobs``: at least 1 process."""
    if jobs < 1:
        raise ValueError(f"--jobs: {jobs} processes; at least 1 is needed (1 runs the seeds here, "
                         "one after the other)")
    return jobs


def check_seeds(loaded: LoadedScenario, seeds: Sequence[int]) -> None:
    """Every seed within the file key's bounds (ConfigError naming ``--seeds``)."""
    if not seeds:
        raise ConfigError(loaded.source, "--seeds", "no seed given", "e.g. --seeds 1-6")
    for s in seeds:
        try:
            with_overrides(loaded, seed=s)
        except ConfigError as exc:
            raise ConfigError(exc.source, "--seeds", f"seed {s}: {exc.problem}", exc.fix) from exc


# ---------------------------------------------------------------------------- tasks


@dataclass(frozen=True)
class SeedJob:
    """One seed of a sweep: everything a worker needs, nothing read from disk."""

    loaded: LoadedScenario
    """The scenario with the sweep's overrides (the seed is set by :func:`run_seed`)."""
    seed: int
    plots: bool = True


@dataclass(frozen=True)
class SeedResult:
    """What a task hands back: the metrics, the report as a tar archive of its files
    (None when the run failed), where it ran, or the error."""

    seed: int
    metrics: dict[str, Any]
    report_tar: bytes | None
    host: str
    pid: int
    error: str = ""


def run_seed(job: SeedJob) -> SeedResult:
    """Run one seed and pack its report (the task of every backend). Never raises:
    a failure comes back as :attr:`SeedResult.error`."""
    from manetd.sim.report import write_report
    from manetd.sim.runner import Simulation

    host, pid = socket.gethostname(), os.getpid()
    try:
        sim = Simulation(with_overrides(job.loaded, seed=job.seed))
        metrics = sim.run()
        with tempfile.TemporaryDirectory(prefix="manetd-seed-") as tmp:
            out = write_report(sim, metrics, Path(tmp) / f"seed-{job.seed}", plots=job.plots)
            # the metrics as metrics.json holds them (non-finite floats as null)
            written = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
            buf = io.BytesIO()
            with tarfile.open(fileobj=buf, mode="w") as tar:
                for f in sorted(out.iterdir()):
                    tar.add(f, arcname=f.name)
        return SeedResult(job.seed, written, buf.getvalue(), host, pid)
    except Exception as exc:  # a failed seed is a figure of the sweep, not its end
        return SeedResult(job.seed, {}, None, host, pid, f"{type(exc).__name__}: {exc}")


def unpack_report(result: SeedResult, out_dir: Path) -> Path:
    """Write a seed's report archive to ``out_dir/seed-N`` (aside, then renamed into
    place, replacing an older one)."""
    assert result.report_tar is not None
    dest = out_dir / f"seed-{result.seed}"
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=out_dir))
    try:
        with tarfile.open(fileobj=io.BytesIO(result.report_tar), mode="r") as tar:
            for member in tar:  # flat regular files only, whoever packed it
                name = member.name
                if not member.isfile() or "/" in name or name in ("", ".", ".."):
                    raise ValueError(f"seed {result.seed}: report archive holds {name!r}, "
                                     "not a report file")
                f = tar.extractfile(member)
                assert f is not None
                (tmp / name).write_bytes(f.read())
        os.chmod(tmp, 0o755)
        if dest.exists():
            shutil.rmtree(dest)
        tmp.rename(dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dest


Runner = Callable[[Sequence[SeedJob]], Iterator[SeedResult]]
"""Runs the jobs, yields each result as it finishes."""


def in_process(jobs: Sequence[SeedJob]) -> Iterator[SeedResult]:
    """The seeds one after the other in this process (``--jobs 1``)."""
    for job in jobs:
        yield run_seed(job)


def local_processes(processes: int) -> Runner:
    """The seeds in ``processes`` worker processes of this machine."""
    def run(jobs: Sequence[SeedJob]) -> Iterator[SeedResult]:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        pool = ProcessPoolExecutor(max_workers=min(processes, len(jobs)))
        try:
            futures = {pool.submit(run_seed, job): job.seed for job in jobs}
            for f in as_completed(futures):
                yield _result(f, futures[f])
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    return run


def _result(future: Any, seed: int) -> SeedResult:
    """A task's result, or a failed seed when its worker died (killed, out of memory:
    run_seed itself never raises)."""
    try:
        result: SeedResult = future.result()
    except Exception as exc:
        return SeedResult(seed, {}, None, "", -1, f"its worker died: {type(exc).__name__}: {exc}")
    return result


def dask_cluster(address: str) -> Runner:
    """The seeds as tasks of the Dask ``distributed`` scheduler at ``address``
    (``tcp://HOST:8786``), one task per seed; the cluster is the user's."""
    try:  # as Any: its API is untyped, and it is an optional extra
        distributed: Any = importlib.import_module("distributed")
    except ImportError:
        raise ValueError("--scheduler needs Dask's distributed: pip install 'manetd[dask]'") from None

    def run(jobs: Sequence[SeedJob]) -> Iterator[SeedResult]:
        with distributed.Client(address, timeout=30) as client:
            futures = [client.submit(run_seed, job, pure=False,
                                     key=f"manetd-sim-{job.loaded.scenario.name}-seed-{job.seed}-"
                                         f"{os.getpid()}-{time.time_ns()}")
                       for job in jobs]
            seeds = {f.key: job.seed for f, job in zip(futures, jobs, strict=True)}
            for f in distributed.as_completed(futures):
                yield _result(f, seeds[f.key])
    return run


# ---------------------------------------------------------------------- progress


class SweepProgress:
    """One line on ``stream`` per seed done: seeds done, time taken, time left.

    The estimate is the seeds left at the rate seeds have finished so far (seeds per
    second of wall time, the parallelism included)."""

    def __init__(self, total: int, stream: TextIO, clock: Callable[[], float] = time.monotonic) -> None:
        self.total = total
        self.done = 0
        self.stream = stream
        self.clock = clock
        self.start_s = clock()

    def left_s(self) -> float:
        """Estimated wall time (s) until every seed is done (inf before the first)."""
        if self.done == 0:
            return math.inf
        return (self.clock() - self.start_s) / self.done * (self.total - self.done)

    def seed_done(self, result: SeedResult) -> None:
        self.done += 1
        what = result.error or ", ".join(f"{v}" for v in _brief(result.metrics))
        left = self.left_s()
        self.stream.write(f"sweep: {self.done}/{self.total} seeds done (seed {result.seed}: {what}); "
                          f"{_duration(self.clock() - self.start_s)} so far, "
                          f"about {_duration(left)} left\n")
        self.stream.flush()


def _brief(m: Mapping[str, Any]) -> list[str]:
    return [f"{m['max_agent_distance_m']:.1f} m", f"{100 * m['loss_ratio']:.2f} % lost",
            f"{m['wall_time_s']:.0f} s"]


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = round(s)
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


# --------------------------------------------------------------------------- sweep


@dataclass(frozen=True)
class SweepOutcome:
    results: list[SeedResult]
    table: list[dict[str, Any]]
    aggregate: dict[str, dict[str, Any]]
    text: str
    wall_time_s: float

    @property
    def failed(self) -> list[SeedResult]:
        return [r for r in self.results if r.error]


def sweep(loaded: LoadedScenario, seeds: Sequence[int], out_dir: Path, runner: Runner,
          plots: bool = True, progress: TextIO | None = sys.stderr,
          label: str = "") -> SweepOutcome:
    """Run ``loaded`` for every seed with ``runner``, write each seed's report to
    ``out_dir/seed-N`` as it comes in, then ``sweep.json`` and ``sweep.md``."""
    check_seeds(loaded, seeds)
    out_dir.mkdir(parents=True, exist_ok=True)
    bar = SweepProgress(len(seeds), progress) if progress is not None else None
    t0 = time.monotonic()
    results: list[SeedResult] = []
    for result in runner([SeedJob(loaded, s, plots) for s in seeds]):
        if result.report_tar is not None:
            try:
                unpack_report(result, out_dir)
            except (ValueError, tarfile.TarError) as exc:  # that seed fails, the rest stands
                result = dataclasses.replace(result, error=f"unusable report: {exc}")
        results.append(dataclasses.replace(result, report_tar=None))
        if bar is not None:
            bar.seed_done(result)
    wall = time.monotonic() - t0
    table = rows(results)
    agg = aggregate(table)
    failed = [r for r in results if r.error]
    title = label or loaded.scenario.name
    text = markdown(title, table, agg, failed)
    doc = {"scenario": loaded.scenario.name, "source": loaded.source, "label": title,
           "seeds": list(seeds), "wall_time_s": wall, "targets": {k: str(t) for k, t in TARGETS.items()},
           "aggregate": agg, "rows": table,
           "runs": [{"seed": r.seed, "host": r.host, "pid": r.pid, "error": r.error,
                     "metrics": r.metrics} for r in sorted(results, key=lambda r: r.seed)]}
    (out_dir / "sweep.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    (out_dir / "sweep.md").write_text(text + "\n", encoding="utf-8")
    return SweepOutcome(results, table, agg, text, wall)
