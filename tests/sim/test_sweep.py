"""Sweeps (``manetd sim SCENARIO --seeds A-B --jobs N``, :mod:`manetd.sim.sweep`): the
same figures as each seed run alone, in local processes and on a Dask cluster; the
aggregate table; bad ``--seeds``/``--jobs`` refused before anything runs."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import pytest

from manetd.cli import main
from manetd.sim import sweep, sweep_table
from manetd.sim.runner import Simulation
from manetd.sim.scenario import LoadedScenario, load_scenario, with_overrides
from manetd.yamlconf import ConfigError

ROOT = Path(__file__).resolve().parents[2]
# shadowing radio and ETX routing: every frame is a draw, so a seed shows in the figures
SHORT = ROOT / "configs" / "scenarios" / "corridor_realistic.yaml"
SHORT_S = 20.0
TIMING = ("wall_time_s", "realtime_factor")


def figures(m: dict[str, Any]) -> dict[str, Any]:
    """A run's metrics as metrics.json holds them, without the wall-clock figures."""
    return {k: v for k, v in json.loads(json.dumps(m, default=str)).items() if k not in TIMING}


@pytest.fixture(scope="module")
def short() -> LoadedScenario:
    return with_overrides(load_scenario(SHORT), duration_s=SHORT_S)


@pytest.fixture(scope="module")
def alone(short: LoadedScenario, tmp_path_factory: pytest.TempPathFactory) -> dict[int, dict[str, Any]]:
    """Seeds 1 and 2, each run alone in this process (``manetd sim --seed N``)."""
    out = tmp_path_factory.mktemp("alone")
    got = {}
    for s in (1, 2):
        assert main(["sim", str(SHORT), "--duration", str(SHORT_S), "--seed", str(s), "--out",
                     str(out / str(s)), "--no-plots", "--quiet"]) == 0
        got[s] = figures(json.loads((out / str(s) / "metrics.json").read_text()))
    assert got[1] != got[2]  # the seed matters, else the comparison below proves nothing
    return got


def check_same(outcome: sweep.SweepOutcome, out: Path, alone: dict[int, dict[str, Any]]) -> None:
    assert sorted(r.seed for r in outcome.results) == [1, 2]
    assert not outcome.failed
    for r in outcome.results:
        assert figures(r.metrics) == alone[r.seed]
        written = json.loads((out / f"seed-{r.seed}" / "metrics.json").read_text())
        assert figures(written) == alone[r.seed]
        assert {p.name for p in (out / f"seed-{r.seed}").iterdir()} >= {"metrics.json", "trace.npz",
                                                                        "telemetry.npz"}
    doc = json.loads((out / "sweep.json").read_text())
    assert [row["seed"] for row in doc["rows"]] == [1, 2]
    assert (out / "sweep.md").read_text().strip() == outcome.text


def test_two_processes_give_each_seed_as_run_alone(short: LoadedScenario, alone: dict[int, dict[str, Any]],
                                                   tmp_path: Path) -> None:
    progress = io.StringIO()
    outcome = sweep.sweep(short, [1, 2], tmp_path, sweep.local_processes(2), plots=False,
                          progress=progress)
    check_same(outcome, tmp_path, alone)
    assert all(r.pid != os.getpid() for r in outcome.results)  # they ran in worker processes
    lines = progress.getvalue().splitlines()
    assert [ln.split(" seeds done")[0] for ln in lines] == ["sweep: 1/2", "sweep: 2/2"]
    assert "left" in lines[0]


def test_dask_local_cluster_runs_each_seed_as_a_task(short: LoadedScenario,
                                                     alone: dict[int, dict[str, Any]],
                                                     tmp_path: Path) -> None:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        if os.environ.get("CI") == "true":
            pytest.fail("under CI=true the dask extra must be installed (make installs .[dask])")
        pytest.skip("Dask's distributed is not installed (the optional extra: pip install -e '.[dask]')")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, \
            Client(cluster) as client:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")  # loopback only
        workers = set(client.run(os.getpid).values())
        outcome = sweep.sweep(short, [1, 2], tmp_path, sweep.dask_cluster(cluster.scheduler_address),
                              plots=False, progress=None)
    assert len(workers) == 2
    assert {r.pid for r in outcome.results} <= workers
    check_same(outcome, tmp_path, alone)


def test_cli_sweep_writes_reports_and_table(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                            alone: dict[int, dict[str, Any]]) -> None:
    out = tmp_path / "sweep"
    assert main(["sim", str(SHORT), "--duration", str(SHORT_S), "--seeds", "1-2", "--out", str(out),
                 "--no-plots"]) == 0
    printed = capsys.readouterr()
    assert (out / "sweep.md").read_text().strip() in printed.out
    assert "2/2 seeds done" in printed.err
    for s in (1, 2):
        assert figures(json.loads((out / f"seed-{s}" / "metrics.json").read_text())) == alone[s]


@pytest.mark.parametrize(("args", "named"), [
    (["--seeds", "5-1"], "runs backwards"),
    (["--seeds", "x"], "'x' is not a seed"),
    (["--seeds", "1,2,1"], "seed 1 is listed twice"),
    (["--seeds", "1-99999999"], "more than"),
    (["--seeds", f"{2**63}"], "--seeds: seed"),
    (["--seeds", "1-2", "--jobs", "0"], "--jobs: 0 processes"),
    (["--jobs", "2"], "go with --seeds"),
    (["--seeds", "1-2", "--brain", "no_such_field=1"], "--brain brain.no_such_field"),
    (["--seeds", "1-2", "--brain", "help_fraction"], "is not KEY=VALUE"),
])
def test_bad_sweep_arguments_are_refused_before_anything_runs(
        args: list[str], named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["sim", str(SHORT), "--out", str(out), *args]) == 2
    assert named in capsys.readouterr().err
    assert not out.exists()


def test_seed_lists() -> None:
    assert sweep.parse_seeds("1-3,7, 9-10") == [1, 2, 3, 7, 9, 10]
    assert sweep.parse_seeds("4") == [4]
    with pytest.raises(ValueError, match="backwards"):
        sweep.parse_seeds("3-2")


def test_brain_override_reaches_the_brain(short: LoadedScenario) -> None:
    assert short.brain_params.link_awareness == "quality"
    got = with_overrides(short, brain={"link_awareness": "distance", "help_fraction": 0.7})
    assert (got.brain_params.link_awareness, got.brain_params.help_fraction) == ("distance", 0.7)
    with pytest.raises(ConfigError, match="--brain"):  # the obstacle range is checked again
        with_overrides(short, brain={"wall_threshold_m": 3.0})


def result(seed: int, reach: float, loss: float, back: bool, collisions: int = 0,
           error: str = "") -> sweep.SeedResult:
    m = {"max_agent_distance_m": reach, "loss_ratio": loss, "longest_outage_s": 2.0,
         "agent_back_at_start": back, "outbound_end": "no_relay" if reach < 99 else "goal_reached",
         "collisions": collisions, "min_clearance_m": 0.2, "realtime_factor": 100.0, "wall_time_s": 1.0}
    return sweep.SeedResult(seed, {} if error else m, None, "h", 1, error)


def test_aggregate_counts_each_target_and_all_of_them() -> None:
    results = [result(3, 96.0, 0.02, True), result(1, 99.0, 0.005, True),
               result(2, 94.0, 0.01, False, collisions=1), result(4, 0.0, 0.0, False, error="Boom: x")]
    table = sweep_table.rows(results)
    assert [r["seed"] for r in table] == [1, 2, 3]  # seed order, the failed seed left out
    agg = sweep_table.aggregate(table)
    assert agg["reach_m"] == {"median": 96.0, "min": 94.0, "max": 99.0, "target": ">= 95", "met": 2}
    assert agg["loss_pct"]["met"] == 2  # 2 % misses 1.5 %
    assert agg["back"]["met"] == 2
    assert agg["collisions"]["met"] == 2
    assert agg["all_targets"]["met"] == 1  # only seed 1 meets every one
    assert agg["outbound_end"]["counts"] == {"goal_reached": 1, "no_relay": 2}
    text = sweep_table.markdown("t", table, agg, [results[-1]])
    assert "seeds meeting every target: 1/3" in text
    assert "seed 4: Boom: x" in text
    assert "| met | 2/3 | 2/3 | 3/3 | 2/3 |" in text


def test_a_failing_seed_is_reported_and_the_others_kept(short: LoadedScenario, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    real_run = Simulation.run

    def run(self: Simulation, progress: Any = None) -> dict[str, Any]:
        if self.seed == 2:
            raise RuntimeError("seed 2 broke")
        return real_run(self, progress)

    monkeypatch.setattr(Simulation, "run", run)
    short5 = with_overrides(short, duration_s=2.0)
    outcome = sweep.sweep(short5, [1, 2, 3], tmp_path, sweep.in_process, plots=False, progress=None)
    assert [r.seed for r in outcome.failed] == [2]
    assert "RuntimeError: seed 2 broke" in outcome.failed[0].error
    assert [r["seed"] for r in outcome.table] == [1, 3]
    assert (tmp_path / "seed-1" / "metrics.json").exists() and not (tmp_path / "seed-2").exists()


def test_progress_estimates_the_time_left_from_the_rate_so_far() -> None:
    now = [0.0]
    out = io.StringIO()
    p = sweep.SweepProgress(6, out, clock=lambda: now[0])
    assert p.left_s() == float("inf")
    now[0] = 10.0
    p.seed_done(result(1, 99.0, 0.0, True))
    p.seed_done(result(2, 99.0, 0.0, True))
    assert p.left_s() == pytest.approx(20.0)  # 2 seeds in 10 s, 4 left
    assert out.getvalue().splitlines()[-1].endswith("10s so far, about 20s left")


def test_a_report_archive_with_paths_fails_its_seed_and_writes_nothing_outside(
        short: LoadedScenario, tmp_path: Path) -> None:
    import tarfile

    def archive(name: str) -> bytes:
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w") as tar:
            info = tarfile.TarInfo(name)
            info.size = 2
            tar.addfile(info, io.BytesIO(b"{}"))
        return buf.getvalue()

    good = result(1, 99.0, 0.0, True)
    bad = result(2, 99.0, 0.0, True)

    def runner(jobs: Any) -> Any:
        yield sweep.SeedResult(1, good.metrics, archive("metrics.json"), "h", 1)
        yield sweep.SeedResult(2, bad.metrics, archive("../escaped.json"), "h", 1)
        yield sweep.SeedResult(3, good.metrics, b"not a tar archive", "h", 1)

    out = tmp_path / "out"
    outcome = sweep.sweep(short, [1, 2, 3], out, runner, plots=False, progress=None)
    assert [r.seed for r in outcome.failed] == [2, 3]
    assert "'../escaped.json'" in outcome.failed[0].error
    assert not (tmp_path / "escaped.json").exists() and not (out / "seed-2").exists()
    assert (out / "seed-1" / "metrics.json").read_bytes() == b"{}"
    assert [r["seed"] for r in outcome.table] == [1]


def test_a_worker_that_dies_fails_its_seed_and_the_sweep_goes_on(short: LoadedScenario, tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    real_run = Simulation.run

    def run(self: Simulation, progress: Any = None) -> dict[str, Any]:
        if self.seed == 2:
            os._exit(3)  # the worker process is gone (as when killed), no exception to catch
        return real_run(self, progress)

    monkeypatch.setattr(Simulation, "run", run)  # the forked workers inherit it
    outcome = sweep.sweep(with_overrides(short, duration_s=2.0), [1, 2], tmp_path, sweep.local_processes(1),
                          plots=False, progress=None)
    assert sorted(r.seed for r in outcome.results) == [1, 2]
    assert [r.seed for r in outcome.failed] == [2]
    assert "worker died" in outcome.failed[0].error
    assert [r["seed"] for r in outcome.table] == [1]
    assert (tmp_path / "sweep.md").exists()
